"""``eventradar demo`` (what ``make demo`` runs): scan policies compared on the default task.

```
eventradar demo [--out demo_out] [--episodes 3] [--workers 2] [--clip-steps 150]
```

On ``EventRadar/Scan-v0`` (the embedded default scenario: two intruders approaching a site
with three protected sectors), the raster sweep, the greedy heuristic and the shipped
pre-trained policy (``pretrained``: ``agents/pretrained/ppo_scan.zip``, trained by
``eventradar train``; its command is in ``ppo_scan.yaml`` beside it) each play the same
first ``--episodes`` held-out scenario seeds. The demo prints the per-sector table
(detection probability, Kaplan-Meier median latency with its 95 % seed-bootstrap CI, p90,
breaches, false tracks per minute), writes it with the latency CDF plot under ``--out``
(the files of ``eventradar evaluate``), and renders a short clip of the pre-trained policy
(``clip.mp4``). No network; a few minutes on two cores. For normalised scores and the
random / oracle references, run ``eventradar evaluate`` or ``eventradar benchmark``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

DEFAULT_POLICIES = "raster,greedy,pretrained"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventradar demo", description=__doc__.splitlines()[0])
    p.add_argument("--env", default="EventRadar/Scan-v0", help="env id (default Scan-v0)")
    p.add_argument("--policies", default=DEFAULT_POLICIES, help="as for eventradar evaluate")
    p.add_argument("--episodes", type=int, default=3, help="held-out seeds per policy")
    p.add_argument("--workers", type=int, default=2, help="parallel episode processes")
    p.add_argument("--clip-steps", type=int, default=150, help="windows in clip.mp4 (0: none)")
    p.add_argument("--max-steps", type=int, help="cap episodes [steps] (quick checks)")
    p.add_argument("--reps", type=int, default=1000, help="bootstrap replications")
    p.add_argument("--out", default="demo_out", help="output directory")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    import er_core

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    print(f"EventRadar {er_core.__version__} demo: {args.policies} on {args.env}, "
          f"{args.episodes} held-out seeds, {args.workers} workers", flush=True)  # fmt: skip
    from agents import evaluate

    out = Path(args.out)
    eval_argv = [
        "--policies", args.policies, "--env", args.env, "--episodes", str(args.episodes),
        "--workers", str(args.workers), "--reps", str(args.reps), "--no-normalise",
        "--out", str(out),
    ]  # fmt: skip
    if args.max_steps is not None:
        eval_argv += ["--max-steps", str(args.max_steps)]
    rc = evaluate.main(eval_argv)
    if rc != 0:
        return rc
    if args.clip_steps > 0:
        import gymnasium as gym
        import torch

        import er_env
        from agents.policies import load_policy, split_policies
        from er_env.render import record_clip

        torch.set_num_threads(1)
        spec = split_policies(args.policies)[-1]
        env = gym.make(args.env, render_mode="rgb_array")
        n = record_clip(env, load_policy(spec, env, seed=0), out / "clip.mp4",
                        steps=args.clip_steps, seed=er_env.TEST_SEEDS[0])  # fmt: skip
        env.close()
        print(f"clip: {out / 'clip.mp4'} ({n} frames of {spec})")
    print(f"demo done in {time.perf_counter() - t0:.0f} s; tables and plots in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
