"""The demo (``eventradar demo``, what ``make demo`` runs): the project's main job in three
parts, :func:`demo` of a :class:`DemoConfig`. Every number it prints is computed in the run.

1. **The detector** (SAGE -> CHG-LISTA -> evidence -> tracks) on a few seconds of a
   simulated scenario (``static_windows``: five hovering drones at 700-1500 m), stepped in
   memory: the paper's table (overall, on confirmed tracks, the paper's field-data row),
   its legend and the tracks against the drones; the full table by range, the detections
   and the figure in ``out/detector/`` (the files of ``eventradar detect``).
2. **Scan policies** on ``EventRadar/Scan-v0`` (two intruders approaching a site with
   three protected sectors): raster, greedy and the shipped policy (``pretrained``:
   ``agents/pretrained/ppo_scan.zip``) on the same first held-out seed(s), full episodes;
   a short table, then what the seeds allow: fewer than 10 are too few to rank, and the
   ranking to read is the published 10-seed leaderboard (``docs/benchmark.md``). When the
   checkout holds that leaderboard's raw episodes (``docs/results/scan_v0/episodes.csv``),
   the demo checks that its episodes are the same ones (same return, same detections).
   The files of ``eventradar evaluate`` are in ``out/policies/``.
3. **One episode shown**: the last policy's episode on the first seed, as ``out/clip.mp4``
   (the env's panel of its first ``clip_steps`` windows, with the panel's legend) and
   ``out/episode.png`` (the whole episode: gimbal, drones, detections; with a legend),
   rendered while part 2 plays it.

``out/run.yaml`` records the demo (command, versions, seeds, wall time); each part's
folder has its own. No network, no GPU; about 2-3 minutes on two free cores.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DEFAULT_POLICIES = ("raster", "greedy", "pretrained")
LEADERBOARD = "docs/benchmark.md"
PUBLISHED_EPISODES = Path("docs") / "results" / "scan_v0" / "episodes.csv"
"""The published leaderboard's raw episodes, relative to the checkout."""
PUBLISHED_SCORES = PUBLISHED_EPISODES.with_name("scores.csv")
"""The published leaderboard's normalised scores (IQM with its 95 % CI per policy)."""
PUBLISHED_ENV = "EventRadar/Scan-v0"
RANKING_SEEDS = 10  # the benchmark protocol's held-out seeds


@dataclass(frozen=True)
class DemoConfig:
    """The demo's options.

    Args:
        env_id: the env id of the policy comparison.
        policies: policy specs, as for :class:`agents.evaluate.EvaluateConfig`; the clip
            shows the last one.
        episodes: held-out seeds per policy.
        workers: parallel episode processes.
        clip_steps: windows in ``clip.mp4`` (0: the figure only).
        max_steps: cap on the episode length [windows] (quick checks); None: the id's.
        reps: bootstrap replications.
        scenario: the detector part's simulated scenario.
        scenario_seed: its seed.
        detect_windows: its length [100 ms windows] (0: no detector part).
        out: output directory.
    """

    env_id: str = PUBLISHED_ENV
    policies: tuple[str, ...] = DEFAULT_POLICIES
    episodes: int = 1
    workers: int = 2
    clip_steps: int = 600
    max_steps: int | None = None
    reps: int = 1000
    scenario: str = "static_windows"
    scenario_seed: int = 1
    detect_windows: int = 60
    out: Path = Path("demo_out")

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "policies", tuple(self.policies))
        if self.clip_steps < 0:
            raise ValueError(f"clip_steps={self.clip_steps} must be >= 0")
        if self.detect_windows < 0:
            raise ValueError(f"detect_windows={self.detect_windows} must be >= 0")
        if self.episodes < 1:
            raise ValueError(f"episodes={self.episodes} must be >= 1")

    def evaluation(self) -> Any:
        """The :class:`agents.evaluate.EvaluateConfig` of part 2 (no normalised scores:
        their random and oracle runs would double the time)."""
        from agents.evaluate import EvaluateConfig

        return EvaluateConfig(
            self.policies, env_id=self.env_id, episodes=self.episodes, max_steps=self.max_steps,
            reps=self.reps, workers=self.workers, normalise=False, out=self.out / "policies",
            clip=self.policies[-1], clip_steps=self.clip_steps,
        )  # fmt: skip


