"""Published figures against the outputs of their commands (``docs/figures.md``).

Each check here takes seconds: it recomputes a table of README.md or ``docs/*.md`` from the
raw outputs its command stored under ``docs/results`` (the statistics re-run, the episodes
and detections are not), or compares a quoted number with the file or config it comes from.
A figure whose command takes longer than a minute is listed in ``docs/figures.md`` with its
command instead. Tolerance: half a unit of the last printed digit.
"""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest
import yaml
from tests_paths import REPO

RESULTS = REPO / "docs" / "results"
GREEDY6 = "greedy:dwell_steps=1,patience=1,max_dwell=4,cooldown_steps=9,still_rate_deg_s=2.0"
LABELS = {  # docs/benchmark.md's row names -> the evaluation's policy labels
    "greedy@6": f"{GREEDY6},repeat=6",
    "greedy@6+stay3 (the expert)": f"{GREEDY6},max_stay=3,repeat=6",
    "PPO (pretrained)": "pretrained",
}


def md_table(text: str, header_start: str) -> list[dict[str, str]]:
    """The Markdown table whose header row starts with ``header_start``, as dicts (cells
    stripped of ``**`` and backticks)."""
    lines = text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(header_start))
    rows = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        rows.append(
            [c.strip().replace("**", "").replace("`", "") for c in ln.strip("|").split("|")]
        )
    head, body = rows[0], rows[2:]
    return [dict(zip(head, r, strict=True)) for r in body]


def num(cell: str) -> float:
    """The first number of a cell (``"24.2 [21.9, 41.1] s"`` -> 24.2, ``"-"`` -> NaN)."""
    m = re.match(r"\s*(-?\d+(?:\.\d+)?)", cell)
    return float(m.group(1)) if m else math.nan


def printed(cell: str, value: float) -> bool:
    """``value`` rounds to the cell's first number at the cell's precision ("-" = NaN)."""
    m = re.match(r"\s*(-?\d+)(?:\.(\d+))?", cell)
    if m is None:
        return not math.isfinite(value)
    digits = len(m.group(2) or "")
    return abs(num(cell) - value) <= 0.5 * 10.0**-digits + 1e-9


