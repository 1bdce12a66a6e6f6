"""Digests of published behaviour: env rollouts, a simulated recording, its detections.

A refactor or speed-up that claims to keep results runs this before and after and compares
the printed table (it uses only public entry points, so it runs on both trees):

    OMP_NUM_THREADS=1 python bench/result_hashes.py [--quick] > before.txt
    ... change ...
    OMP_NUM_THREADS=1 python bench/result_hashes.py [--quick] > after.txt
    diff before.txt after.txt

Rows: every registered v0 id played by a seeded random action stream and by the raster,
greedy and shipped policies (observations, rewards, reward components, detections, sector
summaries, truth, rendered panels); one full ``Scan-Fast-v0`` evaluation episode per
baseline (``agents.evaluate.run_episode``); each shipped verifier's outputs on seeded
synthetic event trains and count series (timestamps and polarities); an ``eventradar
simulate`` recording (data files byte for byte) and the default detector's detections on it.
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np


class Digest:
    """sha1 over a canonical stream of nested values (arrays by dtype, shape and bytes)."""

    def __init__(self) -> None:
        self.h = hashlib.sha1()

    def add(self, value) -> None:
        h = self.h
        if isinstance(value, dict):
            for k in sorted(value):
                h.update(repr(k).encode())
                self.add(value[k])
        elif isinstance(value, list | tuple):
            h.update(b"[%d" % len(value))
            for v in value:
                self.add(v)
        elif isinstance(value, np.ndarray):
            a = np.ascontiguousarray(value)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
        elif isinstance(value, float | np.floating):
            h.update(np.float64(value).tobytes())
        else:
            h.update(repr(value).encode())

    def hex(self) -> str:
        return self.h.hexdigest()[:16]


def rollout_digest(env_id: str, policy: str, steps: int, seed: int, render: bool) -> str:
    import gymnasium as gym

    import er_env  # noqa: F401  (registers the ids)
    from agents.policies import load_policy

    env = gym.make(env_id, render_mode="rgb_array" if render else None)
    d = Digest()
    obs, info = env.reset(seed=seed)
    d.add((obs, info))
    if policy == "random":
        env.action_space.seed(seed)
        act = None
    else:
        act = load_policy(policy, env.unwrapped, seed=seed)
    for i in range(steps):
        a = env.action_space.sample() if act is None else act.predict(obs)[0]
        obs, reward, terminated, truncated, info = env.step(a)
        d.add((a, obs, reward, terminated, truncated, info))
        if render and i % 10 == 9:
            d.add(env.render())
        if terminated or truncated:
            break
    env.close()
    return d.hex()


def episode_digest(env_id: str, policy: str, seed: int, max_steps: int) -> str:
    import gymnasium as gym

    import er_env  # noqa: F401
    from agents.evaluate import run_episode
    from agents.policies import load_policy

    env = gym.make(env_id, max_episode_steps=max_steps)
    episode, targets = run_episode(env, load_policy(policy, env.unwrapped, seed=seed), seed)
    env.close()
    d = Digest()
    d.add((episode, targets))
    return d.hex()


def recording_digests(seconds: int) -> tuple[str, str]:
    from er_core.detect import detect_windows, recording_windows
    from er_core.io.recording import read_recording
    from er_core.pipeline import EventRadar

    with tempfile.TemporaryDirectory() as tmp:
        rec_dir = Path(tmp) / "rec"
        subprocess.run(
            [sys.executable, "-c", "import sys\ntry:\n from eventradar.cli import main\n"
             "except ImportError:\n from er_core.cli import main\nsys.exit(main(sys.argv[1:]))",
             "simulate", "--scenario", "static_windows",
             "--out", str(rec_dir), "--duration", f"{seconds}s", "--seed", "1"],
            check=True, capture_output=True,
        )  # fmt: skip
        d = Digest()
        for name in sorted(p.name for p in rec_dir.iterdir()):
            if name.startswith("events") or name in ("poses.csv", "labels.csv"):
                d.add((name, np.frombuffer((rec_dir / name).read_bytes(), np.uint8)))
        rec = read_recording(rec_dir)
        radar = EventRadar(rec.camera)
        run = detect_windows(radar, recording_windows(rec, radar.cfg.window_us))
        det = Digest()
        for window in run.detections:
            det.add([
                (tuple(map(int, x.bbox)), x.az_rad, x.el_rad, x.t_us, x.freq_hz, x.confidence,
                 x.support, x.accepted, x.track_id, x.in_view, x.window_confidence)
                for x in window
            ])  # fmt: skip
        det.add([(t.track_id, t.confirmed_us, t.az_rad, t.el_rad) for t in run.tracks])
        return d.hex(), det.hex()


def verifier_digest(weights: str) -> str:
    """Outputs of one shipped verifier on seeded synthetic trains: counts and event paths,
    with and without polarities, batches of 1 and 300, three difficulty levels."""
    from er_core.chg import HarmonicVerifier
    from er_core.chg.synth import synth_counts, synth_events
    from er_core.chg.verifier import default_weights_path

    v = HarmonicVerifier.pretrained(weights=default_weights_path().parent / f"{weights}.npz")
    cfg, d = v.config, Digest()
    for level in ("easy", "medium", "hard"):
        sb = synth_events(np.random.default_rng(7), 300, cfg.window_us, difficulty=level,
                          polarity=True)  # fmt: skip
        sc = synth_counts(np.random.default_rng(8), 300, cfg.n_bins, cfg.window_us,
                          difficulty=level, polarity=True)  # fmt: skip
        for b in (1, 300):
            for pols in (None, sb.polarities[:b]):
                r = v.verify_events(sb.timestamps_us[:b], 0, polarities=pols)
                d.add((r.freq_hz, r.confidence, r.spectrum))
        for signed in (None, sc.signed):
            r = v.verify_counts(sc.counts, signed=signed)
            d.add((r.freq_hz, r.confidence, r.spectrum))
    return d.hex()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (about 1 min)")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    steps_full, steps_fast = (8, 30) if args.quick else (25, 80)
    rows: list[tuple[str, str]] = []
    for task in ("ScanEasy", "Scan", "ScanHard"):
        for fast in ("", "-Fast"):
            env_id = f"EventRadar/{task}{fast}-v0"
            steps = steps_fast if fast else steps_full
            for policy in ("random", "raster", "greedy", "pretrained"):
                render = policy == "raster" and task == "Scan"
                digest = rollout_digest(env_id, policy, steps, 1_000_000_000, render)
                rows.append((f"{env_id} {policy} {steps} steps", digest))
                print(f"{rows[-1][0]:<52} {digest}", flush=True)
    if not args.quick:
        for policy in ("raster", "greedy", "oracle"):
            digest = episode_digest("EventRadar/Scan-Fast-v0", policy, 1_000_000_003, 300)
            print(f"{'run_episode Scan-Fast-v0 ' + policy:<52} {digest}", flush=True)
    for weights in ("chg_lista_v1", "chg_lista_v2", "chg_lista_v3"):
        print(f"{'verifier ' + weights + ' on synthetic trains':<52} {verifier_digest(weights)}")
    rec, det = recording_digests(2 if args.quick else 5)
    print(f"{'simulate static_windows seed 1 (data files)':<52} {rec}")
    print(f"{'detect (default pipeline) on it':<52} {det}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