def demo(cfg: DemoConfig, command: Sequence[str] = ()) -> dict[str, Any]:
    """Run the demo (see the module docstring); returns its run record (``out/run.yaml``).

    Raises:
        ValueError, FileNotFoundError, gymnasium.error.Error: as
            :func:`agents.evaluate.evaluate` (checked before anything runs).
    """
    import er_core
    from agents.records import write_record

    t0 = time.perf_counter()
    ev = cfg.evaluation()
    _check(cfg, ev)
    print(f"EventRadar {er_core.__version__} demo: the detector on a simulated scenario, then "
          f"scan policies compared on {cfg.env_id}, one episode rendered; outputs in "
          f"{cfg.out}/", flush=True)  # fmt: skip
    config = {"detector": {"scenario": cfg.scenario, "windows": cfg.detect_windows},
              "policies": {"env_id": cfg.env_id, "policies": list(cfg.policies)}}  # fmt: skip
    seeds = {"scenario": cfg.scenario_seed, "episodes": _seeds(ev)}
    write_record(cfg.out, command, cfg, config=config, seeds=seeds)
    parts = {}
    if cfg.detect_windows > 0:
        parts["detector"] = detector_part(cfg, command)
    parts["policies"] = policies_part(cfg, ev, command)
    wall = time.perf_counter() - t0
    record = write_record(cfg.out, command, cfg, config=config, seeds=seeds,
                          wall_time_s=round(wall, 1), results=parts)  # fmt: skip
    print(f"\ndemo done in {wall:.0f} s; outputs in {cfg.out}/ (detector/, policies/, "
          "clip.mp4, episode.png, run.yaml)")  # fmt: skip
    return record


def _check(cfg: DemoConfig, ev: Any) -> None:
    """Fail on a bad env id, policy spec or scenario before anything runs or is written."""
    import gymnasium as gym

    import er_env  # noqa: F401
    from agents.evaluate import plan_entries
    from er_core.sim.config import load_scenario

    gym.spec(ev.env_id)
    plan_entries(ev.policies, normalise=False)
    if cfg.detect_windows > 0:
        load_scenario(cfg.scenario)


def _seeds(ev: Any) -> list[int]:
    from agents.seeding import held_out_seeds

    return held_out_seeds(ev.episodes)


# --------------------------------------------------------------------------- part 1
def detector_part(cfg: DemoConfig, command: Sequence[str]) -> dict[str, Any]:
    """Part 1: the detector on ``cfg.detect_windows`` simulated windows; its table, legend
    and track summary printed, the files of ``eventradar detect`` in ``out/detector``."""
    import dataclasses

    import torch

    from er_core import detect
    from er_core.config import to_mapping
    from er_core.pipeline import EventRadar
    from er_core.runrecord import write_run_record
    from er_core.sim import SyntheticWorld
    from er_core.sim.config import load_scenario

    torch.set_num_threads(1)
    scen = load_scenario(cfg.scenario)
    n = cfg.detect_windows
    seconds = n * scen.window_us * 1e-6
    print(f"\n[1/3] the detector (SAGE -> CHG-LISTA -> evidence per bearing -> tracks) on "
          f"{seconds:g} s of scenario {cfg.scenario} (seed {cfg.scenario_seed}: "
          f"{scen.description}), simulated in memory", flush=True)  # fmt: skip
    world = SyntheticWorld(scen, seed=cfg.scenario_seed)
    radar = EventRadar(world.camera)
    run = detect.detect_windows(radar, detect.world_windows(world, n), progress=True, total=n)
    report = run.report(strata=("state", "model"))
    confirmed = run.report(select="confirmed")
    tracks = detect.track_summary(run)
    out = cfg.out / "detector"
    detect.write_outputs(run, report, out, confirmed)
    write_run_record(
        out, list(command) or ["eventradar", "demo"], seeds=cfg.scenario_seed,
        config={"scenario": cfg.scenario, "windows": n, "pipeline": to_mapping(radar.cfg)},
        tracks=dataclasses.asdict(tracks),
    )  # fmt: skip
    print(detect.paper_table(report, confirmed=confirmed, by_range=False))
    print(f"{detect.TABLE_LEGEND}\n{tracks.text()}")
    print(f"{n} windows; by range, detections and figure: {out}/ (table.md, detect.png). A "
          f"longer recording: eventradar simulate --scenario {cfg.scenario} --seed "
          f"{cfg.scenario_seed} --duration 20s --out rec/ && eventradar detect rec/")  # fmt: skip
    return {"windows": n, "overall": report.overall, "tracks": dataclasses.asdict(tracks)}


