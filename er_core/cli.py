"""The ``eventradar`` command line: one sub-command per job, dispatched through a registry."""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import er_core

# name -> (help, function taking the remaining argv and returning an exit code)
COMMANDS: dict[str, tuple[str, Callable[[list[str]], int]]] = {}


def command(name: str, help: str) -> Callable[[Callable[[list[str]], int]], Callable]:
    def register(fn: Callable[[list[str]], int]) -> Callable[[list[str]], int]:
        COMMANDS[name] = (help, fn)
        return fn

    return register


@command("demo", "compare raster, greedy and the shipped policy on the default task")
def _demo(argv: list[str]) -> int:
    from agents.demo import main as demo_main

    return demo_main(argv)


@command("train", "train an SB3 agent on a scan-scheduling env (agents.train)")
def _train(argv: list[str]) -> int:
    from agents.train import main as train_main

    return train_main(argv)


@command("evaluate", "compare scan policies on held-out scenario seeds (agents.evaluate)")
def _evaluate(argv: list[str]) -> int:
    from agents.evaluate import main as evaluate_main

    return evaluate_main(argv)


@command("benchmark", "the RL benchmark: train, evaluate, leaderboard (docs/benchmark.md)")
def _benchmark(argv: list[str]) -> int:
    from agents.benchmark import main as benchmark_main

    return benchmark_main(argv)


