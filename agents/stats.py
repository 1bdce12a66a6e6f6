"""Statistics of an evaluation: normalised scores, IQM with stratified-bootstrap CIs,
probability of improvement, performance profiles (all through rliable) and the
Kaplan-Meier latency CDF.

Design notes. Scores follow rliable's layout: one ``(n_runs, n_tasks)`` array per policy,
here runs = scenario seeds and one task (the env id), so the stratified bootstrap resamples
seeds. rliable 1.2.0 draws its bootstrap indices from numpy's *global* generator and
ignores ``random_state`` (which ``arch`` also deprecates with a FutureWarning), so every
call here runs under :func:`_global_numpy_seed`, which seeds that generator and restores
its previous state afterwards: the CIs are a pure function of the scores and ``seed``, and
nothing else in the process sees a changed global state. ``probability_of_improvement`` is
rliable's Mann-Whitney estimate (unpaired), even though our seeds are paired; it is the
quantity the rliable paper reports. The median is the median of all runs (seeds) pooled,
like the IQM: rliable's ``aggregate_median`` is the median over *tasks* of per-task means,
which with our one task is the mean (every published "median" column equalled the mean
until this was changed).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from er_core.metrics import kaplan_meier, km_quantile

__all__ = [
    "Interval",
    "interval_estimates",
    "iqm",
    "km_cdf",
    "km_quantile",
    "km_quantile_ci",
    "normalised_scores",
    "performance_profiles",
    "probability_of_improvement",
]


@dataclass(frozen=True)
class Interval:
    """A point estimate with its 95 % (by default) stratified-bootstrap CI."""

    value: float
    lo: float
    hi: float


@contextlib.contextmanager
def _global_numpy_seed(seed: int) -> Iterator[None]:
    """Seed numpy's global generator for rliable's bootstrap; restore it afterwards."""
    # the one place that touches numpy's global generator, because rliable samples from it
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _as_runs(x: np.ndarray) -> np.ndarray:
    a = np.asarray(x, float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] == 0:
        raise ValueError(f"scores of shape {np.shape(x)} must be (n_runs,) or (n_runs, n_tasks)")
    return a


def normalised_scores(
    returns: np.ndarray, random_returns: np.ndarray, oracle_returns: np.ndarray
) -> np.ndarray:
    """Per-seed normalised score ``(R - R_random) / (R_oracle - R_random)``: random = 0,
    oracle = 1. A seed whose oracle and random returns coincide (within 1e-9) has no scale:
    its score is NaN."""
    r, lo, hi = (np.asarray(v, float) for v in (returns, random_returns, oracle_returns))
    span = hi - lo
    ok = np.abs(span) > 1e-9
    return np.where(ok, (r - lo) / np.where(ok, span, 1.0), np.nan)


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean over all runs and tasks (rliable: 25 % trimmed from each end)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(_as_runs(scores)))


def interval_estimates(
    scores: Mapping[str, np.ndarray], *, reps: int = 2000, seed: int = 0, ci: float = 0.95
) -> dict[str, dict[str, Interval]]:
    """IQM, mean and median with stratified-bootstrap CIs for each policy (IQM and median
    over all runs and tasks pooled, mean over runs then tasks).

    Args:
        scores: policy -> (n_runs,) or (n_runs, n_tasks) normalised scores (no NaN).
        reps: bootstrap replications.
        seed: seed of the bootstrap (see the module notes).
        ci: coverage of the intervals.

    Returns:
        policy -> {"iqm", "mean", "median"} -> :class:`Interval`.
    """
    from rliable import library as rly
    from rliable import metrics

    names = ("iqm", "mean", "median")

    def agg(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x), np.median(x)])

    data = {k: _as_runs(v) for k, v in scores.items()}
    with _global_numpy_seed(seed):
        point, cis = rly.get_interval_estimates(data, agg, reps=reps, confidence_interval_size=ci)
    return {
        k: {
            n: Interval(float(point[k][i]), float(cis[k][0, i]), float(cis[k][1, i]))
            for i, n in enumerate(names)
        }
        for k in data
    }


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, *, reps: int = 2000, seed: int = 0, ci: float = 0.95
) -> Interval:
    """P(X > Y) of rliable (Mann-Whitney, ties count 1/2), averaged over tasks, with a
    stratified independent-bootstrap CI."""
    from rliable import library as rly
    from rliable import metrics

    pair = {"x_vs_y": [_as_runs(x), _as_runs(y)]}

    def poi(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.array([metrics.probability_of_improvement(a, b)])

    with _global_numpy_seed(seed):
        point, cis = rly.get_interval_estimates(pair, poi, reps=reps, confidence_interval_size=ci)
    return Interval(
        float(point["x_vs_y"][0]), float(cis["x_vs_y"][0, 0]), float(cis["x_vs_y"][1, 0])
    )


def performance_profiles(
    scores: Mapping[str, np.ndarray], taus: np.ndarray, *, reps: int = 2000, seed: int = 0
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """rliable score distributions: per policy the fraction of runs with score > tau at
    each tau, and its (2, len(taus)) bootstrap CI."""
    from rliable import library as rly

    data = {k: _as_runs(v) for k, v in scores.items()}
    with _global_numpy_seed(seed):
        return rly.create_performance_profile(data, np.asarray(taus, float), reps=reps)


def km_cdf(times_s: np.ndarray, detected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kaplan-Meier CDF of detection latency with misses censored at their watched time.

    Args:
        times_s: (n,) latency of each detected drone, or for a missed one the time it was
            watched until it breached or the episode ended [s].
        detected: (n,) bool, True = detected (an event), False = censored.

    Returns:
        ``(t, F)``: step points for ``plt.step(t, F, where="post")``, starting at (0, 0) and
        ending at the largest time, F = 1 - S = estimated P(latency <= t).
    """
    x = np.asarray(times_s, float).ravel()
    t, surv = kaplan_meier(x, detected)
    end = max(float(x.max()) if x.size else 0.0, float(t[-1]) if t.size else 0.0)
    cdf = 1.0 - surv
    last = float(cdf[-1]) if cdf.size else 0.0
    return np.concatenate([[0.0], t, [end]]), np.concatenate([[0.0], cdf, [last]])


