"""The agents' commands: ``demo``, ``train``, ``evaluate``, ``benchmark``, ``replay``,
``drive``.

Each parses its options into the job's frozen config (:class:`agents.demo.DemoConfig`,
:class:`agents.train.TrainConfig`, :class:`agents.evaluate.EvaluateConfig`,
:class:`agents.benchmark.BenchmarkConfig`, :class:`agents.replay.ReplayConfig`,
:class:`agents.drive.DriveConfig`) and calls
the library function with the command line, which the job records in its ``run.yaml``. A
bad input exits with code 2 and one line on stderr. :data:`COMMANDS` is what the
``eventradar`` dispatcher registers; the agents (stable-baselines3, torch) are imported
only when a command runs, so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from eventradar.options import add_output, attach_values, overwrite_asked

DESCRIPTIONS = {
    "demo": "The main job in three parts (what make demo runs; see agents/demo.py): the "
    "detector on a simulated scenario, scan policies compared on the default task, one "
    "episode rendered to a clip and a figure.",
    "train": "Train an SB3 agent on a scan-scheduling env (see agents/train.py).",
    "evaluate": "Compare scan policies on the same held-out scenario seeds "
    "(see agents/evaluate.py for the definitions).",
    "benchmark": "The RL benchmark protocol, run end to end into one leaderboard "
    "(see docs/benchmark.md).",
    "drive": "Drive a real (or emulated) gimbal with a scan policy in real time: the detector "
    "on 100 ms windows, a live status line, the session recorded (see agents/drive.py).",
    "replay": "Scan policies on a recording: per-sector detection latencies of a recorded "
    "session (follow) or of a virtual gimbal inside a wide recording (crop); see "
    "agents/replay.py.",
}


def _names(text: str) -> tuple[str, ...]:
    """A comma-separated list, blanks dropped."""
    return tuple(t.strip() for t in text.split(",") if t.strip())


def _run(
    name: str, argv: list[str], config: Callable[[list[str]], Any], job: Callable
) -> tuple[int, Any]:
    """``job(config(argv), command)`` into the config's ``out`` under the output rule
    (:mod:`er_core.outputs`; ``resume``: a benchmark's ``--resume`` keeps the folder):
    ``(0, its result)``, or ``(2, None)`` with one line on stderr for the exceptions that
    mean a bad input (not a bug)."""
    import gymnasium as gym

    from er_core.outputs import output_folder

    try:
        cfg = config(argv)
        if getattr(cfg, "resume", False):
            return 0, job(cfg, ["eventradar", name, *argv])
        with output_folder(cfg.out, overwrite=overwrite_asked(argv)):
            return 0, job(cfg, ["eventradar", name, *argv])
    except (ValueError, FileNotFoundError, FileExistsError, gym.error.Error) as exc:
        print(f"eventradar {name}: {exc}", file=sys.stderr)
        return 2, None


# --------------------------------------------------------------------------- train
def train_parser() -> argparse.ArgumentParser:
    from typing import get_args

    from agents.train import Algo

    p = argparse.ArgumentParser(prog="eventradar train", description=DESCRIPTIONS["train"])
    p.add_argument("--algo", required=True, choices=get_args(Algo), help="SB3 algorithm")
    p.add_argument("--env", default="EventRadar/Scan-v0", help="env id (default Scan-v0)")
    p.add_argument("--steps", type=int, help="env steps (default: n_timesteps of the YAML)")
    p.add_argument("--seed", type=int, default=0, help="run seed: torch, workers' scenarios")
    add_output(p, what="run directory")
    p.add_argument("--n-envs", type=int, default=2, help="training envs (SubprocVecEnv if > 1)")
    p.add_argument(
        "--eval-freq", type=int, default=10_000, help="env steps between evaluations (all envs)"
    )
    p.add_argument(
        "--eval-episodes", type=int, default=5, help="episodes per evaluation (VAL_SEEDS)"
    )
    p.add_argument(
        "--checkpoint-freq", type=int, default=50_000, help="env steps between checkpoints"
    )
    p.add_argument("--max-episode-steps", type=int, help="TimeLimit override (default: the id's)")
    p.add_argument("--conf", help="hyper-parameter YAML (default agents/configs/<algo>.yaml)")
    p.add_argument(
        "--params", nargs="*", default=[], metavar="KEY=VALUE",
        help="hyper-parameter overrides, YAML values, dotted keys: n_steps=64 "
             "policy_kwargs.net_arch=[32,32]",
    )  # fmt: skip
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no bar")
    return p


def train_config(argv: list[str]) -> Any:
    """The :class:`agents.train.TrainConfig` of ``eventradar train`` options."""
    from agents.train import TrainConfig, parse_params

    a = train_parser().parse_args(argv)
    return TrainConfig(
        a.algo, a.out, env_id=a.env, steps=a.steps, seed=a.seed, n_envs=a.n_envs,
        eval_freq=a.eval_freq, eval_episodes=a.eval_episodes,
        checkpoint_freq=a.checkpoint_freq, max_episode_steps=a.max_episode_steps,
        conf=a.conf, params=tuple(parse_params(a.params)), device=a.device,
        verbose=a.verbose, progress=a.progress, overwrite=a.overwrite,
    )  # fmt: skip


def train_command(argv: list[str]) -> int:
    """``eventradar train``: exit code 0, or 2 with a one-line message for a bad input."""
    from agents.train import summary, train

    rc, record = _run("train", argv, train_config, train)
    if rc == 0:
        print(summary(record))
    return rc


# --------------------------------------------------------------------------- evaluate
def evaluate_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventradar evaluate", description=DESCRIPTIONS["evaluate"])
    p.add_argument(
        "--policies",
        required=True,
        help="comma-separated specs: raster, sector_raster, greedy, random, oracle "
        "(NAME:key=value,... for options), pretrained, ALGO:PATH (ppo:runs/x/model.zip)",
    )
    p.add_argument("--env", default="EventRadar/Scan-v0", help="env id (default Scan-v0)")
    p.add_argument("--episodes", type=int, help="episodes per policy (default 10)")
    p.add_argument(
        "--seeds", help="scenario seeds, e.g. 1000000000-1000000009,1000000042 "
        "(default: the first --episodes TEST_SEEDS)"
    )  # fmt: skip
    p.add_argument("--max-steps", type=int, help="cap episode length [steps] (TimeLimit)")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument(
        "--workers", type=int, default=1, help="episodes run in parallel processes (default 1)"
    )
    p.add_argument("--cache", help="directory of finished episodes to reuse and extend")
    p.add_argument(
        "--no-normalise", dest="normalise", action="store_false",
        help="skip the normalised scores (and the random / oracle runs they need)",
    )  # fmt: skip
    add_output(p, default="out/evaluate")
    return p


def evaluate_config(argv: list[str]) -> Any:
    """The :class:`agents.evaluate.EvaluateConfig` of ``eventradar evaluate`` options."""
    from agents.evaluate import EvaluateConfig
    from agents.policies import split_policies
    from agents.seeding import parse_seeds

    a = evaluate_parser().parse_args(argv)
    return EvaluateConfig(
        tuple(split_policies(a.policies)), env_id=a.env, episodes=a.episodes,
        seeds=tuple(parse_seeds(a.seeds)) if a.seeds is not None else None,
        max_steps=a.max_steps, reps=a.reps, workers=a.workers, cache=a.cache,
        normalise=a.normalise, out=a.out,
    )  # fmt: skip


def evaluate_command(argv: list[str]) -> int:
    """``eventradar evaluate``: exit code 0, or 2 with a one-line message for a bad input."""
    from agents.evaluate import evaluate

    return _run("evaluate", argv, evaluate_config, evaluate)[0]


# --------------------------------------------------------------------------- demo
def demo_parser() -> argparse.ArgumentParser:
    from agents.demo import DemoConfig

    d = DemoConfig()
    p = argparse.ArgumentParser(prog="eventradar demo", description=DESCRIPTIONS["demo"])
    p.add_argument("--env", default=d.env_id, help=f"env id (default {d.env_id})")
    p.add_argument(
        "--policies", default=",".join(d.policies),
        help="as for eventradar evaluate; the last one's episode is rendered",
    )  # fmt: skip
    p.add_argument(
        "--episodes", type=int, default=d.episodes,
        help=f"held-out seeds per policy (default {d.episodes}; 10 to rank)",
    )  # fmt: skip
    p.add_argument("--workers", type=int, default=d.workers, help="parallel episode processes")
    p.add_argument(
        "--clip-steps", type=int, default=d.clip_steps,
        help=f"windows in clip.mp4 (default {d.clip_steps}; 0: the figure only)",
    )  # fmt: skip
    p.add_argument("--max-steps", type=int, help="cap episodes [steps] (quick checks)")
    p.add_argument("--reps", type=int, default=d.reps, help="bootstrap replications")
    p.add_argument(
        "--scenario", default=d.scenario, help=f"the detector part's scenario ({d.scenario})"
    )
    p.add_argument(
        "--detect-windows", type=int, default=d.detect_windows,
        help=f"the detector part's 100 ms windows (default {d.detect_windows}; 0: skip it)",
    )  # fmt: skip
    add_output(p, default=str(d.out))
    return p


def demo_config(argv: list[str]) -> Any:
    """The :class:`agents.demo.DemoConfig` of ``eventradar demo`` options."""
    from agents.demo import DemoConfig
    from agents.policies import split_policies

    a = demo_parser().parse_args(argv)
    return DemoConfig(
        a.env, tuple(split_policies(a.policies)), episodes=a.episodes, workers=a.workers,
        clip_steps=a.clip_steps, max_steps=a.max_steps, reps=a.reps, scenario=a.scenario,
        detect_windows=a.detect_windows, out=a.out,
    )  # fmt: skip


def demo_command(argv: list[str]) -> int:
    """``eventradar demo``: exit code 0, or 2 with a one-line message for a bad input."""
    from agents.demo import demo

    return _run("demo", argv, demo_config, demo)[0]


# --------------------------------------------------------------------------- benchmark
def benchmark_parser() -> argparse.ArgumentParser:
    from agents.benchmark import TASKS

    p = argparse.ArgumentParser(prog="eventradar benchmark", description=DESCRIPTIONS["benchmark"])
    p.add_argument("--tasks", default=",".join(TASKS), help="task names (EventRadar/<T>-v0)")
    p.add_argument("--algos", default="ppo", help="comma-separated SB3 algorithms to train")
    p.add_argument("--train-seeds", default="0-9", help="training seeds, e.g. 0-9 or 0,3")
    p.add_argument("--steps", type=int, help="training budget per run (default: the YAML's)")
    p.add_argument("--n-envs", type=int, default=2, help="training envs per run")
    p.add_argument("--episodes", type=int, default=10, help="held-out evaluation seeds")
    p.add_argument("--workers", type=int, default=2, help="parallel evaluation episodes")
    p.add_argument("--max-steps", type=int, help="cap every episode [steps] (quick checks only)")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    add_output(p, default="bench_out")
    p.add_argument(
        "--resume", action="store_true",
        help="keep a non-empty --out and reuse its finished runs (the rule's one exception)",
    )  # fmt: skip
    return p


def benchmark_config(argv: list[str]) -> Any:
    """The :class:`agents.benchmark.BenchmarkConfig` of ``eventradar benchmark`` options."""
    from agents.benchmark import BenchmarkConfig
    from agents.seeding import parse_seeds

    a = benchmark_parser().parse_args(argv)
    return BenchmarkConfig(
        _names(a.tasks), _names(a.algos), tuple(parse_seeds(a.train_seeds)), steps=a.steps,
        n_envs=a.n_envs, episodes=a.episodes, workers=a.workers, max_steps=a.max_steps,
        reps=a.reps, out=a.out, resume=a.resume,
    )  # fmt: skip


def benchmark_command(argv: list[str]) -> int:
    """``eventradar benchmark``: exit code 0, or 2 with a one-line message for a bad input."""
    from agents.benchmark import benchmark

    return _run("benchmark", argv, benchmark_config, benchmark)[0]


# --------------------------------------------------------------------------- replay
def replay_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventradar replay", description=DESCRIPTIONS["replay"])
    p.add_argument("recording", help="a recording directory or an event file")
    p.add_argument(
        "--policy", "--policies", dest="policies", required=True,
        help="comma-separated policy specs, as for eventradar evaluate",
    )  # fmt: skip
    p.add_argument("--mode", choices=("follow", "crop"), default="follow", help="replay mode")
    p.add_argument("--env-config", default="scan", help="env config name or YAML (sectors, ...)")
    p.add_argument("--seeds", default="0", help="episode seeds, e.g. 0-4 (default 0)")
    p.add_argument("--crop", help="crop mode: the virtual camera's WIDTHxHEIGHT [px]")
    p.add_argument("--hfov-deg", type=float, help="a bare event file's horizontal FOV [deg]")
    p.add_argument("--start-s", type=float, default=0.0, help="skip this much [s]")
    p.add_argument("--duration-s", type=float, help="replay at most this much [s]")
    add_output(p, default="out/replay")
    return p


def _crop_size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--crop {text!r}: expected WIDTHxHEIGHT, e.g. 640x360") from None
    return w, h


def replay_config(argv: list[str]) -> Any:
    """The :class:`agents.replay.ReplayConfig` of ``eventradar replay`` options."""
    from agents.policies import split_policies
    from agents.replay import ReplayConfig
    from agents.seeding import parse_seeds

    a = replay_parser().parse_args(argv)
    backend: dict[str, Any] = {"start_s": a.start_s}
    for key, value in (
        ("crop", _crop_size(a.crop)), ("hfov_deg", a.hfov_deg), ("duration_s", a.duration_s),
    ):  # fmt: skip
        if value is not None:
            backend[key] = value
    return ReplayConfig(
        a.recording, tuple(split_policies(a.policies)), mode=a.mode, env_config=a.env_config,
        backend=backend, seeds=tuple(parse_seeds(a.seeds)), out=a.out,
    )  # fmt: skip


def replay_command(argv: list[str]) -> int:
    """``eventradar replay``: exit code 0, or 2 with a one-line message for a bad input."""
    from agents.replay import replay

    return _run("replay", argv, replay_config, replay)[0]


# --------------------------------------------------------------------------- drive
def drive_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventradar drive", description=DESCRIPTIONS["drive"])
    p.add_argument("--protocol", choices=("gbl1", "mavlink"), required=True)
    p.add_argument("--port", required=True, help="device path or pyserial URL (socket://...)")
    p.add_argument(
        "--policy", required=True,
        help="raster, sector_raster, greedy, pretrained, ppo:PATH (as for eventradar evaluate)",
    )  # fmt: skip
    p.add_argument(
        "--source", default="sim", help="sim | replay:REC | camera:metavision[:SERIAL] | camera:dv"
    )
    p.add_argument("--env-config", default="scan", help="env config name or YAML")
    p.add_argument("--duration", default="60s", help="how long, e.g. 60s, 5min")
    p.add_argument("--record", help="write the session as a recording into this directory")
    add_output(p, default="out/drive", what="run record folder")
    p.add_argument("--binning", type=int, default=0, help="sim source: camera binning")
    p.add_argument("--hfov-deg", type=float, help="replay / camera source: horizontal FOV")
    p.add_argument("--crop", help="replay source: a WIDTHxHEIGHT virtual camera the gimbal points")
    p.add_argument("--shutdown", choices=("park", "relax"), default="park")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quiet", action="store_true", help="no status line")
    return p


def drive_config(argv: list[str]) -> Any:
    """The :class:`agents.drive.DriveConfig` of ``eventradar drive`` options."""
    from agents.drive import DriveConfig
    from er_core.io import parse_duration_us

    a = drive_parser().parse_args(attach_values(argv, ("--duration",)))
    options = {"hfov_deg": a.hfov_deg, "crop": _crop_size(a.crop)}
    options = {k: v for k, v in options.items() if v is not None}
    return DriveConfig(
        a.protocol, a.port, a.policy, source=a.source, env_config=a.env_config,
        duration_s=parse_duration_us(a.duration) * 1e-6, record=a.record, out=a.out,
        binning=a.binning, shutdown=a.shutdown, seed=a.seed, source_options=options,
        quiet=a.quiet,
    )  # fmt: skip


def drive_command(argv: list[str]) -> int:
    """``eventradar drive``: exit code 0, or 2 with a one-line message for a bad input or
    a device that does not answer."""
    from agents.drive import drive
    from er_core.gimbal import LinkError

    try:
        return _run("drive", argv, drive_config, drive)[0]
    except (LinkError, ImportError) as exc:
        print(f"eventradar drive: {exc}", file=sys.stderr)
        return 2


COMMANDS: dict[str, tuple[str, Callable[[list[str]], int]]] = {
    "demo": (
        "the main job: detector table, raster vs greedy vs the shipped policy, a clip",
        demo_command,
    ),
    "train": ("train an SB3 agent on a scan-scheduling env (agents.train)", train_command),
    "evaluate": (
        "compare scan policies on held-out scenario seeds (agents.evaluate)",
        evaluate_command,
    ),
    "benchmark": (
        "the RL benchmark: train, evaluate, leaderboard (docs/benchmark.md)",
        benchmark_command,
    ),
    "replay": (
        "scan policies on a recording, per-sector latencies (agents.replay)",
        replay_command,
    ),
    "drive": ("a scan policy on a real or emulated gimbal, in real time", drive_command),
}
"""name -> (one-line help, function taking the remaining argv and returning an exit code)."""
