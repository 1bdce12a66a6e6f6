"""agents.train / agents.evaluate / agents.policies / agents.seeding, and their commands
(eventradar.cmd_agents), in process and as subprocesses into a temporary directory.

Rollouts use ``EventRadar/ScanEasy-Fast-v0`` capped at 30-40 steps (the registered limit is
1200); the whole file (slow test aside) runs in well under a minute and a half on one core.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import types
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

import er_env
from agents import evaluate as ev
from agents import policies, seeding, train
from agents.policies import HeldPolicy, PolarGridExtractor, SB3Policy, load_policy, parse_spec
from eventradar.cmd_agents import COMMANDS, train_config

ENV = "EventRadar/ScanEasy-Fast-v0"
ROOT = Path(__file__).resolve().parents[2]


def _cli(name: str, argv: list[str]) -> int:
    """An agents command in this process, as the ``eventradar`` dispatcher calls it."""
    return COMMANDS[name][1](argv)


def _make(max_steps: int = 30, **kwargs):
    return gym.make(ENV, max_episode_steps=max_steps, **kwargs)


def _same(a, b) -> None:
    """Equality of episode / target rows, NaN equal to NaN."""
    assert a.keys() == b.keys()
    for k in a:
        x, y = a[k], b[k]
        if isinstance(x, float) and math.isnan(x):
            assert isinstance(y, float) and math.isnan(y), k
        else:
            assert x == y, k


# --------------------------------------------------------------------------- seeding
class _Recorder(gym.Env):
    observation_space = gym.spaces.Discrete(1)
    action_space = gym.spaces.Discrete(1)

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.calls.append((seed, options))
        return 0, {}

    def step(self, action):
        return 0, 0.0, True, False, {}


def test_scenario_seeds_replace_the_reset_seed_and_forward_options():
    rec = _Recorder()
    env = seeding.ScenarioSeeds(rec, [7, 8], repeat=True)
    for _ in range(3):
        env.reset(seed=123, options={"k": 1})  # an autoreset or VecEnv.seed: replaced
    env.rewind()
    env.reset()
    assert rec.calls == [(7, {"k": 1}), (8, {"k": 1}), (7, {"k": 1}), (7, None)]
    rec2 = _Recorder()
    once = seeding.ScenarioSeeds(rec2, [5], repeat=False)
    once.reset(seed=1)
    once.reset(seed=2)
    assert rec2.calls == [(5, None), (None, None)]  # seeded once, then the generator goes on


def test_seed_sets_are_disjoint_and_validated():
    assert seeding.train_seeds(3, 2) == [3000, 3001]
    assert set(seeding.train_seeds(0, 1000)).isdisjoint(seeding.train_seeds(1, 1000))
    assert all(s in er_env.TRAIN_SEEDS for s in seeding.train_seeds(999, 1000))
    with pytest.raises(ValueError, match=r"seed=1000 must be in \[0, 999\]"):
        seeding.train_seeds(1000, 2)
    assert seeding.val_seeds(2) == [500_000_000, 500_000_001]
    assert seeding.held_out_seeds(1) == [1_000_000_000]
    assert seeding.parse_seeds("4-6, 9") == [4, 5, 6, 9]
    with pytest.raises(ValueError, match="'x' is not a non-negative integer"):
        seeding.parse_seeds("1,x")
    with pytest.raises(ValueError, match="range '6-4' decreases"):
        seeding.parse_seeds("6-4")
    with pytest.raises(ValueError, match="repeats a seed"):
        seeding.parse_seeds("1,0-2")


# --------------------------------------------------------------------------- hyper-parameters
@pytest.mark.parametrize("algo", ["ppo", "a2c", "dqn", "sac"])
def test_every_shipped_yaml_resolves_for_every_id(algo):
    for env_id in er_env.ENV_IDS:
        hp = train.load_hyperparams(algo, env_id)
        assert hp["policy"] == "MultiInputPolicy" and hp["features"] in train.FEATURES
        assert isinstance(hp["learning_rate"], float)
        assert isinstance(hp["policy_kwargs"]["net_arch"], list)
    assert train.load_hyperparams(algo, ENV)["env_kwargs"] == (
        {"action": "continuous"} if algo == "sac" else {}
    )


def test_hyperparams_merge_default_id_entry_and_dotted_overrides(tmp_path):
    conf = tmp_path / "ppo.yaml"
    conf.write_text(
        "default: {policy: MultiInputPolicy, n_steps: 256, policy_kwargs: {net_arch: [64, 64]}}\n"
        f"{ENV}: {{n_steps: 128}}\n"
    )
    hp = train.load_hyperparams(
        "ppo",
        ENV,
        conf=conf,
        params=train.parse_params(["policy_kwargs.net_arch=[8]", "gamma=0.9"]),
    )
    assert hp["n_steps"] == 128 and hp["gamma"] == 0.9
    assert hp["policy_kwargs"] == {"net_arch": [8]}
    assert train.load_hyperparams("ppo", "EventRadar/Scan-v0", conf=conf)["n_steps"] == 256


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("default: {policy: MultiInputPolicy, n_stepz: 3}", r"ppo.yaml:.*\.n_stepz: unknown key"),
        ("default: {policy: MultiInputPolicy, learning_rate: 3e-4}", "write the number with a dot"),
        ("default: {policy: MultiInputPolicy, seed: 3}", r"\.seed: set by the command line"),
        ("default: {n_steps: 3}", r"\.policy: missing key"),
        ("default: {policy: MlpPolicy, features: resnet}", "features: 'resnet' must be one of"),
        (
            "default: {policy: MlpPolicy, policy_kwargs: {activation_fn: gelu}}",
            r"activation_fn: 'gelu' \(valid: relu",
        ),
        ("Other-v0: {policy: MlpPolicy}", "no entry for"),
    ],
)
def test_bad_hyperparams_fail_with_the_dotted_path(tmp_path, text, match):
    conf = tmp_path / "ppo.yaml"
    conf.write_text(text + "\n")
    with pytest.raises(ValueError, match=match):
        train.load_hyperparams("ppo", ENV, conf=conf)


def test_model_kwargs_select_the_cnn_or_flatten_extractor():
    hp = train.load_hyperparams("ppo", ENV)
    _, kw = train.model_kwargs(hp)
    assert kw["policy_kwargs"]["features_extractor_class"] is PolarGridExtractor
    assert kw["policy_kwargs"]["activation_fn"] is torch.nn.Tanh
    _, kw = train.model_kwargs({**hp, "features": "flatten"})
    assert "features_extractor_class" not in kw["policy_kwargs"]


def test_cnn_pads_azimuth_circularly_only_when_asked():
    x = torch.zeros(1, 1, 4, 8)
    x[..., -1] = 1.0  # the last azimuth column
    for circular, expect in ((True, True), (False, False)):
        conv = policies.GridConv(1, 1, circular_az=circular)
        with torch.no_grad():
            conv.conv.weight.fill_(1.0)
            conv.conv.bias.zero_()
            y = conv(x)
        assert y.shape == (1, 1, 2, 4)
        assert bool((y[..., 0] > 0).all()) is expect  # the first column sees the last one


# --------------------------------------------------------------------------- policy specs
def test_policy_specs_parse_split_and_label():
    assert parse_spec("raster:dwell_steps=8,overlap=0.25").kwargs == (
        ("dwell_steps", 8),
        ("overlap", 0.25),
    )
    assert policies.split_policies("raster:dwell_steps=8,overlap=0.2,greedy,ppo:r/x/model.zip") == [
        "raster:dwell_steps=8,overlap=0.2",
        "greedy",
        "ppo:r/x/model.zip",
    ]
    assert policies.policy_label("ppo:runs/x/model.zip") == "ppo:x"
    assert policies.policy_label("sac:runs/y/best_model.zip") == "sac:y/best_model"
    assert policies.policy_label("greedy:dwell_steps=4") == "greedy:dwell_steps=4"
    with pytest.raises(ValueError, match=r"unknown policy 'rastr' \(valid: random, raster"):
        parse_spec("rastr")
    with pytest.raises(ValueError, match="'dwell' is not key=value"):
        parse_spec("raster:dwell")


def test_missing_model_files_name_their_path(tmp_path, monkeypatch):
    env = _make()
    with pytest.raises(FileNotFoundError, match=r"model file .*nope\.zip not found"):
        load_policy(f"ppo:{tmp_path}/nope.zip", env)
    monkeypatch.setattr(policies, "PRETRAINED_PATH", tmp_path / "ppo_scan.zip")
    with pytest.raises(FileNotFoundError, match=r"shipped pretrained model .*ppo_scan\.zip"):
        load_policy("pretrained", env)
    with pytest.raises(ValueError, match="unexpected keyword argument 'speed'"):
        load_policy("raster:speed=2", env)
    env.close()


# --------------------------------------------------------------------------- evaluation
def test_evaluation_on_a_fixed_seed_is_deterministic():
    from stable_baselines3 import PPO

    env = _make(30)
    model = PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu")
    for make in (lambda: load_policy("random", env, seed=5), lambda: SB3Policy(model, None)):
        first = ev.run_episode(env, make(), 1_000_000_007)
        again = ev.run_episode(env, make(), 1_000_000_007)
        _same(first[0], again[0])
        assert len(first[1]) == len(again[1]) == 1  # ScanEasy: one drone
        for a, b in zip(first[1], again[1], strict=True):
            _same(a, b)
        assert first[0]["steps"] == 30 and first[0]["truncated"]
        assert first[0]["return"] == pytest.approx(
            sum(first[0][k] for k in first[0] if k[:2] == "r_")
        )
    env.close()


def test_false_tracks_go_to_the_farthest_new_tracks():
    tracks = [
        types.SimpleNamespace(track_id=i, az_rad=az, el_rad=0.0)
        for i, az in enumerate((0.0, 0.1, 0.3))
    ]
    truth = {"az_rad": np.array([0.001]), "el_rad": np.array([0.0])}
    picked = ev.attribute_false_tracks(tracks, truth, 2)
    assert [t.track_id for t in picked] == [2, 1]
    assert ev.attribute_false_tracks(tracks, truth, 0) == []


def _target(sector, detected, km_time, breached=False, watched=True, seed=1):
    return {
        "sector": sector, "detected": detected, "km_time_s": km_time, "km_event": detected,
        "breached": breached, "watched": watched, "seed": seed,
    }  # fmt: skip


def test_sector_rows_by_hand():
    entry = ev.Entry("x", "x", {}, False)
    entry.episodes = [
        {"duration_s": 60.0, "false_by_sector": {"runway": 1, "unsectored": 2}},
        {"duration_s": 60.0, "false_by_sector": {"west": 1}},
    ]
    entry.targets = [
        _target("runway", True, 2.0),
        _target("runway", True, 4.0),
        _target("runway", False, 3.0, breached=True, seed=2),  # censored at 3 s
        _target("runway", False, 10.0, seed=2),  # pending at the end: censored at 10 s
        _target("west", False, math.nan, watched=False),  # no latency, counts as missed
        _target("", False, math.nan, watched=False),  # never watched: in no row
    ]
    rows = {r["sector"]: r for r in ev.sector_rows(entry, ["runway", "west", "east"])}
    assert list(rows) == ["runway", "west", "east", "unsectored", "all"]
    rw = rows["runway"]
    assert (rw["drones"], rw["detected"], rw["breaches"]) == (4, 2, 1)
    assert rw["p_detect"] == 0.5 and rw["lat_mean_s"] == 3.0
    # KM: S(2) = 3/4, S(4) = 3/4 * 1/2 = 3/8 (one censored at 3 s) -> median 4 s, p90 never
    assert rw["lat_median_s"] == 4.0 and math.isnan(rw["lat_p90_s"])
    # seeds resampled whole: {1, 1} -> 2 s, {1, 2} -> 4 s, {2, 2} -> no estimate (inf)
    assert (rw["lat_median_lo"], rw["lat_median_hi"]) == (2.0, math.inf)
    assert rw["false_tracks"] == 1 and rw["false_per_min"] == 0.5
    assert rows["west"]["p_detect"] == 0.0 and math.isnan(rows["west"]["lat_median_s"])
    assert rows["unsectored"]["false_tracks"] == 2 and rows["unsectored"]["drones"] == 0
    assert rows["all"]["drones"] == 5 and rows["all"]["false_per_min"] == 2.0
    assert np.isnan(rows["east"]["p_detect"])


def test_latency_cdf_plot_draws_a_line_per_policy_and_sector(tmp_path):
    import matplotlib.image

    entries = []
    for name in ("a", "b"):
        e = ev.Entry(name, name, {}, False)
        e.targets = [_target("runway", True, 1.0), _target("runway", False, 4.0)]
        entries.append(e)
    ev.plot_latency_cdf(tmp_path / "cdf.png", entries, ["runway", "west"])
    img = matplotlib.image.imread(tmp_path / "cdf.png")
    assert img.shape[1] > img.shape[0] > 100  # two panels side by side


# --------------------------------------------------------------------------- commands
def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "eventradar", *args], capture_output=True, text=True, timeout=600,
        env={"PATH": "/usr/bin:/bin", "OMP_NUM_THREADS": "1", "HOME": "/tmp",
             "PYTHONPATH": str(ROOT)},
    )  # fmt: skip


def test_train_and_evaluate_commands_run_end_to_end(tmp_path):
    run = tmp_path / "run"
    train_args = [
        "train", "--algo", "ppo", "--env", ENV, "--steps", "256", "--seed", "1",
        "--n-envs", "2", "--max-episode-steps", "40", "--eval-freq", "128",
        "--eval-episodes", "1", "--params", "n_steps=64", "batch_size=64",
        "--out", str(run), "--no-progress",
    ]  # fmt: skip
    res = _run(*train_args)
    assert res.returncode == 0, res.stderr
    assert "steps/s" in res.stdout
    for name in ("model.zip", "best_model.zip", "evaluations.npz", "run.yaml"):
        assert (run / name).is_file(), name
    assert list((run / "tb").iterdir()) and (run / "checkpoints").is_dir()
    rec = yaml.safe_load((run / "run.yaml").read_text())
    assert rec["command"] == ["eventradar", *train_args]
    cfg = rec["config"]
    assert cfg["n_steps"] == 64 and cfg["n_timesteps"] == 256 and cfg["features"] == "cnn"
    assert cfg["algo"] == "ppo" and cfg["env_id"] == ENV and cfg["max_episode_steps"] == 40
    assert rec["args"]["seed"] == 1 and rec["args"]["out"] == str(run)
    assert rec["args"]["params"] == [["n_steps", 64], ["batch_size", 64]]
    assert train.TrainConfig(**rec["args"]) == train_config(train_args[1:])  # a round trip
    assert rec["seeds"]["seed"] == 1 and rec["seeds"]["train_workers"] == [1000, 1001]
    assert rec["seeds"]["eval"] == [er_env.VAL_SEEDS[0]]
    assert rec["steps"]["done"] >= 256 and rec["steps_per_s"] > 0
    assert rec["versions"]["eventradar"] == "0.1.0"
    evals = np.load(run / "evaluations.npz")
    assert evals["timesteps"].tolist() == [128, 256]

    out = tmp_path / "eval"
    eval_args = [
        "evaluate", "--policies", f"raster,ppo:{run}/model.zip", "--env", ENV,
        "--episodes", "1", "--max-steps", "30", "--reps", "100", "--out", str(out),
    ]  # fmt: skip
    res = _run(*eval_args)
    assert res.returncode == 0, res.stderr
    assert "also ran random, oracle" in res.stdout and "| ppo:run |" in res.stdout
    assert "[4/4]" in res.stderr  # a progress line per episode: 2 asked + random, oracle
    for name in ("episodes.csv", "targets.csv", "sectors.md", "sectors.csv", "scores.md",
                 "scores.csv", "latency_cdf.png", "profile.png", "run.yaml"):  # fmt: skip
        assert (out / name).is_file(), name
    rec = yaml.safe_load((out / "run.yaml").read_text())
    assert rec["command"] == ["eventradar", *eval_args]
    with (out / "episodes.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {r["policy"] for r in rows} == {"raster", "ppo:run", "random", "oracle"}
    assert {r["seed"] for r in rows} == {str(er_env.TEST_SEEDS[0])}  # paired
    scores = {r["policy"]: r for r in rows}
    assert float(scores["random"]["score"]) == 0.0 and float(scores["oracle"]["score"]) == 1.0
    cfg = rec["config"]
    assert cfg["seeds"] == [er_env.TEST_SEEDS[0]] and cfg["max_steps"] == 30
    assert rec["seeds"] == [er_env.TEST_SEEDS[0]] and rec["episodes"] == 4
    assert [p["label"] for p in cfg["policies"]] == ["raster", "ppo:run", "random", "oracle"]
    assert rec["args"]["policies"] == ["raster", f"ppo:{run}/model.zip"]
    assert rec["versions"]["eventradar"] == "0.1.0" and "wall_time_s" in rec


def test_parallel_workers_give_the_same_outputs(tmp_path, capsys):
    base = [
        "--policies", "raster,greedy", "--env", ENV, "--seeds", "1000000003,1000000004",
        "--max-steps", "20", "--reps", "50",
    ]  # fmt: skip
    assert _cli("evaluate", [*base, "--out", str(tmp_path / "one")]) == 0
    assert _cli("evaluate", [*base, "--workers", "2", "--out", str(tmp_path / "two")]) == 0
    for name in ("episodes.csv", "targets.csv", "sectors.csv", "scores.csv"):
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    # a cache reruns nothing it holds, and gives the same outputs
    cache = ["--cache", str(tmp_path / "cache")]
    assert _cli("evaluate", [*base, *cache, "--out", str(tmp_path / "c1")]) == 0
    capsys.readouterr()
    assert _cli("evaluate", [*base, *cache, "--workers", "2", "--out", str(tmp_path / "c2")]) == 0
    assert "8 of 8 episodes reused" in capsys.readouterr().err  # 2 asked + random, oracle
    for name in ("episodes.csv", "targets.csv"):
        assert (tmp_path / "c2" / name).read_bytes() == (tmp_path / "one" / name).read_bytes()
    assert _cli("evaluate", [*base, "--workers", "0", "--out", str(tmp_path / "bad")]) == 2
    assert "workers=0 must be >= 1" in capsys.readouterr().err


def test_no_normalise_runs_only_the_asked_policies(tmp_path, capsys):
    out = tmp_path / "nn"
    argv = ["--policies", "raster", "--env", ENV, "--episodes", "1", "--max-steps", "10",
            "--no-normalise", "--out", str(out)]  # fmt: skip
    assert _cli("evaluate", argv) == 0
    assert "[1/1] raster" in capsys.readouterr().err
    with (out / "episodes.csv").open() as f:
        assert [r["policy"] for r in csv.DictReader(f)] == ["raster"]
    assert (out / "sectors.md").is_file() and not (out / "scores.md").exists()
    assert not (out / "profile.png").exists()


@pytest.mark.parametrize(
    ("algo", "params"),
    [
        ("a2c", ["n_steps=8"]),
        ("dqn", ["buffer_size=256", "learning_starts=16", "train_freq=4"]),
        ("sac", ["buffer_size=256", "learning_starts=16", "features=flatten"]),
    ],
)
def test_other_algorithms_train_and_evaluate_in_process(tmp_path, capsys, algo, params):
    run = tmp_path / algo
    argv = [
        "--algo", algo, "--env", ENV, "--steps", "48", "--n-envs", "1",
        "--max-episode-steps", "16", "--eval-freq", "48", "--eval-episodes", "1",
        "--out", str(run), "--no-progress", "--params", *params,
    ]  # fmt: skip
    assert _cli("train", argv) == 0, capsys.readouterr().err
    assert (run / "model.zip").is_file() and (run / "best_model.zip").is_file()
    kwargs = policies.policy_env_kwargs(f"{algo}:{run}/model.zip")
    assert kwargs == ({"action": "continuous"} if algo == "sac" else {})
    if algo == "sac":  # evaluation builds the model's continuous env from the run's config
        out = tmp_path / "eval"
        evargs = ["--policies", f"sac:{run}/model.zip", "--env", ENV, "--episodes", "1",
                  "--max-steps", "8", "--reps", "20", "--out", str(out)]  # fmt: skip
        assert _cli("evaluate", evargs) == 0, capsys.readouterr().err
        cfg = yaml.safe_load((out / "run.yaml").read_text())["config"]
        assert cfg["policies"][0]["env_kwargs"] == {"action": "continuous"}
        env = _make()
        with pytest.raises(ValueError, match="was trained with action_space Box"):
            load_policy(f"sac:{run}/model.zip", env)  # the default discrete env
        env.close()


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["evaluate", "--policies", "rastr"], "unknown policy 'rastr'"),
        (["evaluate", "--policies", "ppo:/nonexistent/model.zip"], "not found"),
        (["evaluate", "--policies", "raster", "--seeds", "1,1"], "repeats a seed"),
        (["evaluate", "--policies", "raster", "--env", "EventRadar/Nope-v0"], "Nope"),
        (["train", "--algo", "ppo", "--env", "EventRadar/Nope-v0", "--out", "x"], "Nope"),
        (["train", "--algo", "ppo", "--seed", "5000", "--steps", "8", "--out", "x"], "seed=5000"),
    ],
)
def test_bad_inputs_exit_2_with_one_line(tmp_path, capsys, argv, match):
    argv = [a if a != "x" else str(tmp_path / "x") for a in argv]
    if argv[0] == "evaluate":
        argv += ["--out", str(tmp_path / "e")]
    assert _cli(argv[0], argv[1:]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and match in err and "Traceback" not in err


def test_the_command_table_does_not_import_the_agents():
    code = (
        "import sys; from eventradar.cmd_agents import COMMANDS; "
        "print(sorted(COMMANDS), all(len(h) < 80 for h, _ in COMMANDS.values())); "
        "print('stable_baselines3' in sys.modules, 'agents.train' in sys.modules)"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert res.stdout.splitlines() == [
        "['benchmark', 'demo', 'drive', 'evaluate', 'replay', 'train'] True", "False False",
    ]  # fmt: skip


def test_configs_validate_their_values_by_name(tmp_path):
    from typing import get_args

    from agents.benchmark import BenchmarkConfig
    from agents.evaluate import EvaluateConfig

    assert set(get_args(train.Algo)) == set(policies.ALGOS)
    with pytest.raises(ValueError, match=r"unknown algo 'td3' \(valid: ppo, a2c, dqn, sac\)"):
        train.TrainConfig("td3", tmp_path)
    with pytest.raises(ValueError, match="n_envs=0 must be >= 1"):
        train.TrainConfig("ppo", tmp_path, n_envs=0)
    with pytest.raises(ValueError, match="max_episode_steps=0 must be >= 1"):
        train.TrainConfig("ppo", tmp_path, max_episode_steps=0)
    cfg = train.TrainConfig("ppo", str(tmp_path), conf="x.yaml", params=[["gamma", 0.9]])
    assert cfg.out == tmp_path and cfg.conf == Path("x.yaml")
    assert cfg.params == (("gamma", 0.9),)
    with pytest.raises(TypeError, match="must be a sequence of specs, not one string"):
        EvaluateConfig("raster,greedy")
    with pytest.raises(ValueError, match=r"seeds=\(3, 3\) repeats a seed"):
        EvaluateConfig(("raster",), seeds=[3, 3])
    with pytest.raises(ValueError, match="episodes=2 but seeds lists 1 seeds"):
        EvaluateConfig(("raster",), episodes=2, seeds=(3,))
    with pytest.raises(ValueError, match="reps=5 must be >= 10"):
        EvaluateConfig(("raster",), reps=5)
    with pytest.raises(ValueError, match="unknown algo 'td3'"):
        BenchmarkConfig(algos=("td3",))
    bc = BenchmarkConfig(tasks=("ScanEasy",), train_seeds=(4,), max_steps=9, out=tmp_path)
    tc = bc.training("ScanEasy", "ppo", 4)
    assert tc.out == tmp_path / "runs" / "ScanEasy" / "ppo_s4" and tc.env_id == (
        "EventRadar/ScanEasy-v0"
    )
    assert (tc.max_episode_steps, tc.eval_episodes, tc.overwrite) == (9, 1, True)


def test_a_run_records_itself_first_and_a_finished_one_is_kept(tmp_path):
    out = tmp_path / "run"
    cfg = train.TrainConfig(
        "ppo", out, env_id=ENV, steps=8, n_envs=1, params=(("env_kwargs", {"nope": 1}),)
    )
    with pytest.raises(ValueError, match=r"with env_kwargs \{.nope.: 1\}: unexpected arguments"):
        train.train(cfg, ["eventradar", "train", "--x"])
    rec = yaml.safe_load((out / "run.yaml").read_text())  # written before the envs
    assert rec["command"] == ["eventradar", "train", "--x"] and "steps" not in rec
    assert rec["config"]["env_kwargs"] == {"nope": 1} and rec["seeds"]["eval"]
    with pytest.raises(ValueError, match="'nope'"):  # a stopped run does not block a rerun
        train.train(cfg)
    assert yaml.safe_load((out / "run.yaml").read_text())["command"] == sys.orig_argv
    (out / "run.yaml").write_text("steps: {done: 8}\n")  # a finished run
    with pytest.raises(FileExistsError, match="already holds a run"):
        train.train(cfg)


# --------------------------------------------------------------------------- learnability
@pytest.mark.slow
def test_short_ppo_beats_random(tmp_path):
    """3072 PPO steps on ScanEasy-Fast (episodes capped at 100 windows) beat the random
    baseline, and the same model before training, on 5 held-out seeds.

    With drones rarely confirmed at 320x180 (docs/env.md) the return is mostly the slew
    cost, so what PPO learns here is to stop slewing: a learnability check of the training
    path, not of detection. An untrained deterministic PPO already slews less than random
    (its argmax rarely changes), which is why the untrained model is the second bar."""
    from stable_baselines3 import PPO

    run = tmp_path / "run"
    cfg = train.TrainConfig(
        "ppo", run, env_id=ENV, steps=3072, seed=0, n_envs=2, max_episode_steps=100,
        eval_freq=100_000, eval_episodes=1, params=(("n_steps", 128),), progress=False,
    )  # fmt: skip
    assert train.train(cfg)["steps"]["done"] >= 3072
    env = _make(100)
    seeds = seeding.held_out_seeds(5)
    policy, kwargs = train.model_kwargs(
        train.load_hyperparams("ppo", ENV, params=[("n_steps", 128)])
    )
    untrained = SB3Policy(PPO(policy, env, seed=0, device="cpu", **kwargs), None)
    trained = load_policy(f"ppo:{run}/model.zip", env)

    def mean_return(make) -> float:
        return float(np.mean([ev.run_episode(env, make(s), s)[0]["return"] for s in seeds]))

    ppo = mean_return(lambda s: trained)
    before = mean_return(lambda s: untrained)
    rnd = mean_return(lambda s: load_policy("random", env, seed=s))
    env.close()
    assert ppo > rnd, (ppo, rnd)
    assert ppo > before, (ppo, before)


def test_demo_shows_its_three_parts_and_says_what_its_seeds_allow(tmp_path):
    out = tmp_path / "demo"
    res = _run(
        "demo", "--env", ENV, "--policies", "raster,greedy", "--episodes", "1",
        "--workers", "1", "--max-steps", "12", "--clip-steps", "4", "--reps", "50",
        "--detect-windows", "3", "--out", str(out),
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    text = res.stdout
    assert "[1/3] the detector" in text and "| EventRadar (ours, overall) |" in text
    assert "mAP.3: average precision" in text and "tracks: " in text  # legend, summary
    assert "| policy | detected | breaches | median_latency_s |" in text
    assert "episodes capped at 12 windows: not comparable to any ranking" in text
    assert "docs/benchmark.md" in text and "[3/3] greedy's episode on seed" in text
    assert (out / "detector" / "table.md").is_file() and (out / "detector" / "run.yaml").is_file()
    assert (out / "policies" / "sectors.md").is_file() and (out / "episode.png").is_file()
    rec = yaml.safe_load((out / "run.yaml").read_text())
    assert rec["command"][:2] == ["eventradar", "demo"] and rec["wall_time_s"] > 0
    assert rec["seeds"] == {"scenario": 1, "episodes": [er_env.TEST_SEEDS[0]]}
    assert "started_utc" in rec and rec["versions"]["eventradar"]
    import cv2

    cap = cv2.VideoCapture(str(out / "clip.mp4"))
    assert cap.isOpened() and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 4  # the first 4 steps
    cap.release()


def test_a_bad_demo_input_fails_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "demo"
    assert _cli("demo", ["--scenario", "no_such_scenario", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no such scenario (known: " in err and " default, " in err
    assert _cli("demo", ["--policies", "raster,nope", "--out", str(out)]) == 2
    assert "unknown policy 'nope'" in capsys.readouterr().err
    assert not out.exists()


def test_benchmark_trains_evaluates_and_writes_the_leaderboard(tmp_path):
    out = tmp_path / "bench"
    argv = [
        "benchmark", "--tasks", "ScanEasy-Fast", "--train-seeds", "0", "--steps", "64",
        "--n-envs", "1", "--episodes", "1", "--workers", "1", "--max-steps", "12",
        "--reps", "50", "--out", str(out),
    ]  # fmt: skip
    res = _run(*argv)
    assert res.returncode == 0, res.stderr
    assert (out / "runs" / "ScanEasy-Fast" / "ppo_s0" / "model.zip").is_file()
    with (out / "leaderboard.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["policy"] for r in rows] == [
        "random", "raster", "sector_raster", "greedy", "oracle", "ppo:ppo_s0",
    ]  # fmt: skip
    assert rows[0]["iqm"] == "0.0" and rows[4]["iqm"] == "1.0"
    assert "| ScanEasy-Fast | raster |" in (out / "leaderboard.md").read_text()
    # the run and the evaluation record the benchmark's command and their own configs
    rec = yaml.safe_load((out / "runs" / "ScanEasy-Fast" / "ppo_s0" / "run.yaml").read_text())
    assert rec["command"] == ["eventradar", *argv]
    assert rec["args"]["max_episode_steps"] == 12 and rec["args"]["eval_episodes"] == 1
    assert rec["args"]["overwrite"] and rec["steps"]["requested"] == 64
    ev_rec = yaml.safe_load((out / "eval" / "ScanEasy-Fast" / "run.yaml").read_text())
    assert ev_rec["command"] == ["eventradar", *argv]
    assert ev_rec["args"]["policies"][-1].endswith("ppo_s0/model.zip")
    assert _run(*argv).returncode == 2  # the output rule: a non-empty folder is refused
    again = _run(*argv, "--resume")  # resumes: the trained run is kept
    assert again.returncode == 0 and "[benchmark] keep" in again.stdout


def test_export_keeps_the_weights_and_the_shipped_policy_loads(tmp_path):
    from stable_baselines3 import PPO

    from agents.policies import PRETRAINED_PATH, export_for_inference

    env = _make(10)
    model = PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu")
    model.learn(8)  # Adam holds moments now
    model.save(tmp_path / "full.zip")
    small = export_for_inference("ppo", tmp_path / "full.zip", tmp_path / "small.zip")
    assert small.stat().st_size < (tmp_path / "full.zip").stat().st_size
    a, b = model.policy.state_dict(), PPO.load(small, device="cpu").policy.state_dict()
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    env.close()
    # the shipped model acts in the default task's spaces
    scan = gym.make("EventRadar/Scan-v0", max_episode_steps=2)
    pol = load_policy("pretrained", scan)
    obs, _ = scan.reset(seed=0)
    assert scan.action_space.contains(pol.predict(obs)[0])
    assert PRETRAINED_PATH.stat().st_size < 3_000_000
    scan.close()


class _Counter:
    """A stand-in model: its n-th predict returns action n."""

    def __init__(self) -> None:
        self.calls = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        return np.int64(self.calls), None


def test_a_held_policy_decides_every_kth_window_and_reset_starts_a_decision():
    pol = HeldPolicy(_Counter(), 3)
    assert [int(pol.predict(None)[0]) for _ in range(7)] == [1, 1, 1, 2, 2, 2, 3]
    pol.reset()
    assert int(pol.predict(None)[0]) == 4 and pol.calls == 4  # attributes of the inner one
    with pytest.raises(ValueError, match="action_repeat 0 must be an integer >= 1"):
        HeldPolicy(_Counter(), 0)


def test_learned_specs_take_stochastic_only():
    p = parse_spec("ppo:runs/x/model.zip,stochastic=true")
    assert p.path == Path("runs/x/model.zip") and dict(p.kwargs) == {"stochastic": True}
    assert policies.policy_label(p.text) == "ppo:x,stochastic"
    assert dict(parse_spec("pretrained:stochastic=true").kwargs) == {"stochastic": True}
    for bad in ("pretrained:repeat=2", "ppo:m.zip,stochastic=2"):
        with pytest.raises(ValueError, match="learned policies take only stochastic"):
            parse_spec(bad)


def test_stochastic_play_is_seeded_by_the_episode(tmp_path):
    from stable_baselines3 import PPO

    env = _make(12)
    PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu").save(
        tmp_path / "model.zip"
    )
    pol = load_policy(f"ppo:{tmp_path / 'model.zip'},stochastic=true", env)
    runs = [ev.run_episode(env, pol, s)[0]["return"] for s in (7, 7, 8)]
    assert runs[0] == runs[1]  # same scenario seed: the same samples
    actions = []
    for s in (7, 8):
        obs, _ = env.reset(seed=s)
        pol.seed_episode(s)
        actions.append([int(pol.predict(obs)[0]) for _ in range(12)])
    assert actions[0] != actions[1] and len(set(actions[0])) > 1  # samples, not the mode
    env.close()


def test_baseline_specs_take_repeat():
    env = _make(10)
    pol = load_policy("raster:dwell_steps=1,repeat=6", env)
    assert isinstance(pol, HeldPolicy) and pol.repeat == 6 and pol.dwell_steps == 1
    assert not isinstance(load_policy("raster", env), HeldPolicy)
    env.close()


def test_action_repeat_is_read_from_the_run_config_and_checked(tmp_path):
    from stable_baselines3 import PPO

    env = _make(10)
    PPO("MultiInputPolicy", env, n_steps=8, batch_size=8, seed=0, device="cpu").save(
        tmp_path / "model.zip"
    )
    spec = f"ppo:{tmp_path / 'model.zip'}"
    assert isinstance(load_policy(spec, env), SB3Policy)  # no run config beside it
    (tmp_path / "config.yaml").write_text("action_repeat: 4\nenv_kwargs: {}\n")  # an old run
    held = load_policy(spec, env)
    assert isinstance(held, HeldPolicy) and held.repeat == 4 and isinstance(held.policy, SB3Policy)
    (tmp_path / "checkpoints").mkdir()  # a checkpoint reads its run's config
    (tmp_path / "model.zip").rename(tmp_path / "checkpoints" / "ppo_8_steps.zip")
    assert load_policy(f"ppo:{tmp_path / 'checkpoints' / 'ppo_8_steps.zip'}", env).repeat == 4
    (tmp_path / "checkpoints" / "ppo_8_steps.zip").rename(tmp_path / "model.zip")
    (tmp_path / "config.yaml").write_text("action_repeat: 0\n")
    with pytest.raises(ValueError, match="action_repeat 0 must be an integer >= 1"):
        load_policy(spec, env)
    # a run's run.yaml config wins over an old config.yaml; a record without one does not
    (tmp_path / "run.yaml").write_text("command: x\n")
    with pytest.raises(ValueError, match="action_repeat 0 must be an integer >= 1"):
        load_policy(spec, env)
    (tmp_path / "run.yaml").write_text("command: x\nconfig: {action_repeat: 3, env_kwargs: {}}\n")
    assert load_policy(spec, env).repeat == 3
    assert policies.run_config(parse_spec(spec))["action_repeat"] == 3
    conf = tmp_path / "ppo.yaml"
    conf.write_text("default: {policy: MultiInputPolicy, action_repeat: 2.5}\n")
    with pytest.raises(ValueError, match=r"\.action_repeat: 2\.5 must be an integer >= 1"):
        train.load_hyperparams("ppo", ENV, conf=conf)
    env.close()


def _stored_eval(tmp_path: Path, keep: set[str] | None = None) -> Path:
    """A copy of the stored Scan-v0 evaluation's episodes.csv and config (``keep``: only
    those policies' episodes)."""
    src = Path(__file__).resolve().parents[2] / "docs" / "results" / "scan_v0"
    out = tmp_path / "eval"
    out.mkdir()
    (out / "config.yaml").write_text((src / "config.yaml").read_text())
    with (src / "episodes.csv").open() as f, (out / "episodes.csv").open("w") as g:
        for i, line in enumerate(f):
            if i == 0 or keep is None or line.split(",")[0] in keep:
                g.write(line)
    return out