# --------------------------------------------------------------------------- part 2
def policies_part(cfg: DemoConfig, ev: Any, command: Sequence[str]) -> dict[str, Any]:
    """Part 2 (and 3, rendered in it): the policies on the held-out seeds; a short table,
    what the seeds allow, the check against the published episodes."""
    from agents.evaluate import evaluate

    seeds = _seeds(ev)
    cap = f"at most {ev.max_steps} windows" if ev.max_steps else "full episodes"
    print(f"\n[2/3] scan policies on {cfg.env_id} (drones approach a site with protected "
          f"sectors; find each before it breaches): {', '.join(cfg.policies)} on "
          f"{len(seeds)} held-out seed(s) "
          f"{', '.join(map(str, seeds))}, {cap}, {cfg.workers} worker(s); "
          f"{cfg.policies[-1]}'s episode on seed {seeds[0]} is also rendered",
          flush=True)  # fmt: skip
    evaluate(ev, list(command) or ["eventradar", "demo"], show=False)
    rows = summary_rows(ev.out)
    print(summary_table(rows))
    drones = sum(int(r["detected"].split("/")[1]) for r in rows) // max(1, len(rows))
    verdict = ranking_note(len(seeds), drones, ev.max_steps)
    print(verdict)
    published = published_ranking(cfg.env_id, [r["policy"] for r in rows])
    check = published_check(cfg.env_id, ev.max_steps, ev.out / "episodes.csv")
    print(f"{published}\n{check}")
    shown = _move_shown(ev.out, cfg.out)
    print(f"per-sector tables and latency CDFs: {ev.out}/ (sectors.md, latency_cdf.png)")
    print(f"\n[3/3] {cfg.policies[-1]}'s episode on seed {seeds[0]}: {shown}")
    return {"seeds": seeds, "rows": rows, "ranking": verdict, "published": published,
            "published_check": check}  # fmt: skip


def summary_rows(out: Path) -> list[dict[str, Any]]:
    """One row per policy from the evaluation's own files (``sectors.csv``'s ``all`` rows and
    ``episodes.csv``): drones detected, breaches, KM median latency, false tracks, return."""
    with (out / "sectors.csv").open() as f:
        sectors = {r["policy"]: r for r in csv.DictReader(f) if r["sector"] == "all"}
    with (out / "episodes.csv").open() as f:
        episodes = list(csv.DictReader(f))
    rows = []
    for policy, s in sectors.items():
        mine = [e for e in episodes if e["policy"] == policy]
        rows.append(
            {
                "policy": policy,
                "detected": f"{s['detected']}/{s['drones']}",
                "breaches": int(s["breaches"]),
                "median_latency_s": _num(s["lat_median_s"]),
                "false_per_min": _num(s["false_per_min"]),
                "mean_return": sum(float(e["return"]) for e in mine) / max(1, len(mine)),
            }
        )
    return rows


