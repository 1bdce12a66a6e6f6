"""Issue 22, point 3: evaluate and train say up front what they will run, unasked work
included (the normalisation's random / oracle episodes, a short run's evaluations)."""

from __future__ import annotations

from agents.evaluate import Entry, plan_entries, plan_line
from agents.train import TrainConfig, evaluation_plan


def test_evaluate_names_the_unasked_normalisation_episodes_before_running():
    asked, extra, _ = plan_entries(["raster", "greedy"])
    assert plan_line("EventRadar/Scan-v0", asked, extra, 10) == (
        "evaluating raster, greedy on EventRadar/Scan-v0: 20 episodes (10 seeds) + 20 of "
        "random, oracle (not asked for) for the normalised scores; --no-normalise skips them"
    )


def test_evaluate_without_normalisation_runs_only_what_was_asked():
    asked, extra, _ = plan_entries(["raster", "greedy"], normalise=False)
    assert extra == []
    assert plan_line("EventRadar/Scan-v0", asked, extra, 3) == (
        "evaluating raster, greedy on EventRadar/Scan-v0: 6 episodes (3 seeds)"
    )
    asked = [Entry("random", "random", {}, False), Entry("oracle", "oracle", {}, False)]
    assert plan_line("E", asked, [], 1).endswith("2 episodes (1 seed)")


def test_train_says_how_much_evaluation_its_budget_holds(tmp_path):
    cfg = TrainConfig("ppo", tmp_path / "run", steps=256, eval_freq=10_000, eval_episodes=1)
    assert evaluation_plan(cfg, 256) == (
        "evaluations: about 1 of 1 full episodes each (VAL_SEEDS), every 256 env steps of the "
        "256; --eval-episodes and --eval-freq set them"
    )
    cfg = TrainConfig("ppo", tmp_path / "run", eval_freq=128, eval_episodes=3)
    assert evaluation_plan(cfg, 512).startswith("evaluations: about 4 of 3 full episodes each")