@command("bench", "run the performance suite in bench/ (source checkout) and print tables")
def _bench(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar bench")
    parser.add_argument("names", nargs="*", help="benchmark names (default: all), e.g. sage")
    args = parser.parse_args(argv)
    bench_dir = Path(er_core.__file__).resolve().parent.parent / "bench"
    scripts = sorted(bench_dir.glob("bench_*.py"))
    if not scripts:
        print(f"no benchmarks found under {bench_dir} (they live in the source checkout)",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.names:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in args.names]
    rc = 0
    for script in scripts:
        print(f"== {script.stem} ==", flush=True)
        rc |= subprocess.call([sys.executable, str(script)])
    return rc


@command("train-verifier", "train the CHG-LISTA harmonic verifier (er_core.chg.train)")
def _train_verifier(argv: list[str]) -> int:
    from er_core.chg.train import main as train_main

    return train_main(argv)


@command("simulate", "write a synthetic recording (events + poses + labels) from a scenario")
def _simulate(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar simulate")
    parser.add_argument(
        "--scenario", default="default", help="scenario YAML path or name in configs/scenarios"
    )
    parser.add_argument("--out", required=True, help="recording directory to create")
    parser.add_argument("--duration", default="10s", help="e.g. 30s, 500ms (default 10s)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument("--format", choices=("npy", "h5"), default="npy", help="event file")
    args = parser.parse_args(argv)
    from er_core.config import ConfigError
    from er_core.io.recording import parse_duration_us
    from er_core.sim.config import load_scenario
    from er_core.sim.record import simulate

    try:
        cfg = load_scenario(args.scenario)
        duration_us = parse_duration_us(args.duration)
        simulate(
            cfg, args.out, duration_us, args.seed, events_format=args.format,
            command=["eventradar", "simulate", *argv],
        )  # fmt: skip
    except (ConfigError, ValueError, FileExistsError, ImportError) as exc:
        print(f"eventradar simulate: {exc}", file=sys.stderr)
        return 2
    return 0


def _run_detector(args, adjust: Callable | None = None):
    """The detector of ``args.config`` (defaults without; ``adjust`` edits its pipeline
    config) and ``args.scorer`` run over the recording ``args.recording``: returns
    (pipeline config, sage config, verifier, DetectionRun)."""
    from er_core.chg import HarmonicVerifier
    from er_core.detect import detect_windows, recording_windows
    from er_core.io.recording import read_recording
    from er_core.pipeline import EventRadar, PipelineConfig
    from er_core.sage import SageConfig

    rec = read_recording(args.recording)
    pipe, sage = PipelineConfig(), SageConfig()
    if args.config:
        pipe = PipelineConfig.from_yaml(args.config)
        sage = SageConfig.from_yaml(args.config)
    if adjust is not None:
        pipe = adjust(pipe)
    verifier = HarmonicVerifier.pretrained(scorer=args.scorer)
    radar = EventRadar(rec.camera, pipe, sage=sage, verifier=verifier)
    windows = recording_windows(rec, pipe.window_us)
    return pipe, sage, verifier, detect_windows(radar, windows, progress=not args.no_progress)


@command("detect", "run the detector on a recording and print the paper's metrics table")
def _detect(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar detect")
    parser.add_argument("recording", help="recording directory (events, poses.csv, labels.csv)")
    parser.add_argument("--config", help="YAML with pipeline: and sage: sections")
    parser.add_argument("--scorer", default="chg", choices=("chg", "comb", "cs", "fft", "count"))
    parser.add_argument("--proposal", default="adaptive", choices=("adaptive", "frame", "tile"))
    parser.add_argument(
        "--threshold",
        type=float,
        help="per-window acceptance (default: the pipeline's, else the scorer's)",
    )
    parser.add_argument(
        "--pool-windows",
        type=int,
        help="windows of harmonic evidence pooled per bearing (1: per window, the paper's; "
        "default: the config's, 1 for --scorer count)",
    )
    parser.add_argument("--out", default="out/detect", help="output directory")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    import dataclasses

    from er_core.config import ConfigError, to_mapping
    from er_core.detect import paper_table, write_outputs
    from er_core.io.recording import RecordingError

    def adjust(pipe):
        pipe = dataclasses.replace(pipe, proposal=args.proposal)
        if args.threshold is not None:
            pipe = dataclasses.replace(pipe, threshold=args.threshold)
        pool = args.pool_windows
        if pool is None and args.scorer == "count":
            pool = 1  # an event count has no spectrum to pool
        if pool is not None:
            pipe = dataclasses.replace(
                pipe, integration=dataclasses.replace(pipe.integration, windows=pool)
            )
        return pipe

    try:
        pipe, sage, _, run = _run_detector(args, adjust)
        report = run.report(strata=("state", "model"))
        confirmed = run.report(select="confirmed")
    except (RecordingError, ConfigError, ValueError) as exc:
        print(f"eventradar detect: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    write_outputs(run, report, out, confirmed)
    _write_run_record(
        out,
        argv,
        {
            "pipeline": to_mapping(pipe),
            "sage": to_mapping(sage),
            "scorer": args.scorer,
            "recording": str(args.recording),
        },
    )
    print(paper_table(report, confirmed=confirmed))
    n_conf = sum(t.confirmed for t in run.tracks)
    print(f"\n{len(run.t_us)} windows, {n_conf} confirmed tracks; outputs in {out}/")
    return 0


@command("calibrate", "site threshold: the detector's FP/window budget on a drone-free recording")
def _calibrate(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar calibrate")
    parser.add_argument("recording", help="a drone-free recording of the site")
    parser.add_argument("--fp-per-window", type=float, default=0.1, help="budget (default 0.1)")
    parser.add_argument("--config", help="YAML with pipeline: and sage: sections (the base)")
    parser.add_argument("--scorer", default="chg", choices=("chg", "comb", "cs", "fft"))
    parser.add_argument("--out", required=True, help="YAML to write (for detect --config)")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    import dataclasses

    import yaml

    from er_core.config import ConfigError, to_mapping
    from er_core.detect import site_threshold
    from er_core.io.recording import RecordingError

    try:
        pipe, sage, verifier, run = _run_detector(args)
        thr, info = site_threshold(run, args.fp_per_window)
    except (RecordingError, ConfigError, ValueError) as exc:
        print(f"eventradar calibrate: {exc}", file=sys.stderr)
        return 2
    pipe = dataclasses.replace(pipe, threshold=thr)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"pipeline": to_mapping(pipe), "sage": to_mapping(sage)}
    head = (f"# eventradar calibrate {args.recording} --fp-per-window {args.fp_per_window} "
            f"(scorer {args.scorer}): {info}\n")  # fmt: skip
    out.write_text(head + yaml.safe_dump(doc, sort_keys=False))
    print(f"threshold {thr:.4f} (verifier's own {verifier.threshold:.4f}): "
          f"{info['fp_per_window']:.3f} false detections per window over {info['windows']} "
          f"windows; written to {out} (use: eventradar detect REC --config {out})")  # fmt: skip
    return 0


@command("ablate", "the paper's proposal and scoring ablations on the simulated benchmark")
def _ablate(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar ablate")
    parser.add_argument("--out", default="out/ablate", help="output directory")
    parser.add_argument("--scale", type=float, default=1.0, help="fraction of the benchmark")
    parser.add_argument(
        "--propeller-gain",
        type=float,
        default=None,
        help="replace the scenarios' propeller_gain (the simulator's uncalibrated yield)",
    )
    args = parser.parse_args(argv)
    import torch

    from er_core.ablate import BENCHMARK, run_ablations

    torch.set_num_threads(1)
    out = Path(args.out)
    result = run_ablations(out, scale=args.scale, propeller_gain=args.propeller_gain)
    resolved = {"benchmark": [list(b) for b in BENCHMARK], "scale": args.scale,
                "propeller_gain": args.propeller_gain, "result": result}  # fmt: skip
    _write_run_record(out, ["ablate", *argv], resolved)
    return 0


def _write_run_record(out: Path, argv: list[str], resolved: dict) -> None:
    """run.yaml beside a command's outputs: command, resolved config, version."""
    import yaml

    record = {"command": ["eventradar", *argv], "version": er_core.__version__, **resolved}
    (out / "run.yaml").write_text(yaml.safe_dump(record, sort_keys=False))


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: eventradar <command> [options]\n\ncommands:")
        for name, (help_text, _) in COMMANDS.items():
            print(f"  {name:<16} {help_text}")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"eventradar: unknown command {name!r} (valid: {', '.join(COMMANDS)})",
              file=sys.stderr)  # fmt: skip
        return 2
    return COMMANDS[name][1](rest)


if __name__ == "__main__":
    sys.exit(main())
