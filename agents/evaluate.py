"""Compare scan policies on the same held-out scenarios: :func:`evaluate` of an
:class:`EvaluateConfig`.

```python
from agents.evaluate import EvaluateConfig, evaluate
evaluate(EvaluateConfig(("raster", "greedy", "ppo:runs/x/model.zip"), episodes=10,
                        out="out/evaluate"))
```
(``eventradar evaluate --policies raster,greedy,ppo:runs/x/model.zip --episodes 10`` builds
the same config, see :mod:`eventradar.cmd_agents`).

Every policy plays every scenario seed (paired: policy A and B see the same intruders and
noise in episode k). Default seeds: the first ``episodes`` of ``er_env.TEST_SEEDS``.
Outputs under ``out``:

=====================  ==================================================================
``episodes.csv``       one row per policy and episode: return, reward components, steps,
                       duration, drones, detections, breaches, false tracks, score
``targets.csv``        one row per policy, episode and drone: sector, priority, watched
                       time, detected, latency or censoring time, breached
``sectors.md/.csv``    per policy and protected sector (and ``unsectored``, ``all``)
``scores.md/.csv``     normalised score: IQM, mean, median with 95 % CIs; P(> raster)
                       (not with ``--no-normalise``)
``latency_cdf.png``    Kaplan-Meier latency CDF per sector, one line per policy
``profile.png``        rliable performance profile of the normalised scores (idem)
``run.yaml``           the run record (:mod:`agents.records`): command, versions, machine,
                       ``config`` (resolved: env, seeds, policies, score), ``seeds``,
                       ``args`` (the :class:`EvaluateConfig`), then wall time and notes
=====================  ==================================================================

Definitions (see ``er_env.task``). A drone belongs to the sector in which it was first
watched (or detected, or breached). **p_detect**: detected (before any breach: a breached
drone is resolved and can no longer be detected) over the drones of the sector, pending ones
at the episode end counting as missed. **Latency**: from the first watched window to the
first confirmed track (0 if confirmed before being watched); a missed drone is *censored* at
the time it was watched until it breached or the episode ended, and ``lat_median_s`` /
``lat_p90_s`` are Kaplan-Meier quantiles (``er_core.metrics.latency_stats``; ``-`` = the
estimate never reaches that fraction), while ``lat_mean_s`` averages the detected drones
only. A drone never watched nor detected has no latency and stays out of it; one that was
also never breached (still far away at the episode end) has no sector and is in
``targets.csv`` only. **False
tracks**: confirmed tracks near no drone, in the sector containing their bearing at
confirmation, per minute of evaluated time. **Score**: the episode return (the env's
reward, ``info["rewards"]`` summed), normalised per seed as (R - R_random) /
(R_oracle - R_random), so random = 0 and oracle = 1 (``random`` and ``oracle`` are run for
that even when not asked for; a seed on which they tie has no score). IQM, mean and median
over seeds with stratified-bootstrap 95 % CIs and the probability of improvement over
``raster`` come from rliable (:mod:`agents.stats`).
"""

from __future__ import annotations

import csv
import math
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

NORMALISERS = ("random", "oracle")
REFERENCE = "raster"  # probability of improvement is reported against this baseline
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class EvaluateConfig:
    """One evaluation: everything :func:`evaluate` takes.

    Args:
        policies: policy specs (:mod:`agents.policies`): ``("raster", "ppo:runs/x/model.zip")``.
        env_id: the env id every policy plays.
        episodes: episodes per policy; None: 10, or as many as ``seeds``.
        seeds: scenario seeds; None: the first ``episodes`` TEST_SEEDS.
        max_steps: cap on the episode length [windows] (TimeLimit); None: the id's.
        reps: bootstrap replications of the confidence intervals.
        workers: episodes run in parallel processes.
        cache: directory of finished episodes to reuse and extend; None: no cache.
        normalise: the normalised scores (and the random / oracle runs they need).
        out: output directory.
        clip: a spec of ``policies`` whose episode on the first seed is shown: the env's
            panel of its first ``clip_steps`` windows in ``out/clip.mp4``, the whole
            episode in ``out/episode.png`` (:mod:`agents.episode_view`); None: neither.
        clip_steps: windows in the clip (0: the figure only).

    Raises:
        TypeError: ``policies`` is a single string.
        ValueError: no policy, repeated seeds, ``episodes`` and ``seeds`` disagreeing, or a
            count out of range (the value named).
    """

    policies: tuple[str, ...]
    env_id: str = "EventRadar/Scan-v0"
    episodes: int | None = None
    seeds: tuple[int, ...] | None = None
    max_steps: int | None = None
    reps: int = 2000
    workers: int = 1
    cache: Path | None = None
    normalise: bool = True
    out: Path = Path("out/evaluate")
    clip: str | None = None
    clip_steps: int = 300

    def __post_init__(self) -> None:
        if isinstance(self.policies, str):
            raise TypeError(
                f"policies={self.policies!r} must be a sequence of specs, not one string "
                "(agents.policies.split_policies splits a comma-separated list)"
            )
        object.__setattr__(self, "policies", tuple(self.policies))
        if not self.policies:
            raise ValueError("policies=() names no policy")
        object.__setattr__(self, "out", Path(self.out))
        if self.cache is not None:
            object.__setattr__(self, "cache", Path(self.cache))
        if self.seeds is not None:
            seeds = tuple(int(s) for s in self.seeds)
            if len(set(seeds)) != len(seeds):
                raise ValueError(
                    f"seeds={seeds} repeats a seed (evaluation pairs episodes by seed)"
                )
            if self.episodes is not None and self.episodes != len(seeds):
                raise ValueError(f"episodes={self.episodes} but seeds lists {len(seeds)} seeds")
            object.__setattr__(self, "seeds", seeds)
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"max_steps={self.max_steps} must be >= 1")
        if self.workers < 1:
            raise ValueError(f"workers={self.workers} must be >= 1")
        if self.reps < 10:
            raise ValueError(f"reps={self.reps} must be >= 10")
        if self.clip is not None and self.clip not in self.policies:
            raise ValueError(f"clip={self.clip!r} is not one of policies={self.policies}")
        if self.clip_steps < 0:
            raise ValueError(f"clip_steps={self.clip_steps} must be >= 0")


