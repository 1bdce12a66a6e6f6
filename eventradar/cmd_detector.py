"""The detector's commands: ``detect``, ``calibrate``, ``ablate``, ``train-verifier``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable

from eventradar.options import add_output


def train_verifier(argv: list[str]) -> int:
    from er_core.chg.train import main as train_main

    return train_main(argv, prog="eventradar train-verifier")


def _run_detector(args, adjust: Callable | None = None):
    """The detector of ``args.config`` (defaults without; ``adjust`` edits its pipeline
    config) and ``args.scorer`` run over the recording ``args.recording``: returns
    (pipeline config, sage config, verifier, DetectionRun)."""
    from er_core.chg import HarmonicVerifier
    from er_core.detect import detect_windows, recording_windows, window_count
    from er_core.io.recording import read_recording
    from er_core.pipeline import EventRadar, PipelineConfig
    from er_core.sage import SageConfig

    rec = read_recording(args.recording)
    pipe, sage = PipelineConfig.default(), SageConfig.default()
    if args.config:
        pipe = PipelineConfig.from_yaml(args.config)
        sage = SageConfig.from_yaml(args.config)
    if adjust is not None:
        pipe = adjust(pipe)
    verifier = HarmonicVerifier.pretrained(scorer=args.scorer)
    radar = EventRadar(rec.camera, pipe, sage=sage, verifier=verifier)
    windows = recording_windows(rec, pipe.window_us)
    total = window_count(rec.poses.t0_us, rec.poses.t1_us, pipe.window_us)
    run = detect_windows(radar, windows, progress=not args.no_progress, total=total)
    return pipe, sage, verifier, run


def _adjust(args) -> Callable:
    """The edit of the pipeline config that ``detect``'s options ask for."""
    import dataclasses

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

    return adjust


def detect_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="eventradar detect")
    parser.add_argument("recording", help="recording directory (events, poses.csv, labels.csv)")
    parser.add_argument("--config", help="YAML with pipeline: and sage: sections")
    parser.add_argument(
        "--scorer", default="chg", choices=("chg", "comb", "cs", "fft", "count", "hsum")
    )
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
    add_output(parser, default="out/detect")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def detect(argv: list[str]) -> int:
    args = detect_parser().parse_args(argv)
    import dataclasses

    from er_core.config import ConfigError, to_mapping
    from er_core.detect import TABLE_LEGEND, paper_table, track_summary, write_outputs
    from er_core.io.recording import RecordingError
    from er_core.outputs import output_folder
    from er_core.runrecord import write_run_record

    try:
        with output_folder(args.out, overwrite=args.overwrite) as out:
            pipe, sage, _, run = _run_detector(args, _adjust(args))
            report = run.report(strata=("state", "model"))
            confirmed = run.report(select="confirmed")
            tracks = track_summary(run)
            write_outputs(run, report, out, confirmed)
            write_run_record(
                out,
                ["eventradar", "detect", *argv],
                config={"pipeline": to_mapping(pipe), "sage": to_mapping(sage)},
                scorer=args.scorer,
                recording=str(args.recording),
                tracks=dataclasses.asdict(tracks),
            )
    except (RecordingError, ConfigError, ValueError, FileExistsError) as exc:
        print(f"eventradar detect: {exc}", file=sys.stderr)
        return 2
    print(paper_table(report, confirmed=confirmed))
    print(f"\n{TABLE_LEGEND}\n\n{tracks.text()}")
    print(f"{len(run.t_us)} windows; outputs in {out}/")
    return 0


def calibrate(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar calibrate")
    parser.add_argument("recording", help="a drone-free recording of the site")
    parser.add_argument("--fp-per-window", type=float, default=0.1, help="budget (default 0.1)")
    parser.add_argument("--config", help="YAML with pipeline: and sage: sections (the base)")
    parser.add_argument("--scorer", default="chg", choices=("chg", "comb", "cs", "fft"))
    parser.add_argument("--out", required=True, help="YAML to write (for detect --config)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    import dataclasses

    import yaml

    from er_core.config import ConfigError, to_mapping
    from er_core.detect import site_threshold
    from er_core.io.recording import RecordingError
    from er_core.outputs import prepare_output_file

    try:
        out = prepare_output_file(args.out, overwrite=args.overwrite)
        pipe, sage, verifier, run = _run_detector(args)
        thr, info = site_threshold(run, args.fp_per_window)
    except (RecordingError, ConfigError, ValueError, FileExistsError) as exc:
        print(f"eventradar calibrate: {exc}", file=sys.stderr)
        return 2
    from er_core.runrecord import run_record

    pipe = dataclasses.replace(pipe, threshold=thr)
    out.parent.mkdir(parents=True, exist_ok=True)
    doc = {"pipeline": to_mapping(pipe), "sage": to_mapping(sage)}
    # the run record, as every command writes it (detect --config reads only the sections)
    doc["run"] = run_record(
        ["eventradar", "calibrate", *argv], scorer=args.scorer, recording=str(args.recording),
        threshold=thr, result=dict(info),
    )  # fmt: skip
    head = (f"# eventradar calibrate {args.recording} --fp-per-window {args.fp_per_window} "
            f"(scorer {args.scorer}): {info}\n")  # fmt: skip
    out.write_text(head + yaml.safe_dump(doc, sort_keys=False))
    print(f"threshold {thr:.4f} (verifier's own {verifier.threshold:.4f}): "
          f"{info['fp_per_window']:.3f} false detections per window over {info['windows']} "
          f"windows; written to {out} (use: eventradar detect REC --config {out})")  # fmt: skip
    return 0


def ablate(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar ablate")
    add_output(parser, default="out/ablate")
    parser.add_argument("--scale", type=float, default=1.0, help="fraction of the benchmark")
    parser.add_argument(
        "--propeller-gain",
        type=float,
        default=None,
        help="replace the scenarios' propeller_gain (the simulator's uncalibrated yield)",
    )
    args = parser.parse_args(argv)
    from er_core.outputs import output_folder

    try:
        with output_folder(args.out, overwrite=args.overwrite) as out:
            import torch

            from er_core.ablate import BENCHMARK, run_ablations
            from er_core.runrecord import write_run_record

            torch.set_num_threads(1)
            result = run_ablations(out, scale=args.scale, propeller_gain=args.propeller_gain)
            config = {"benchmark": [list(b) for b in BENCHMARK], "scale": args.scale,
                      "propeller_gain": args.propeller_gain}  # fmt: skip
            write_run_record(out, ["eventradar", "ablate", *argv], config=config, result=result)
    except (FileExistsError, ValueError) as exc:
        print(f"eventradar ablate: {exc}", file=sys.stderr)
        return 2
    return 0


COMMANDS = {
    "detect": ("run the detector on a recording and print the paper's metrics table", detect),
    "calibrate": (
        "site threshold: the detector's FP/window budget on a drone-free recording",
        calibrate,
    ),
    "ablate": ("the paper's proposal and scoring ablations on the simulated benchmark", ablate),
    "train-verifier": (
        "train the CHG-LISTA harmonic verifier (er_core.chg.train)",
        train_verifier,
    ),
}