def _num(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def summary_table(rows: list[dict[str, Any]]) -> str:
    """The printed table of :func:`summary_rows`."""
    from agents.evaluate import markdown_table

    return markdown_table(
        rows, ("policy", "detected", "breaches", "median_latency_s", "false_per_min",
               "mean_return"),
    )  # fmt: skip


def ranking_note(n_seeds: int, drones: int, max_steps: int | None) -> str:
    """What ``n_seeds`` seeds (``drones`` drones per policy) allow, and where the ranking is."""
    where = (f"the ranking is the published leaderboard, {LEADERBOARD}: {RANKING_SEEDS} "
             "seeds, full episodes, normalised IQM with 95 % CIs, per-sector "
             "latencies")  # fmt: skip
    if max_steps is not None:
        return f"episodes capped at {max_steps} windows: not comparable to any ranking; {where}"
    if n_seeds < RANKING_SEEDS:
        return (f"{n_seeds} seed{'s' if n_seeds > 1 else ''} ({drones} drones per policy): too "
                f"few to rank, one drone more or less reorders this table; {where}")  # fmt: skip
    return (f"{n_seeds} seeds: for the normalised IQM with its CI, run eventradar evaluate "
            f"(it adds the random and oracle references); {where}")  # fmt: skip


def _checkout(relative: Path) -> Path:
    """A file of the source checkout (absent from an installed package)."""
    return Path(__file__).resolve().parents[1] / relative


def published_ranking(env_id: str, policies: Sequence[str]) -> str:
    """The published leaderboard's order of ``policies`` by normalised IQM, and which of
    their 95 % CIs overlap the first's, read from the checkout's :data:`PUBLISHED_SCORES`."""
    path = _checkout(PUBLISHED_SCORES)
    if env_id != PUBLISHED_ENV or not path.is_file():
        return f"(the published scores, {PUBLISHED_SCORES}, are not here or not of {env_id})"
    with path.open() as f:
        scores = {r["policy"]: r for r in csv.DictReader(f)}
    ranked = sorted((p for p in policies if p in scores), key=lambda p: -float(scores[p]["iqm"]))
    if not ranked:
        return f"(none of {', '.join(policies)} is in {PUBLISHED_SCORES})"
    top = scores[ranked[0]]
    overlap = [p for p in ranked[1:] if float(scores[p]["iqm_hi"]) >= float(top["iqm_lo"])]
    text = (f"published ({PUBLISHED_SCORES}, {top['seeds']} seeds), by normalised IQM: "
            f"{' > '.join(ranked)}")  # fmt: skip
    if overlap:
        text += f"; the 95 % CI of {ranked[0]} overlaps those of {', '.join(overlap)}"
    return text


def published_check(env_id: str, max_steps: int | None, episodes_csv: Path) -> str:
    """Whether this run's episodes are the published leaderboard's own (same policy and
    seed: same steps, detections and return to 1e-6), from the checkout's
    :data:`PUBLISHED_EPISODES`; a sentence either way."""
    path = _checkout(PUBLISHED_EPISODES)
    if env_id != PUBLISHED_ENV or max_steps is not None:
        return f"(no check against {PUBLISHED_EPISODES}: it holds full {PUBLISHED_ENV} episodes)"
    if not path.is_file():
        return f"(no check against the published episodes: {PUBLISHED_EPISODES} is not here)"
    with path.open() as f:
        published = {(r["policy"], r["seed"]): r for r in csv.DictReader(f)}
    with episodes_csv.open() as f:
        mine = list(csv.DictReader(f))
    same, differ, absent = 0, [], 0
    for r in mine:
        p = published.get((r["policy"], r["seed"]))
        if p is None:
            absent += 1
        elif (p["steps"], p["detected"]) == (r["steps"], r["detected"]) and math.isclose(
            float(p["return"]), float(r["return"]), rel_tol=0, abs_tol=1e-6
        ):
            same += 1
        else:
            differ.append(f"{r['policy']} seed {r['seed']}")
    text = (f"{same} of {len(mine)} episodes are the published run's own "
            f"({PUBLISHED_EPISODES}: same steps, detections and return)")  # fmt: skip
    if differ:
        text += f"; differing: {', '.join(differ)} (the code changed since that run)"
    if absent:
        text += f"; {absent} not in it (another policy or seed)"
    return text


def _move_shown(ev_out: Path, out: Path) -> str:
    """The shown episode's clip and figure, from the evaluation's folder to ``out``."""
    kept = []
    for name in ("clip.mp4", "episode.png"):
        if (ev_out / name).is_file():
            (ev_out / name).replace(out / name)
            kept.append(str(out / name))
    what = {
        "clip.mp4": "the env's panel window by window, legend at its foot",
        "episode.png": "the whole episode: gimbal, drones, watched / detected / breached",
    }
    return "; ".join(f"{k} ({what[Path(k).name]})" for k in kept) or "nothing rendered"