@dataclass
class Entry:
    """One policy of an evaluation."""

    spec: str
    label: str
    env_kwargs: dict[str, Any]
    auxiliary: bool  # run only for normalisation / the reference, not asked for
    episodes: list[dict[str, Any]] = field(default_factory=list)
    targets: list[dict[str, Any]] = field(default_factory=list)


# --------------------------------------------------------------------------- one episode
def attribute_false_tracks(new_tracks: list, truth: dict | None, n_false: int) -> list:
    """The ``n_false`` of this window's newly confirmed tracks that the task book counted
    as false: those farthest from every drone (a false track is one with no drone within
    ``match_deg``, so the false ones are exactly the farthest)."""
    if n_false <= 0:
        return []
    from er_core.pose import angular_distance_rad

    def nearest(tr) -> float:
        if truth is None or len(truth["az_rad"]) == 0:
            return math.inf
        return min(
            angular_distance_rad(tr.az_rad, tr.el_rad, float(a), float(e))
            for a, e in zip(truth["az_rad"], truth["el_rad"], strict=True)
        )

    return sorted(new_tracks, key=lambda tr: (-nearest(tr), tr.track_id))[:n_false]


@dataclass
class EpisodeLog:
    """What one episode's loop accumulates (times [us] from the episode start)."""

    ret: float = 0.0
    steps: int = 0
    duration_s: float = 0.0
    terminated: bool = False
    truncated: bool = False
    t_us: int = 0  # the last window's end
    rewards: Counter[str] = field(default_factory=Counter)  # reward components, summed
    breach_us: dict[int, int] = field(default_factory=dict)  # drone -> first breached window
    false_sectors: Counter[str] = field(default_factory=Counter)  # false tracks by sector


def run_episode(
    env: Any, policy: Any, seed: int, on_step: Callable[[Any, dict], None] | None = None
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Play one episode of ``policy`` (deterministic ``predict``) from ``reset(seed=seed)``;
    ``on_step(env, info)`` is called after every step (progress, rendering).

    Returns:
        ``(episode, targets)``: the episode's row and one row per drone (see the module
        docstring; times [s] from the episode start).
    """
    task = env.unwrapped.task
    log = play_episode(env, policy, seed, on_step)
    targets = target_rows(task, log)
    episode = {
        "seed": int(seed),
        "return": log.ret,
        **{f"r_{k}": float(v) for k, v in sorted(log.rewards.items())},
        "steps": log.steps,
        "duration_s": log.duration_s,
        "terminated": bool(log.terminated),
        "truncated": bool(log.truncated),
        "drones": len(targets),
        "detected": sum(t["detected"] for t in targets),
        "breaches": sum(t["breached"] for t in targets),
        "false_tracks": int(task.false_tracks),
        "confirmed_tracks": int(task.confirmed_tracks),
        "false_by_sector": dict(log.false_sectors),
    }
    assert sum(log.false_sectors.values()) == task.false_tracks
    return episode, targets


def play_episode(
    env: Any, policy: Any, seed: int, on_step: Callable[[Any, dict], None] | None = None
) -> EpisodeLog:
    """The loop of :func:`run_episode`: returns, breaches and false tracks by sector (a
    window's false tracks are its newly confirmed tracks farthest from every drone)."""
    u = env.unwrapped
    task = u.task
    obs, info = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    if hasattr(policy, "seed_episode"):  # a sampling policy: reproducible per scenario seed
        policy.seed_episode(seed)
    log = EpisodeLog()
    seen: set[int] = set()
    while not (log.terminated or log.truncated):
        action, _ = policy.predict(obs, deterministic=True)
        false_before = task.false_tracks
        obs, reward, log.terminated, log.truncated, info = env.step(action)
        log.ret += float(reward)
        log.steps += 1
        log.duration_s += float(info["dt_s"])
        log.t_us = int(info["t_us"])
        log.rewards.update(info["rewards"])
        for tid, st in task.targets.items():
            if st.breached and tid not in log.breach_us:
                log.breach_us[tid] = log.t_us
        new = [
            tr
            for tr in u.snapshot.tracks
            if tr.confirmed_us is not None and tr.track_id not in seen
        ]
        seen.update(tr.track_id for tr in new)
        for tr in attribute_false_tracks(new, info.get("truth"), task.false_tracks - false_before):
            log.false_sectors[task.sector_of(tr.az_rad, tr.el_rad) or "unsectored"] += 1
        if on_step is not None:
            on_step(env, info)
    return log


def target_rows(task: Any, log: EpisodeLog) -> list[dict[str, Any]]:
    """One row per drone of the task book at the end of an episode (see the module
    docstring; times [s] from the episode start)."""
    priority = {s.name: s.priority for s in task.sectors}
    targets = []
    for tid, st in sorted(task.targets.items()):
        watched = st.watched_us is not None
        detected = st.detected_us is not None
        end_us = log.breach_us.get(tid, log.t_us)
        if detected:
            km_time = float(st.latency_s)
        elif watched:
            km_time = max(0, end_us - st.watched_us) * 1e-6
        else:
            km_time = math.nan
        targets.append(
            {
                "track_id": int(tid),
                "sector": st.sector or "",
                "priority": priority.get(st.sector, task.cfg.unsectored_priority)
                if st.sector
                else math.nan,
                "watched": watched,
                "watched_s": st.watched_us * 1e-6 if watched else math.nan,
                "detected": detected,
                "detected_s": st.detected_us * 1e-6 if detected else math.nan,
                "latency_s": float(st.latency_s) if detected else math.nan,
                "breached": bool(st.breached),
                "breach_s": log.breach_us[tid] * 1e-6 if tid in log.breach_us else math.nan,
                "km_time_s": km_time,  # latency, or the censoring time of a miss
                "km_event": detected,
            }
        )
    return targets


# --------------------------------------------------------------------------- tables
def _fmt(v: Any, digits: int = 3) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float | np.floating):
        return "-" if not math.isfinite(v) else f"{v:.{digits}f}"
    return str(v)