def km_quantile_ci(
    times_s: np.ndarray,
    detected: np.ndarray,
    groups: np.ndarray,
    q: float = 0.5,
    *,
    reps: int = 2000,
    seed: int = 0,
    ci: float = 0.95,
) -> Interval:
    """The Kaplan-Meier ``q``-quantile of censored latencies with a bootstrap CI that
    resamples whole ``groups`` (scenario seeds: the drones of one episode stay together).

    A replicate whose estimate never reaches ``q`` (too many misses) counts as +inf, so an
    upper bound of ``inf`` says "not below the observed times"; the point estimate is NaN
    in that case, as :func:`km_quantile` gives it.
    """
    x = np.asarray(times_s, float).ravel()
    ev = np.asarray(detected, bool).ravel()
    g = np.asarray(groups).ravel()
    if not x.size:
        return Interval(float("nan"), float("nan"), float("nan"))
    value = km_quantile(*kaplan_meier(x, ev), q)
    names, inv = np.unique(g, return_inverse=True)
    members = [np.flatnonzero(inv == k) for k in range(names.size)]
    rng = np.random.default_rng(seed)
    vals = np.empty(reps)
    for r in range(reps):
        pick = np.concatenate([members[k] for k in rng.integers(0, names.size, names.size)])
        v = km_quantile(*kaplan_meier(x[pick], ev[pick]), q)
        vals[r] = np.inf if np.isnan(v) else v
    a = (1.0 - ci) / 2
    lo = float(np.quantile(vals, a, method="lower"))
    hi = float(np.quantile(vals, 1 - a, method="higher"))
    return Interval(value, lo, hi)
