"""agents.demo's statements about its seeds and the published leaderboard, agents.progress,
agents.episode_view (issue 22: a demo that tells the truth, progress everywhere)."""

from __future__ import annotations

import csv
from pathlib import Path

import gymnasium as gym
import pytest

import er_env
from agents import demo
from agents.evaluate import run_episode, write_csv
from agents.progress import StepBar

ROOT = Path(__file__).resolve().parents[2]


def test_fewer_seeds_than_the_protocol_are_too_few_to_rank_and_name_the_leaderboard():
    note = demo.ranking_note(1, 2, None)
    assert note.startswith("1 seed (2 drones per policy): too few to rank")
    assert "docs/benchmark.md: 10 seeds" in note
    assert demo.ranking_note(3, 2, None).startswith("3 seeds (2 drones per policy)")
    capped = demo.ranking_note(10, 2, 40)
    assert capped.startswith("episodes capped at 40 windows: not comparable to any ranking")
    assert "too few" not in demo.ranking_note(10, 2, None)


def test_the_published_order_is_read_from_the_published_scores():
    with (ROOT / demo.PUBLISHED_SCORES).open() as f:
        iqm = {r["policy"]: float(r["iqm"]) for r in csv.DictReader(f)}
    text = demo.published_ranking(demo.PUBLISHED_ENV, ["raster", "greedy", "pretrained"])
    order = sorted(("raster", "greedy", "pretrained"), key=lambda p: -iqm[p])
    assert f"by normalised IQM: {' > '.join(order)}" in text
    assert "not here" in demo.published_ranking("EventRadar/ScanEasy-v0", ["raster"])


def _published_rows(policy: str, seed: str) -> list[dict]:
    with (ROOT / demo.PUBLISHED_EPISODES).open() as f:
        return [r for r in csv.DictReader(f) if r["policy"] == policy and r["seed"] == seed]


def test_the_check_against_the_published_episodes_finds_same_and_different(tmp_path):
    (row,) = _published_rows("raster", str(er_env.TEST_SEEDS[0]))
    path = tmp_path / "episodes.csv"
    write_csv(path, [row])
    same = demo.published_check(demo.PUBLISHED_ENV, None, path)
    assert same.startswith("1 of 1 episodes are the published run's own")
    write_csv(path, [dict(row, **{"return": str(float(row["return"]) + 1e-3)})])
    assert f"differing: raster seed {row['seed']}" in demo.published_check(
        demo.PUBLISHED_ENV, None, path
    )
    write_csv(path, [dict(row, seed="7")])
    assert "1 not in it" in demo.published_check(demo.PUBLISHED_ENV, None, path)
    assert "no check" in demo.published_check(demo.PUBLISHED_ENV, 40, path)


def test_summary_rows_come_from_the_evaluations_files(tmp_path):
    write_csv(tmp_path / "sectors.csv", [
        {"policy": "raster", "sector": "west", "drones": 1, "detected": 1, "breaches": 0},
        {"policy": "raster", "sector": "all", "drones": 2, "detected": 1, "breaches": 1,
         "lat_median_s": "-", "false_per_min": 0.5},
    ])  # fmt: skip
    write_csv(tmp_path / "episodes.csv", [{"policy": "raster", "return": 0.25},
                                          {"policy": "raster", "return": -0.75}])  # fmt: skip
    (row,) = demo.summary_rows(tmp_path)
    assert row["detected"] == "1/2" and row["breaches"] == 1 and row["mean_return"] == -0.25
    assert row["median_latency_s"] != row["median_latency_s"]  # "-": NaN, printed "-"


def test_a_step_bar_drops_what_a_finished_episode_did_not_use(capsys):
    with StepBar(3, 100, desc="episodes") as bar:
        bar.add_steps(40)
        bar.finish_episode(40, "[1/3] done")
        assert bar.bar.total == 240 and bar.finished == 1
        bar.set_steps(30)  # a counter never goes back
        assert bar.bar.n == 40
        bar.set_steps(140)
        assert bar.bar.n == 140
    err = capsys.readouterr().err
    assert "[1/3] done" in err and "at most" in err and "episodes 1/3" in err
    with pytest.raises(ValueError, match="cap=0 must be >= 1"):
        StepBar(1, 0)


def test_an_episode_is_shown_as_a_clip_and_a_figure_with_a_legend(tmp_path):
    import cv2

    from agents.baselines import BASELINES
    from agents.episode_view import EpisodeRecorder

    env = gym.make("EventRadar/ScanEasy-Fast-v0", render_mode="rgb_array", max_episode_steps=6)
    rec = EpisodeRecorder(tmp_path / "clip.mp4", tmp_path / "ep.png", steps=4, title="raster")
    ep, _ = run_episode(env, BASELINES["raster"](env), er_env.TEST_SEEDS[0], rec)
    labels = rec.close()
    env.close()
    assert ep["steps"] == 6 and rec.frames == 4 and len(rec.t_s) == 6
    assert rec.drones and all(len(d.t_s) == 6 for d in rec.drones.values())
    for label in ("gimbal pointing", "field of view", "sector runway", "drone 0 (truth)",
                  "confirmed track (detected)", "breach (reached the site)"):  # fmt: skip
        assert label in labels
    cap = cv2.VideoCapture(str(tmp_path / "clip.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 4
    cap.release()
    assert cv2.imread(str(tmp_path / "ep.png")) is not None
