"""Replay throughput on one core: an episode recorded from the synthetic backend
(``record_to``), replayed in follow and crop mode, beside the live synthetic episode.

One ``--steps``-window episode of ``--env`` under the raster baseline is played live with
``record_to`` (the live row; recording costs are in it), then the recording is replayed by
the same actions in ``follow`` mode (the detector on the recorded windows: no simulation) and
in ``crop`` mode (a half-size virtual camera, a random policy; re-projection instead of
simulation). Per-step medians over ``--repeats`` replays (the machine is shared); the
replay ratio is against the live step in the same run.

    OMP_NUM_THREADS=1 python bench/bench_replay.py [--env EventRadar/Scan-Fast-v0] [--steps 60]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np
import torch


def _timed_steps(env, actions) -> list[float]:
    times = []
    for a in actions:
        t0 = time.perf_counter()
        *_, trunc, _ = env.step(a)
        times.append(time.perf_counter() - t0)
        if trunc:
            break
    return times


def main(argv: list[str] | None = None) -> int:
    import gymnasium as gym

    import er_env  # noqa: F401
    from agents.policies import load_policy

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="EventRadar/Scan-Fast-v0")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        env = gym.make(a.env, record_to=tmp, max_episode_steps=a.steps)
        policy = load_policy("raster", env)
        obs, _ = env.reset(seed=1_000_000_000)
        actions, live = [], []
        for _ in range(a.steps):
            act, _ = policy.predict(obs)
            actions.append(act)
            t0 = time.perf_counter()
            obs, *_ = env.step(act)
            live.append(time.perf_counter() - t0)
        env.close()
        (rec,) = env.unwrapped.recorder.written
        kwargs = dict(env.spec.kwargs)
        rows = [("live synthetic (recording)", float(np.median(live)), 1.0)]
        for mode in ("follow", "crop"):
            per = []
            for r in range(a.repeats):
                rep = gym.make(a.env, backend="replay", recording=str(rec), mode=mode, **{
                    k: v for k, v in kwargs.items() if k == "binning"
                })  # fmt: skip
                rep.reset(seed=r)
                acts = actions if mode == "follow" else [
                    rep.action_space.sample() for _ in actions
                ]  # fmt: skip
                per.append(float(np.median(_timed_steps(rep, acts))))
                rep.close()
            ms = float(np.median(per))
            rows.append((f"replay {mode}", ms, rows[0][1] / ms))
    print(f"{a.env}, {a.steps} windows, median per step ({a.repeats} replays)\n")
    print("| source | ms/step | steps/s | vs live |")
    print("|---|---|---|---|")
    for name, s, ratio in rows:
        print(f"| {name} | {s * 1e3:.1f} | {1 / s:.0f} | {ratio:.2f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