def read_csv(path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def km_median_s(targets: list[dict[str, str]]) -> float:
    from er_core.metrics import latency_stats

    timed = [t for t in targets if math.isfinite(float(t["km_time_s"]))]
    t_us = np.array([float(t["km_time_s"]) * 1e6 for t in timed])
    hit = np.array([t["km_event"] == "True" for t in timed])
    return latency_stats(np.zeros(len(timed)), np.where(hit, t_us, np.nan), t_us)["km_median_s"]


@pytest.fixture(scope="module")
def leaderboard():
    return md_table((REPO / "docs/benchmark.md").read_text(), "| policy | normalised IQM")


def test_the_table_reader_and_the_rounding_rule():
    rows = md_table("x\n| a | b |\n|---|---|\n| **1.50** | `-` |\nafter", "| a |")
    assert rows == [{"a": "1.50", "b": "-"}]
    assert printed("0.824 [0.744, 0.878]", 0.8244) and not printed("0.824", 0.8256)
    assert printed("-", math.nan) and not printed("-", 1.0) and printed("24.2 s", 24.16)


def test_benchmark_leaderboard_scores_are_its_stored_evaluation(leaderboard):
    """IQM and P(> raster) of docs/benchmark.md = the statistics of the stored per-seed
    returns of ``docs/results/scan_v0`` (point estimates; the CIs need 2,000 bootstrap
    replications, 35 s: ``docs/figures.md``)."""
    from agents.evaluate import rescore

    rows = {r["policy"]: r for r in rescore(RESULTS / "scan_v0", reps=10, write=False)}
    assert len(leaderboard) == len(rows) == 8
    for doc in leaderboard:
        r = rows[LABELS.get(doc["policy"], doc["policy"])]
        assert printed(doc["normalised IQM [95 % CI]"], r["iqm"]), doc["policy"]
        poi = r.get("p_improve_vs_raster", math.nan)
        assert printed(doc["P(> raster) [95 % CI]"], poi), doc["policy"]


def test_benchmark_leaderboard_detections_and_latencies_are_its_stored_targets(leaderboard):
    targets = read_csv(RESULTS / "scan_v0" / "targets.csv")
    sectors = ("runway", "west", "east")
    for doc in leaderboard:
        mine = [t for t in targets if t["policy"] == LABELS.get(doc["policy"], doc["policy"])]
        in_sector = [t for t in mine if t["sector"]]
        detected = [t["detected"] == "True" for t in in_sector]
        assert printed(doc["p_detect (all)"], np.mean(detected)), doc["policy"]
        per = doc["p_detect runway / west / east"].split("/")
        for cell, name in zip(per, sectors, strict=True):
            sel = [t["detected"] == "True" for t in mine if t["sector"] == name]
            assert printed(cell, np.mean(sel)), (doc["policy"], name)
        assert int(doc["breaches"]) == sum(t["breached"] == "True" for t in mine)
        assert printed(doc["KM median latency, all [95 % CI]"], km_median_s(in_sector))


def test_benchmark_per_sector_latencies_are_its_stored_targets():
    table = md_table((REPO / "docs/benchmark.md").read_text(), "| policy | runway (4 drones)")
    targets = read_csv(RESULTS / "scan_v0" / "targets.csv")
    for doc in table:
        label = LABELS.get(doc["policy"], doc["policy"])
        for col in ("runway (4 drones)", "west (8)", "east (8)"):
            name = col.split()[0]
            mine = [t for t in targets if t["policy"] == label and t["sector"] == name]
            assert printed(doc[col], km_median_s(mine)), (label, col)


def test_benchmark_20_seed_check_is_its_stored_table():
    table = md_table((REPO / "docs/benchmark.md").read_text(), "| policy | detected |")
    stored = {
        (r["policy"], r["sector"]): r for r in read_csv(RESULTS / "scan_v0/sectors_20seeds.csv")
    }
    for doc in table:
        label = LABELS.get(doc["policy"], doc["policy"])
        row = stored[(label, "all")]
        assert doc["detected"] == f"{row['detected']}/{row['drones']}"
        assert printed(doc["KM median, all"], float(row["lat_median_s"]))
        for col in ("runway (10)", "west (15)", "east (15)"):
            r = stored[(label, col.split()[0])]
            assert col.endswith(f"({r['drones']})")
            assert printed(doc[col], float(r["lat_median_s"])), (label, col)


def test_readme_detector_table_is_the_mean_and_range_of_its_stored_runs():
    """README's simulated row: mean (range) over the seeds' ``eventradar detect`` tables
    stored in ``docs/results/static_windows`` (their commands: ``docs/figures.md``)."""
    readme = (REPO / "README.md").read_text()
    (ours, paper) = md_table(readme, "| | P.3 | R.3 | F1.3 | mAP.3 | FN.3")
    runs = sorted((RESULTS / "static_windows").glob("seed*.csv"))
    assert len(runs) >= 3 and f"{len(runs)} simulated seeds" in ours[""]
    overall = [next(r for r in read_csv(p) if r["slice"] == "overall") for p in runs]
    from er_core.detect import PAPER_ROW

    for col in ("P.3", "R.3", "F1.3", "mAP.3", "FN.3", "FP/win.3", "CHR"):
        v = np.array([float(r[col]) for r in overall])
        m = re.fullmatch(r"(\S+) \((\S+)-(\S+)\)", ours[col])
        assert m, ours[col]
        for cell, want in zip(m.groups(), (v.mean(), v.min(), v.max()), strict=True):
            assert printed(cell, want), (col, cell, want)
        assert printed(paper[col], PAPER_ROW[col]), col


def test_readme_pooling_gain_is_its_stored_runs():
    readme = " ".join((REPO / "README.md").read_text().split())
    m = re.search(r"this lifts mAP\.3 from (\S+) to (\S+) at the same verifier", readme)
    runs = [RESULTS / "static_windows" / f for f in ("pool1_seed1.csv", "seed1.csv")]
    for cell, path in zip(m.groups(), runs, strict=True):
        overall = next(r for r in read_csv(path) if r["slice"] == "overall")
        assert printed(cell, float(overall["mAP.3"])), (cell, path.name)


def test_quoted_thresholds_and_spawn_ranges_are_the_shipped_ones():
    v3 = json.loads((REPO / "er_core/chg/weights/chg_lista_v3.json").read_text())
    v1 = json.loads((REPO / "er_core/chg/weights/chg_lista_v1.json").read_text())
    readme, env_md = (
        " ".join((REPO / p).read_text().split()) for p in ("README.md", "docs/env.md")
    )
    assert "the shipped verifier's 4.20" in readme and round(v3["thresholds"]["chg"], 2) == 4.20
    assert "threshold (3.62)" in env_md and round(v1["thresholds"]["chg"], 2) == 3.62
    cfg = {n: yaml.safe_load((REPO / f"er_env/configs/{n}.yaml").read_text()) for n in
           ("scan", "scan_easy", "scan_hard")}  # fmt: skip
    km = lambda c: "{:.1f}-{:.1f} km".format(*(x / 1000 for x in c["task"]["intruders"]["range_m"]))  # noqa: E731
    assert "range_m" not in cfg["scan_hard"]["task"]["intruders"]  # inherits scan's
    spawn = re.search(r"Drones spawn at (\S+ km) \(ScanEasy: (\S+ km);", env_md)  # one line
    assert spawn.groups() == (km(cfg["scan"]), km(cfg["scan_easy"]))


def test_env_operating_point_table_is_its_commands_stored_output():
    """docs/env.md's table and header line = the stored output of the command printed above
    it (re-running it takes 6 min: ``docs/figures.md``)."""
    env_md = (REPO / "docs/env.md").read_text()
    stored = (RESULTS / "operating_point_scan_v0.md").read_text()
    command = re.search(r"^(OMP_NUM_THREADS=1 \S+ bench/operating_point\.py .*)$", stored, re.M)
    assert command and f"  {command.group(1)}\n" in env_md

    def block(text: str) -> list[str]:
        head = "| threshold | M/N | freq_tol |"
        rows = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("|")]
        start = next(i for i, r in enumerate(rows) if r.startswith(head))
        return rows[start : start + 22]

    assert block(env_md) == block(stored) and len(block(stored)) == 22
    line = re.search(r"EventRadar/Scan-v0: 6 validation episodes.*", stored).group(0)
    assert f"  {line}\n" in env_md