def test_rescore_rewrites_the_score_table_from_the_stored_returns(tmp_path):
    out = _stored_eval(tmp_path)
    rows = {r["policy"]: r for r in ev.rescore(out, reps=10)}
    with (out / "episodes.csv").open() as f:
        eps = [r for r in csv.DictReader(f)]
    ret = {p: np.array([float(r["return"]) for r in eps if r["policy"] == p]) for p in rows}
    s = (ret["raster"] - ret["random"]) / (ret["oracle"] - ret["random"])
    assert rows["raster"]["median"] == pytest.approx(np.median(s))
    assert rows["raster"]["mean"] == pytest.approx(s.mean())
    assert rows["raster"]["median"] != pytest.approx(s.mean())
    table = (out / "scores.md").read_text()
    assert table.startswith("# Normalised scores: EventRadar/Scan-v0, 10 seeds")
    assert f"| raster | 10 | {rows['raster']['iqm']:.3f} [" in table
    with (out / "scores.csv").open() as f:
        assert [r["policy"] for r in csv.DictReader(f)] == list(rows)


def test_rescore_names_what_is_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"no run\.yaml or config\.yaml"):
        ev.rescore(tmp_path)
    out = _stored_eval(tmp_path, keep={"random", "raster"})
    with pytest.raises(ValueError, match=r"no episodes of \['oracle'\]"):
        ev.rescore(out, reps=10)
