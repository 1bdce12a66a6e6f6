"""Diagnostic: periodic lines in the simulator's scan clutter (what CHG-LISTA would see).

Plays random actions on an env id, and for every slewing window (>= ``--min-events``)
bins the events of a grid of 48 x 48 px patches into 640-sample count series (the
verifier's N), takes each patch's Hann-windowed power spectrum normalised to its mean
above 40 Hz, and prints the strongest lines of the median spectrum over all patches.
``--stride K`` forces the simulator's linear sub-steps to K feedback samples (1 ms each)
while the gimbal moves; ``--scenario NAME`` swaps the env's scenario (e.g. one that
inherits ``scan_site`` with ``sky_timing: independent``).

    OMP_NUM_THREADS=1 .venv/bin/python bench/clutter_spectrum.py [--stride K] [--steps N]

Found with it (December 2026): random slews on Scan-v0 use 3 ms sub-steps, and the median
clutter patch carried a comb at 333 Hz, 667 Hz, 1 kHz at ~20-30x the mean spectral level;
forcing 4 ms sub-steps moved it to 250 / 500 / 750 Hz, 1 ms to 1 / 2 / 3 kHz. The source
was the sky-gradient events while the camera pitches: they were drawn as one swept
"edge" from the top row to the horizon per sub-step, so their time was tied to their row
and every sky patch fired at a fixed phase of each sub-step. ``sky_timing: independent``
(the scenarios' default now; the env's v0 ``scan_site`` keeps ``sweep`` for its results)
draws their times independently: 0.7x the mean at 333 Hz, a flat spectrum.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
import numpy as np

import er_env  # noqa: F401  (registers the ids)

N_BINS = 640
PATCH = 48


def patch_spectra(events: np.ndarray, width: int, height: int, window_us: int) -> list:
    """Normalised power spectra (N/2 + 1,) of the event count series of each patch."""
    t0 = int(events["t"][0]) // window_us * window_us
    out = []
    for x0 in range(0, width - PATCH, 2 * PATCH):
        for y0 in range(0, height - PATCH, 2 * PATCH):
            sel = (events["x"] >= x0) & (events["x"] < x0 + PATCH)
            sel &= (events["y"] >= y0) & (events["y"] < y0 + PATCH)
            t = events["t"][sel] - t0
            if t.size < 200:
                continue
            c = np.bincount((t * N_BINS // window_us).clip(0, N_BINS - 1), minlength=N_BINS)
            c = c.astype(float) - c.mean()
            p = np.abs(np.fft.rfft(c * np.hanning(N_BINS))) ** 2
            out.append(p / p[4:].mean())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="EventRadar/Scan-v0")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--stride", type=int, default=0, help="force sub-steps of K ms (0: auto)")
    ap.add_argument("--min-events", type=int, default=300_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenario", default=None, help="scenario name for the env")
    args = ap.parse_args()
    kwargs = {}
    if args.scenario:
        import dataclasses

        from er_env.config import load_env_config

        spec_cfg = gym.spec(args.env).kwargs.get("config", "scan")
        base = load_env_config(spec_cfg)
        kwargs["config"] = dataclasses.replace(
            base, backend=dataclasses.replace(base.backend, scenario=args.scenario)
        )
    env = gym.make(args.env, disable_env_checker=True, **kwargs)
    u = env.unwrapped
    world = u.backend.world
    strides: dict[int, int] = {}
    auto = world.substeps

    def substeps(true, min_stride):
        idx = auto(true, min_stride)
        if args.stride and idx.size > 2:
            n = true.shape[0] - 1
            idx = np.unique(np.r_[np.arange(0, n + 1, args.stride), n])
        step = int(np.bincount(np.diff(idx)).argmax())
        strides[step] = strides.get(step, 0) + 1
        return idx

    world.substeps = substeps
    env.action_space.seed(args.seed)
    env.reset(seed=args.seed)
    window_us = u.cfg.window_us
    specs = []
    for _ in range(args.steps):
        env.step(env.action_space.sample())
        ev = u.last_frame.events
        if ev.size >= args.min_events:
            specs += patch_spectra(ev, world.camera.width, world.camera.height, window_us)
    env.close()
    if not specs:
        print("no slewing window reached --min-events")
        return
    med = np.median(np.array(specs), axis=0)
    freqs = np.fft.rfftfreq(N_BINS, window_us * 1e-6 / N_BINS)
    top = np.argsort(-med[4:])[:8] + 4
    print(f"# {args.env}, {args.steps} random steps, seed {args.seed}")
    print(f"# sub-step length [ms] -> windows: {dict(sorted(strides.items()))}")
    print(f"# {len(specs)} patches of {PATCH} px from windows with >= {args.min_events} events")
    print("| line [Hz] | median power / mean |")
    print("|---|---|")
    for i in top:
        print(f"| {freqs[i]:.0f} | {med[i]:.1f} |")


if __name__ == "__main__":
    main()