def markdown_table(rows: list[dict[str, Any]], columns: Sequence[str]) -> str:
    head = "| " + " | ".join(columns) + " |"
    rule = "|" + "---|" * len(columns)
    body = ["| " + " | ".join(_fmt(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def write_csv(path: Path, rows: list[dict[str, Any]], columns: Sequence[str] | None = None) -> None:
    cols = list(columns) if columns is not None else list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in cols})


TARGET_COLUMNS = (
    "policy", "seed", "episode", "track_id", "sector", "priority", "watched", "watched_s",
    "detected", "detected_s", "latency_s", "breached", "breach_s", "km_time_s", "km_event",
)  # fmt: skip


SECTOR_COLUMNS = (
    "policy", "sector", "drones", "detected", "p_detect", "lat_mean_s", "lat_median_s",
    "lat_median_lo", "lat_median_hi", "lat_p90_s", "breaches", "false_tracks", "false_per_min",
)  # fmt: skip


def sector_rows(entry: Entry, sectors: Sequence[str], reps: int = 2000) -> list[dict[str, Any]]:
    """Per-sector statistics of one policy (protected sectors, ``unsectored`` when it has
    drones or false tracks, ``all`` pooled); the median latency's 95 % CI resamples seeds
    (:func:`agents.stats.km_quantile_ci`)."""
    from agents.stats import km_quantile_ci
    from er_core.metrics import latency_stats

    minutes = sum(e["duration_s"] for e in entry.episodes) / 60.0
    false = Counter()
    for e in entry.episodes:
        false.update(e["false_by_sector"])
    names = list(sectors)
    if any(t["sector"] == "unsectored" for t in entry.targets) or false["unsectored"]:
        names.append("unsectored")
    rows = []
    for name in [*names, "all"]:
        mine = [t for t in entry.targets if (t["sector"] == name if name != "all" else t["sector"])]
        timed = [t for t in mine if math.isfinite(t["km_time_s"])]
        lat = latency_stats(
            np.zeros(len(timed)),
            np.array([t["km_time_s"] * 1e6 if t["km_event"] else np.nan for t in timed]),
            np.array([t["km_time_s"] * 1e6 for t in timed]),
        )
        med = km_quantile_ci(
            np.array([t["km_time_s"] for t in timed]),
            np.array([bool(t["km_event"]) for t in timed]),
            np.array([t["seed"] for t in timed]),
            0.5,
            reps=reps,
            seed=BOOTSTRAP_SEED,
        )
        n_false = sum(false.values()) if name == "all" else false[name]
        rows.append(
            {
                "policy": entry.label,
                "sector": name,
                "drones": len(mine),
                "detected": sum(t["detected"] for t in mine),
                "p_detect": sum(t["detected"] for t in mine) / len(mine) if mine else math.nan,
                "lat_mean_s": lat["mean_s"],
                "lat_median_s": lat["km_median_s"],
                "lat_median_lo": med.lo,
                "lat_median_hi": med.hi,
                "lat_p90_s": lat["km_p90_s"],
                "breaches": sum(t["breached"] for t in mine),
                "false_tracks": n_false,
                "false_per_min": n_false / minutes if minutes > 0 else math.nan,
            }
        )
    return rows


SCORE_COLUMNS = (
    "policy", "seeds", "iqm", "iqm_lo", "iqm_hi", "mean", "mean_lo", "mean_hi", "median",
    "median_lo", "median_hi", "p_improve_vs_raster", "poi_lo", "poi_hi", "mean_return",
)  # fmt: skip


def score_rows(
    entries: Sequence[Entry], by_label: dict[str, Entry], *, reps: int
) -> tuple[list[dict[str, Any]], dict[str, np.ndarray], list[str]]:
    """Normalised scores per policy (also written into each episode row as ``score``),
    the rliable estimates, and notes."""
    from agents import stats

    notes = []
    rand = np.array([e["return"] for e in by_label["random"].episodes])
    orac = np.array([e["return"] for e in by_label["oracle"].episodes])
    scores = {}
    for entry in by_label.values():
        s = stats.normalised_scores([e["return"] for e in entry.episodes], rand, orac)
        for ep, v in zip(entry.episodes, s, strict=True):
            ep["score"] = float(v)
        scores[entry.label] = s
    ok = np.isfinite(scores["random"]) & np.isfinite(scores["oracle"])
    if not ok.all():
        notes.append(
            f"{int((~ok).sum())} of {ok.size} seeds have oracle return == random return: "
            "their normalised score is NaN and they are left out of the score statistics"
        )
    valid = {k: v[ok] for k, v in scores.items()}
    rows = []
    if ok.sum() == 0:
        notes.append("no seed has a normalised score: the score table is NaN")
        ci = {}
    else:
        if ok.sum() < 10:
            notes.append(
                f"{int(ok.sum())} scored seeds: rliable's CIs are unreliable below 10 (--episodes)"
            )
        ci = stats.interval_estimates(
            {e.label: valid[e.label] for e in entries}, reps=reps, seed=BOOTSTRAP_SEED
        )
    ref = by_label[REFERENCE].label
    for entry in entries:
        row: dict[str, Any] = {
            "policy": entry.label,
            "seeds": int(ok.sum()),
            "mean_return": float(np.mean([e["return"] for e in entry.episodes])),
        }
        if entry.label in ci:
            for name in ("iqm", "mean", "median"):
                iv = ci[entry.label][name]
                row.update({name: iv.value, f"{name}_lo": iv.lo, f"{name}_hi": iv.hi})
            if entry.label != ref:
                poi = stats.probability_of_improvement(
                    valid[entry.label], valid[ref], reps=reps, seed=BOOTSTRAP_SEED
                )
                row.update({"p_improve_vs_raster": poi.value, "poi_lo": poi.lo, "poi_hi": poi.hi})
        rows.append(row)
    return rows, valid, notes


def rescore(directory: str | Path, *, reps: int = 2000, write: bool = True) -> list[dict]:
    """The score table of a finished evaluation recomputed from its stored per-seed returns
    (``episodes.csv``) and its policies (``run.yaml``'s ``config``, or ``config.yaml``
    of older runs), e.g. after a change of the statistics; rewrites ``scores.md/.csv``
    unless ``write`` is false. Returns the score rows.

    Raises:
        FileNotFoundError: ``episodes.csv`` or the config is missing.
        ValueError: the episodes lack random or oracle, or policies of the config.
    """
    import yaml

    root = Path(directory)
    if (root / "run.yaml").is_file():
        config = yaml.safe_load((root / "run.yaml").read_text())["config"]
    elif (root / "config.yaml").is_file():
        config = yaml.safe_load((root / "config.yaml").read_text())
    else:
        raise FileNotFoundError(f"{root}: no run.yaml or config.yaml (the evaluation's policies)")
    with (root / "episodes.csv").open() as f:
        episodes = list(csv.DictReader(f))
    entries = [
        Entry(p["spec"], p["label"], p["env_kwargs"], p["auxiliary"]) for p in config["policies"]
    ]
    by_label = {e.label: e for e in entries}
    for row in episodes:
        if row["policy"] not in by_label:
            raise ValueError(f"{root}/episodes.csv: policy {row['policy']!r} is not in the config")
        by_label[row["policy"]].episodes.append({"return": float(row["return"])})
    missing = [n for n in NORMALISERS if not by_label.get(n) or not by_label[n].episodes]
    if missing:
        raise ValueError(f"{root}: no episodes of {missing} (the normalisation needs them)")
    asked = [e for e in entries if not e.auxiliary]
    rows, _, notes = score_rows(asked, by_label, reps=reps)
    if write:
        head = f"{config['env_id']}, {len(config['seeds'])} seeds"
        note_md = "".join(f"\n* {n}" for n in notes)
        write_csv(root / "scores.csv", rows, SCORE_COLUMNS)
        text = f"# Normalised scores: {head}\n\n{_score_markdown(rows)}\n{note_md}\n"
        (root / "scores.md").write_text(text)
    return rows


def _score_markdown(rows: list[dict[str, Any]]) -> str:
    def iv(r: dict, k: str, lo: str, hi: str) -> str:
        if k not in r:
            return "-"
        return f"{_fmt(r[k])} [{_fmt(r[lo])}, {_fmt(r[hi])}]"

    table = [
        {
            "policy": r["policy"],
            "seeds": r["seeds"],
            "IQM [95% CI]": iv(r, "iqm", "iqm_lo", "iqm_hi"),
            "mean [95% CI]": iv(r, "mean", "mean_lo", "mean_hi"),
            "median [95% CI]": iv(r, "median", "median_lo", "median_hi"),
            "P(> raster) [95% CI]": iv(r, "p_improve_vs_raster", "poi_lo", "poi_hi"),
            "mean return": r["mean_return"],
        }
        for r in rows
    ]
    return markdown_table(table, list(table[0]))


# --------------------------------------------------------------------------- plots
def plot_latency_cdf(path: Path, entries: Sequence[Entry], sectors: Sequence[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents.stats import km_cdf

    names = list(sectors)
    if any(t["sector"] == "unsectored" for e in entries for t in e.targets):
        names.append("unsectored")
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        drawn = 0
        for entry in entries:
            timed = [
                t for t in entry.targets if t["sector"] == name and math.isfinite(t["km_time_s"])
            ]
            if not timed:
                continue
            t, cdf = km_cdf([x["km_time_s"] for x in timed], [x["km_event"] for x in timed])
            ax.step(t, cdf, where="post", label=f"{entry.label} (n={len(timed)})")
            drawn += 1
        ax.set_title(name)
        ax.set_xlabel("latency since watched [s]")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if drawn:
            ax.legend(fontsize=7, loc="lower right")
        else:
            ax.text(0.5, 0.5, "no watched drones", ha="center", transform=ax.transAxes)
    axes[0][0].set_ylabel("P(detected by t), Kaplan-Meier")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_profile(path: Path, scores: dict[str, np.ndarray], *, reps: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents import stats

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    finite = np.concatenate([v for v in scores.values()]) if scores else np.zeros(0)
    if finite.size == 0:
        ax.text(0.5, 0.5, "no normalised scores", ha="center", transform=ax.transAxes)
    else:
        from rliable import plot_utils

        lo, hi = min(0.0, float(finite.min())), max(1.0, float(finite.max()))
        taus = np.linspace(lo, hi, 101)
        prof, cis = stats.performance_profiles(scores, taus, reps=reps, seed=BOOTSTRAP_SEED)
        plot_utils.plot_performance_profiles(
            prof, taus, performance_profile_cis=cis, ax=ax,
            xlabel=r"normalised score $\tau$ (random 0, oracle 1)",
            ylabel=r"fraction of seeds with score $> \tau$",
            labelsize="medium", ticklabelsize="medium",
        )  # fmt: skip
        ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------- running jobs
_ENVS: dict[str, Any] = {}  # per process: one env per (id, env_kwargs, cap, render mode)
_POLICIES: dict[str, Any] = {}  # per process: learned policies, loaded once
_STEPS: Any = None  # in a worker process: the shared step counter (_init_worker)


def _episode_env(
    env_id: str, kwargs: dict[str, Any], max_steps: int | None, render_mode: str | None = None
):
    import gymnasium as gym
    import yaml

    key = yaml.safe_dump([env_id, kwargs, max_steps, render_mode], sort_keys=True)
    if key not in _ENVS:
        extra: dict[str, Any] = {} if max_steps is None else {"max_episode_steps": max_steps}
        if render_mode is not None:
            extra["render_mode"] = render_mode
        try:
            _ENVS[key] = gym.make(env_id, **kwargs, **extra)
        except TypeError as exc:
            raise ValueError(f"{env_id} with env_kwargs {kwargs}: {exc}") from exc
    return _ENVS[key]


def _close_envs() -> None:
    for env in _ENVS.values():
        env.close()
    _ENVS.clear()
    _POLICIES.clear()


def _init_worker(steps: Any) -> None:
    """A worker process: Ctrl-C is the main process's to handle (it stops the workers, so
    they print no traceback of their own), and steps are counted in ``steps``."""
    import signal

    global _STEPS
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _STEPS = steps


def _count_step(env: Any, info: dict) -> None:
    """The ``on_step`` of a worker's episodes: one more step on the shared counter."""
    if _STEPS is not None:
        with _STEPS.get_lock():
            _STEPS.value += 1


def _job(
    env_id: str,
    max_steps: int | None,
    spec: str,
    env_kwargs: dict[str, Any],
    seed: int,
    cache: str | None = None,
    clip: tuple[str, str, int, str] | None = None,
    on_step: Callable[[Any, dict], None] | None = None,
):
    """One episode of one policy (in this process or a worker): ``(episode, targets, wall)``,
    from ``cache`` when it holds it (looked up when the job starts, so evaluations sharing
    a cache directory skip what another one has finished meanwhile). ``clip``: (mp4, png,
    frames, title) of an episode to show (:mod:`agents.episode_view`), always played."""
    store = _Cache(cache) if cache else None
    call = (env_id, max_steps, spec, env_kwargs, seed)
    hit = store.get(call) if store is not None and clip is None else None
    if hit is not None:
        return (*hit[:2], 0.0)
    res = _play(*call, clip=clip, on_step=on_step or _count_step)
    if store is not None:
        store.put(call, res)
    return res


def _play(
    env_id: str,
    max_steps: int | None,
    spec: str,
    env_kwargs: dict[str, Any],
    seed: int,
    *,
    clip: tuple[str, str, int, str] | None = None,
    on_step: Callable[[Any, dict], None] | None = None,
):
    import torch

    import er_env  # noqa: F401  (registers the ids in a fresh worker)
    from agents.policies import load_policy, parse_spec

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    env = _episode_env(env_id, env_kwargs, max_steps, "rgb_array" if clip and clip[0] else None)
    if parse_spec(spec).learned:
        if spec not in _POLICIES:
            _POLICIES[spec] = load_policy(spec, env)
        policy = _POLICIES[spec]
    else:
        # a baseline is built per episode, seeded by the scenario: an episode's result
        # does not depend on which other seeds are evaluated, or in which order
        policy = load_policy(spec, env, seed=seed)
    hook = on_step
    if clip is not None:
        from agents.episode_view import EpisodeRecorder

        mp4, png, frames, title = clip
        recorder = EpisodeRecorder(Path(mp4) if mp4 else None, Path(png), steps=frames,
                                   title=title)  # fmt: skip

        def hook(env: Any, info: dict) -> None:
            recorder(env, info)
            if on_step is not None:
                on_step(env, info)

    ep, targets = run_episode(env, policy, seed, hook)
    if clip is not None:
        recorder.close()
    return ep, targets, time.perf_counter() - t0


def episode_cap(env_id: str, max_steps: int | None) -> int:
    """The step cap of one episode: ``max_steps``, else the id's TimeLimit (1200 without)."""
    import gymnasium as gym

    if max_steps is not None:
        return max_steps
    return gym.spec(env_id).max_episode_steps or 1200


def _report_line(n: int, todo: int, label: str, seed: int, res: tuple) -> str:
    ep, _, wall_s = res
    return (
        f"[{n}/{todo}] {label} seed={seed}: return={ep['return']:.3f} "
        f"steps={ep['steps']} detected={ep['detected']}/{ep['drones']} "
        f"breaches={ep['breaches']} false={ep['false_tracks']} ({wall_s:.1f} s)"
    )


def _run_jobs(cfg: EvaluateConfig, specs: list, jobs: list, out: list) -> list:
    """Every (policy, seed) episode into ``out`` (one slot per job, None until finished, so
    a Ctrl-C leaves the finished ones there), in job order whatever ``workers`` is (each
    episode depends only on its policy and seed); a bar over their steps says how far."""
    cache = str(cfg.cache) if cfg.cache is not None else None
    calls = [[cfg.env_id, cfg.max_steps, *specs[i], seed, cache, None] for i, _, seed in jobs]
    if cfg.clip is not None:
        shown = _clip_job(cfg, specs, jobs)
        calls[shown][-1] = _clip_args(cfg, jobs[shown][2])
    todo = list(range(len(jobs)))
    if cache:
        store = _Cache(cache)
        for n in todo:
            hit = store.get(tuple(calls[n][:5])) if calls[n][-1] is None else None
            if hit is not None:
                out[n] = (*hit[:2], 0.0)
        todo = [n for n in todo if out[n] is None]
        print(f"cache {cache}: {len(jobs) - len(todo)} of {len(jobs)} episodes reused",
              file=sys.stderr, flush=True)  # fmt: skip
    # the shown episode first, then learned policies: the longest jobs start first
    todo.sort(key=lambda n: (calls[n][-1] is None, not _learned(calls[n][2])))
    from agents.progress import StepBar

    with StepBar(len(todo), episode_cap(cfg.env_id, cfg.max_steps), desc="episodes") as bar:

        def keep(n: int, res: tuple) -> None:
            out[n] = res
            line = _report_line(bar.finished + 1, len(todo), specs[jobs[n][0]][0], jobs[n][2], res)
            bar.finish_episode(res[0]["steps"], line)

        if cfg.workers <= 1:
            for n in todo:
                keep(n, _job(*calls[n], on_step=lambda env, info: bar.add_steps()))
        else:
            _run_pool(cfg.workers, [(n, calls[n]) for n in todo], keep, bar)
    return out


def _clip_job(cfg: EvaluateConfig, specs: list, jobs: list) -> int:
    """The job whose episode is shown: ``cfg.clip`` on the first seed."""
    return next(n for n, (i, k, _) in enumerate(jobs) if specs[i][0] == cfg.clip and k == 0)


def _clip_args(cfg: EvaluateConfig, seed: int) -> tuple[str, str, int, str]:
    """(mp4, png, frames, title) of the shown episode, under ``cfg.out``."""
    from agents.policies import policy_label

    mp4 = str(cfg.out / "clip.mp4") if cfg.clip_steps > 0 else ""
    title = f"{policy_label(cfg.clip)} on {cfg.env_id}, seed {seed}"
    return mp4, str(cfg.out / "episode.png"), cfg.clip_steps, title


def _learned(spec: str) -> bool:
    from agents.policies import parse_spec

    return parse_spec(spec).learned


def _run_pool(workers: int, calls: list, keep: Callable[[int, tuple], None], bar: Any) -> None:
    """``calls`` ((slot, job args) pairs) on ``workers`` processes; ``keep(slot, result)`` as
    each finishes, the bar fed from the workers' shared step counter. On Ctrl-C (or any
    error) the workers are stopped at once: they ignore SIGINT, so only this process speaks."""
    import multiprocessing as mp

    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    steps = ctx.Value("q", 0)
    pool = ctx.Pool(workers, initializer=_init_worker, initargs=(steps,))
    try:
        pending = {n: pool.apply_async(_job, args) for n, args in calls}
        while pending:
            next(iter(pending.values())).wait(0.25)
            for n in [n for n, r in pending.items() if r.ready()]:
                keep(n, pending.pop(n).get())
            bar.set_steps(steps.value)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


class _Cache:
    """Finished episodes on disk (``cache``), so an interrupted or extended evaluation
    reruns only what is new. The key holds the package version, env id and kwargs, the
    episode cap, the policy spec, the model file's bytes (learned policies) and the seed; a
    cache is meant for one checkout (a code change without a version bump is not seen)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)

    def _path(self, call: tuple) -> Path:
        import hashlib
        import json

        import er_core
        from agents.policies import model_file, parse_spec

        env_id, max_steps, spec, env_kwargs, seed = call
        p = parse_spec(spec)
        model = hashlib.sha256(model_file(p).read_bytes()).hexdigest() if p.learned else ""
        key = json.dumps(
            [er_core.__version__, env_id, env_kwargs, max_steps, spec, model, seed],
            sort_keys=True, default=str,
        )  # fmt: skip
        return self.root / f"{hashlib.sha256(key.encode()).hexdigest()[:32]}.pkl"

    def get(self, call: tuple) -> tuple | None:
        import pickle

        path = self._path(call)
        if not path.is_file():
            return None
        with path.open("rb") as f:
            return pickle.load(f)

    def put(self, call: tuple, res: tuple) -> None:
        import pickle

        path = self._path(call)
        tmp = path.with_suffix(".tmp")
        with tmp.open("wb") as f:
            pickle.dump(res, f)
        tmp.replace(path)


# --------------------------------------------------------------------------- the command
def plan_entries(
    specs: Sequence[str], normalise: bool = True
) -> tuple[list[Entry], list[Entry], list[str]]:
    """(asked-for entries, auxiliary ones added for normalisation / reference, notes)."""
    from agents.policies import parse_spec, policy_env_kwargs, policy_label

    asked = []
    for spec in specs:
        parse_spec(spec)  # an unknown spec fails before anything runs
        asked.append(Entry(spec, policy_label(spec), policy_env_kwargs(spec), False))
    labels = [e.label for e in asked]
    for e in asked:
        if labels.count(e.label) > 1:
            e.label = e.spec
    if len({e.label for e in asked}) != len(asked):
        raise ValueError(f"policies {list(specs)} name the same policy twice")
    have = {e.label for e in asked}
    if not normalise:
        return asked, [], ["--no-normalise: no normalised scores (per-sector tables only)"]
    extra = [Entry(n, n, {}, True) for n in (*NORMALISERS, REFERENCE) if n not in have]
    notes = []
    if extra:
        notes.append(
            f"also ran {', '.join(e.label for e in extra)} (not asked for) for the "
            f"normalisation (random = 0, oracle = 1) and P(> {REFERENCE}); they are in the "
            "CSVs but not in the tables"
        )
    return asked, extra, notes


def plan_line(env_id: str, asked: Sequence[Entry], extra: Sequence[Entry], n_seeds: int) -> str:
    """What ``evaluate`` will run, said before it runs: the episodes asked for and those
    the normalisation adds (random, oracle, raster when not asked for)."""
    line = (
        f"evaluating {', '.join(e.label for e in asked)} on {env_id}: "
        f"{len(asked) * n_seeds} episodes ({n_seeds} seed{'s' if n_seeds != 1 else ''})"
    )
    if extra:
        line += (
            f" + {len(extra) * n_seeds} of {', '.join(e.label for e in extra)} (not asked "
            "for) for the normalised scores; --no-normalise skips them"
        )
    return line


def _seeds(cfg: EvaluateConfig) -> list[int]:
    """The scenario seeds: ``cfg.seeds``, else the first ``cfg.episodes`` (10) TEST_SEEDS."""
    from agents.seeding import held_out_seeds

    if cfg.seeds is not None:
        return list(cfg.seeds)
    return held_out_seeds(10 if cfg.episodes is None else cfg.episodes)


def _resolved_config(cfg: EvaluateConfig, seeds: list[int], entries: list[Entry]) -> dict:
    """The resolved config of run.yaml: env, seeds, every policy run, the score."""
    return {
        "env_id": cfg.env_id,
        "max_steps": cfg.max_steps,
        "seeds": seeds,
        "policies": [
            {"spec": e.spec, "label": e.label, "env_kwargs": e.env_kwargs, "auxiliary": e.auxiliary}
            for e in entries
        ],
        "score": "episode return, per seed (R - R_random) / (R_oracle - R_random)",
        "bootstrap": {"reps": cfg.reps, "seed": BOOTSTRAP_SEED, "ci": 0.95},
        "deterministic": True,
    }


def _play_all(cfg: EvaluateConfig, entries: list[Entry], seeds: list[int]) -> list[str]:
    """Every entry on every seed, into ``entry.episodes`` / ``entry.targets``; returns the
    env's protected sector names. On Ctrl-C the finished episodes are written to
    ``episodes.csv`` first (:class:`er_core.outputs.PartialOutput` says so)."""
    jobs = [(i, k, seed) for i in range(len(entries)) for k, seed in enumerate(seeds)]
    specs = [(e.spec, e.env_kwargs) for e in entries]
    sectors = _episode_env(cfg.env_id, entries[0].env_kwargs, cfg.max_steps).unwrapped.task.sectors
    results: list = [None] * len(jobs)
    try:
        _run_jobs(cfg, specs, jobs, results)
    except KeyboardInterrupt:
        raise _partial(cfg, entries, jobs, results) from None
    finally:
        _close_envs()
    _collect(entries, jobs, results)
    return [s.name for s in sectors]


def _collect(entries: list[Entry], jobs: list, results: list) -> None:
    """The finished ``results`` of ``jobs`` into their entries' episodes and targets."""
    for (i, k, seed), res in zip(jobs, results, strict=True):
        if res is None:
            continue
        ep, targets, _ = res
        entry = entries[i]
        ep = {"policy": entry.label, "spec": entry.spec, "episode": k, **ep}
        entry.episodes.append(ep)
        entry.targets += [{"policy": entry.label, "seed": seed, "episode": k, **t} for t in targets]


def _partial(cfg: EvaluateConfig, entries: list[Entry], jobs: list, results: list):
    """What a Ctrl-C keeps: the finished episodes in ``episodes.csv``; the exception that
    says so."""
    from er_core.outputs import PartialOutput

    _collect(entries, jobs, results)
    done = [{k: v for k, v in ep.items() if k != "false_by_sector"}
            for e in entries for ep in e.episodes]  # fmt: skip
    if done and cfg.out.is_dir():
        write_csv(cfg.out / "episodes.csv", done)
    what = f"run.yaml, and episodes.csv with the {len(done)} of {len(jobs)} finished episodes"
    if not done:
        what = f"run.yaml; none of the {len(jobs)} episodes had finished"
    if cfg.cache is not None:
        what += f"; the cache {cfg.cache} keeps them for a rerun"
    return PartialOutput(what)


def write_tables(
    cfg: EvaluateConfig,
    asked: list[Entry],
    entries: list[Entry],
    sector_names: list[str],
    notes: list[str],
    head: str,
) -> str:
    """The CSVs, markdown tables and plots under ``cfg.out`` (the score notes are appended
    to ``notes``); returns the tables as printed."""
    out = cfg.out
    by_label = {e.label: e for e in entries}  # holds random, oracle and raster by name
    rows, valid = [], {}
    if cfg.normalise:
        rows, valid, score_notes = score_rows(asked, by_label, reps=cfg.reps)
        notes += score_notes
    srows = [r for e in asked for r in sector_rows(e, sector_names, reps=cfg.reps)]
    ep_rows = []
    for e in entries:
        for ep in e.episodes:
            row = {k: v for k, v in ep.items() if k != "false_by_sector"}
            row["auxiliary"] = e.auxiliary
            ep_rows.append(row)
    write_csv(out / "episodes.csv", ep_rows)
    write_csv(out / "targets.csv", [t for e in entries for t in e.targets], TARGET_COLUMNS)
    write_csv(out / "sectors.csv", srows, SECTOR_COLUMNS)
    if cfg.normalise:
        write_csv(out / "scores.csv", rows, SCORE_COLUMNS)
    sectors_md = markdown_table(srows, SECTOR_COLUMNS)
    scores_md = _score_markdown(rows) if cfg.normalise else ""
    (out / "sectors.md").write_text(f"# Per sector: {head}\n\n{sectors_md}\n")
    note_md = "".join(f"\n* {n}" for n in notes)
    plot_latency_cdf(out / "latency_cdf.png", asked, sector_names)
    if cfg.normalise:
        (out / "scores.md").write_text(f"# Normalised scores: {head}\n\n{scores_md}\n{note_md}\n")
        plot_profile(out / "profile.png", {e.label: valid[e.label] for e in asked}, reps=cfg.reps)
    return f"{head}\n\n{sectors_md}\n\n{scores_md}"


def evaluate(
    cfg: EvaluateConfig, command: Sequence[str] = (), *, show: bool = True
) -> dict[str, Any]:
    """Run an evaluation (see the module docstring for its outputs under ``cfg.out``) and
    print its tables.

    Args:
        cfg: the evaluation.
        command: the command line that ran it, for run.yaml (empty: this process's).
        show: print the tables and notes at the end (the demo prints its own summary).

    Returns:
        The run record, as written to ``run.yaml``.

    Raises:
        ValueError: an unknown policy spec, a bad seed count, or an env kwarg the env rejects.
        FileNotFoundError: a model file is absent.
        gymnasium.error.Error: an unknown env id.
    """
    import gymnasium as gym
    import torch

    import er_env
    from agents.policies import env_mismatch
    from agents.records import write_record

    t_start = time.perf_counter()
    torch.set_num_threads(1)
    gym.spec(cfg.env_id)  # an unknown id fails here
    seeds = _seeds(cfg)
    asked, extra, notes = plan_entries(cfg.policies, cfg.normalise)
    for e in asked:
        warning = env_mismatch(e.spec, cfg.env_id)
        if warning:
            print(f"warning: {warning}", file=sys.stderr)
            notes.append(warning)
    if any(s not in er_env.TEST_SEEDS for s in seeds):
        notes.append("some seeds lie outside TEST_SEEDS: those scenarios are not held out")
    entries = [*asked, *extra]
    config = _resolved_config(cfg, seeds, entries)
    write_record(cfg.out, command, cfg, config=config, seeds=seeds)
    print(plan_line(cfg.env_id, asked, extra, len(seeds)), flush=True)

    sector_names = _play_all(cfg, entries, seeds)
    head = f"{cfg.env_id}, {len(seeds)} seeds" + (
        f", episodes capped at {cfg.max_steps} steps" if cfg.max_steps else ""
    )
    tables = write_tables(cfg, asked, entries, sector_names, notes, head)
    record = write_record(
        cfg.out, command, cfg, config=config, seeds=seeds,
        wall_time_s=round(time.perf_counter() - t_start, 3),
        episodes=len(entries) * len(seeds), workers=cfg.workers, notes=notes,
    )  # fmt: skip
    if show:
        print(tables)
        for n in notes:
            print(f"note: {n}")
        print(f"outputs in {cfg.out}/")
    return record
