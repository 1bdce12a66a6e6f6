"""Train an SB3 agent on a scan-scheduling env: :func:`train` of a :class:`TrainConfig`.

```python
from agents.train import TrainConfig, train
record = train(TrainConfig("ppo", "runs/ppo_easy", env_id="EventRadar/ScanEasy-Fast-v0",
                           steps=200_000, params=(("n_steps", 64),)))
```
(``eventradar train --algo ppo --env ... --steps ... --out ...`` builds the same config,
see :mod:`eventradar.cmd_agents`).

Hyper-parameters come from ``agents/configs/<algo>.yaml`` (RL Zoo layout: per env id over
a ``default`` entry; see the comments in ``ppo.yaml``), then the ``params`` overrides
(dotted keys reach into mappings). The run directory receives

===========================  ==============================================================
``model.zip``                the final model (``ALGO.load``; ``eventradar evaluate
                             --policies ALGO:DIR/model.zip``)
``best_model.zip``           the best model of the evaluations on VAL_SEEDS (EvalCallback)
``evaluations.npz``          ``timesteps``, ``results`` (returns), ``ep_lengths`` of each
                             evaluation
``checkpoints/``             ``<algo>_<steps>_steps.zip`` every ``--checkpoint-freq`` steps
``cloned.zip``               with a ``pretrain`` entry: the model after behaviour cloning,
                             before RL
``tb/``                      TensorBoard logs (``tensorboard --logdir DIR/tb``)
``monitor/``                 SB3 Monitor CSVs (per-episode return and length) of every env
``run.yaml``                 the run record (:mod:`agents.records`): command, versions,
                             machine, ``config`` (the resolved hyper-parameters, env id and
                             env kwargs), ``seeds``, ``args`` (the :class:`TrainConfig`);
                             written at the start, completed at the end with the steps,
                             evaluations, wall time and steps/s
===========================  ==============================================================

Design notes. Workers are ``SubprocVecEnv`` processes (``DummyVecEnv`` for one env), each
built by the module-level :func:`make_env`, which sets ``torch.set_num_threads(1)`` first:
on two cores, torch's default intra-op threads in every process oversubscribe the CPU (PPO
~10x slower, measured in shared/research/rl_env_anchors.md). Scenario seeds are owned by
:class:`agents.seeding.ScenarioSeeds` (training worker i of ``seed=S`` gets
``S * 1000 + i``; evaluations replay the first ``eval_episodes`` VAL_SEEDS). The
evaluation env runs in this process. ``eval_freq`` and ``checkpoint_freq`` count env
steps over all workers (SB3 counts calls per env; the conversion divides by ``n_envs``);
with ``steps`` below ``eval_freq`` the one evaluation runs at the end, so
``best_model.zip`` always exists. ``steps/s`` is measured over ``model.learn`` (rollouts,
updates and evaluations); ``steps_per_s_excl_eval`` leaves the evaluations out. Calling
:func:`train` from a script needs the ``if __name__ == "__main__":`` guard: SubprocVecEnv
starts its workers with ``forkserver``, which re-imports the main module.
"""

from __future__ import annotations

import copy
import functools
import inspect
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

import yaml

from er_core.config import packaged

CONFIG_DIR = packaged("agents", "configs")
"""``<algo>.yaml`` hyper-parameter files."""

ZOO_KEYS = (
    "policy", "features", "features_kwargs", "env_kwargs", "n_timesteps", "pretrain",
    "action_repeat",
)  # fmt: skip
"""YAML keys that are not algorithm keyword arguments."""

CLI_KEYS = ("env", "seed", "device", "tensorboard_log", "verbose", "_init_setup_model")
"""Algorithm arguments set by the command line, not by the YAML."""

FEATURES = ("cnn", "flatten", "tiles")

Algo = Literal["ppo", "a2c", "dqn", "sac"]
"""SB3 algorithms by name: the keys of :data:`agents.policies.ALGOS`."""


def check_algo(algo: Any) -> None:
    """A ValueError naming ``algo`` and the valid names unless it is an :data:`Algo`."""
    if algo not in get_args(Algo):
        raise ValueError(f"unknown algo {algo!r} (valid: {', '.join(get_args(Algo))})")


@dataclass(frozen=True)
class TrainConfig:
    """One training run: everything :func:`train` takes.

    Args:
        algo: the SB3 algorithm.
        out: run directory.
        env_id: the env id to train on.
        steps: env steps over all workers; None: the recipe's ``n_timesteps``.
        seed: run seed (torch, and the workers' scenarios: ``seed * 1000 + i``).
        n_envs: training envs (SubprocVecEnv workers if > 1).
        eval_freq: env steps (all envs) between evaluations on VAL_SEEDS.
        eval_episodes: episodes per evaluation.
        checkpoint_freq: env steps (all envs) between checkpoints.
        max_episode_steps: TimeLimit override [windows]; None: the id's.
        conf: hyper-parameter recipe (YAML); None: ``CONFIG_DIR / f"{algo}.yaml"``.
        params: ``(dotted key, value)`` overrides of the recipe (see :func:`parse_params`).
        device: torch device.
        verbose: SB3 verbosity.
        progress: SB3's progress bar.
        overwrite: replace a finished run already in ``out``.

    Raises:
        ValueError: an unknown algorithm or a count below 1 (the value named).
    """

    algo: Algo
    out: Path
    env_id: str = "EventRadar/Scan-v0"
    steps: int | None = None
    seed: int = 0
    n_envs: int = 2
    eval_freq: int = 10_000
    eval_episodes: int = 5
    checkpoint_freq: int = 50_000
    max_episode_steps: int | None = None
    conf: Path | None = None
    params: tuple[tuple[str, Any], ...] = ()
    device: str = "cpu"
    verbose: Literal[0, 1, 2] = 0
    progress: bool = True
    overwrite: bool = False

    def __post_init__(self) -> None:
        check_algo(self.algo)
        object.__setattr__(self, "out", Path(self.out))
        if self.conf is not None:
            object.__setattr__(self, "conf", Path(self.conf))
        object.__setattr__(self, "params", tuple((str(k), v) for k, v in self.params))
        for name in ("n_envs", "eval_freq", "eval_episodes", "checkpoint_freq"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 1")
        if self.max_episode_steps is not None and self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps={self.max_episode_steps} must be >= 1")
        if self.verbose not in (0, 1, 2):
            raise ValueError(f"verbose={self.verbose!r} must be 0, 1 or 2")


# --------------------------------------------------------------------------- hyper-parameters
def _merge_dotted(hp: dict[str, Any], key: str, value: Any) -> None:
    node = hp
    *parents, leaf = key.split(".")
    for p in parents:
        child = node.get(p)
        if child is None:
            child = node[p] = {}
        if not isinstance(child, dict):
            raise ValueError(f"params {key}: {p!r} is not a mapping ({child!r})")
        node = child
    node[leaf] = value


def parse_params(items: Sequence[str]) -> list[tuple[str, Any]]:
    """``key=value`` overrides; values are YAML (``64``, ``3.0e-4``, ``[32, 32]``, ``tanh``)."""
    out = []
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise ValueError(f"--params {item!r} is not key=value")
        out.append((key.strip(), yaml.safe_load(value)))
    return out


def _numeric_strings(value: Any, where: str) -> None:
    """Reject numbers that YAML read as strings (``3e-4``) anywhere in a value."""
    if isinstance(value, dict):
        for k, v in value.items():
            _numeric_strings(v, f"{where}.{k}")
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _numeric_strings(v, f"{where}[{i}]")
    elif isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return
        raise ValueError(
            f"{where}: {value!r} is a string; write the number with a dot (3.0e-4): YAML "
            "reads 3e-4 as a string"
        )


def load_hyperparams(
    algo: str,
    env_id: str,
    *,
    conf: str | Path | None = None,
    params: Sequence[tuple[str, Any]] = (),
) -> dict[str, Any]:
    """The resolved hyper-parameters of ``algo`` on ``env_id``: ``default`` updated by the
    id's entry (key by key), then by ``params``; validated.

    Raises:
        ValueError: unknown algorithm, a file without the needed entry, an unknown key (with
            its dotted path), a key the command line owns, or a malformed value.
        FileNotFoundError: the YAML file is absent.
    """
    from agents.policies import ACTIVATIONS, ALGOS, check_repeat

    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r} (valid: {', '.join(ALGOS)})")
    path = Path(conf) if conf is not None else CONFIG_DIR / f"{algo}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"hyper-parameter file {path} not found")
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: top level must be a mapping of env ids")
    for key, entry in data.items():
        if not isinstance(entry, dict):
            raise ValueError(f"{path}: {key}: must be a mapping, got {entry!r}")
    if "default" not in data and env_id not in data:
        raise ValueError(f"{path}: no entry for {env_id!r} and no default")
    hp = copy.deepcopy(data.get("default", {}))
    hp.update(copy.deepcopy(data.get(env_id, {})))
    for key, value in params:
        _merge_dotted(hp, key, value)

    where = f"{path.name}:{env_id}"
    allowed = set(inspect.signature(ALGOS[algo].__init__).parameters) - {"self"}
    for key, value in hp.items():
        if key in CLI_KEYS:
            raise ValueError(f"{where}.{key}: set by the command line, not the YAML")
        if key not in allowed and key not in ZOO_KEYS:
            raise ValueError(f"{where}.{key}: unknown key for {algo}")
        _numeric_strings(value, f"{where}.{key}")
    if "policy" not in hp:
        raise ValueError(f"{where}.policy: missing key")
    hp.setdefault("features", "flatten")
    if hp["features"] not in FEATURES:
        raise ValueError(f"{where}.features: {hp['features']!r} must be one of {FEATURES}")
    for key in ("policy_kwargs", "features_kwargs", "env_kwargs"):
        if not isinstance(hp.setdefault(key, {}), dict):
            raise ValueError(f"{where}.{key}: must be a mapping, got {hp[key]!r}")
    check_repeat(hp.setdefault("action_repeat", 1), f"{where}.action_repeat:")
    if hp.get("pretrain") is not None:
        from agents.imitation import check_config

        hp["pretrain"] = check_config(hp["pretrain"], f"{where}.pretrain")
    act = hp["policy_kwargs"].get("activation_fn")
    if act is not None and act not in ACTIVATIONS:
        raise ValueError(
            f"{where}.policy_kwargs.activation_fn: {act!r} (valid: {', '.join(ACTIVATIONS)})"
        )
    return hp


def model_kwargs(
    hp: dict[str, Any], *, circular_az: bool = False, env: Any = None
) -> tuple[Any, dict[str, Any]]:
    """``(policy, kwargs)`` for the algorithm's constructor from resolved hyper-parameters:
    the activation name becomes its class, ``features: cnn`` the custom extractor,
    ``features: tiles`` the tile-scoring policy (:mod:`agents.tile_policy`, whose layout is
    read from ``env``)."""
    from agents.policies import ACTIVATIONS, PolarGridExtractor

    kwargs = {k: copy.deepcopy(v) for k, v in hp.items() if k not in ZOO_KEYS}
    pk = kwargs.pop("policy_kwargs", {})
    if "activation_fn" in pk:
        pk["activation_fn"] = ACTIVATIONS[pk["activation_fn"]]
    if hp["features"] == "cnn":
        pk["features_extractor_class"] = PolarGridExtractor
        fk = dict(hp.get("features_kwargs", {}))
        if "channels" in fk:
            fk["channels"] = tuple(fk["channels"])
        pk["features_extractor_kwargs"] = {"circular_az": circular_az, **fk}
    policy: Any = hp["policy"]
    if hp["features"] == "tiles":
        from agents.tile_policy import TilePolicy, tile_layout

        if env is None:
            raise ValueError("features: tiles needs the env to read the tile layout from")
        policy = TilePolicy
        pk["features_extractor_kwargs"] = {**tile_layout(env), **hp.get("features_kwargs", {})}
    if pk:
        kwargs["policy_kwargs"] = pk
    return policy, kwargs


# --------------------------------------------------------------------------- envs
def make_env(
    env_id: str,
    env_kwargs: dict[str, Any],
    seeds: Sequence[int],
    *,
    repeat: bool,
    max_episode_steps: int | None = None,
    monitor_file: str | None = None,
    action_repeat: int = 1,
):
    """One env of a run (module level, so SubprocVecEnv workers can unpickle it): torch
    threads 1, ``gym.make`` (registering ``er_env`` in this process), ``ActionRepeat``
    outside its ``TimeLimit`` when ``action_repeat`` > 1, scenario seeds, Monitor."""
    import gymnasium as gym
    import torch
    from stable_baselines3.common.monitor import Monitor

    import er_env  # noqa: F401  (registers the ids in a fresh worker process)
    from agents.seeding import ScenarioSeeds

    torch.set_num_threads(1)
    kwargs = dict(env_kwargs)
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    env = gym.make(env_id, **kwargs)
    if action_repeat > 1:
        from er_env.wrappers import ActionRepeat

        env = ActionRepeat(env, action_repeat)
    return Monitor(ScenarioSeeds(env, seeds, repeat=repeat), filename=monitor_file)


def _eval_callback_class():
    from stable_baselines3.common.callbacks import EvalCallback

    class SeededEvalCallback(EvalCallback):
        """EvalCallback that rewinds the evaluation seeds before every evaluation (so each
        one plays the same scenarios), times the evaluations and says as each of their
        episodes ends how far the evaluation is (full episodes take minutes, and the
        training bar stands still meanwhile)."""

        eval_s = 0.0
        _episode_t0 = 0.0
        _episodes_done = 0

        def _on_step(self) -> bool:
            if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
                return super()._on_step()
            self.eval_env.env_method("rewind")
            t0 = time.perf_counter()
            self._episode_t0, self._episodes_done = t0, 0
            try:
                return super()._on_step()
            finally:
                self.eval_s += time.perf_counter() - t0

        def _log_success_callback(self, locals_: dict, globals_: dict) -> None:
            super()._log_success_callback(locals_, globals_)
            if not locals_["done"]:
                return
            self._episodes_done += 1
            now = time.perf_counter()
            i = locals_["i"]
            print(
                f"evaluation at {self.num_timesteps} steps: episode {self._episodes_done}/"
                f"{self.n_eval_episodes} ended after {int(locals_['current_lengths'][i])} "
                f"steps, return {float(locals_['current_rewards'][i]):.3f} "
                f"({now - self._episode_t0:.0f} s)",
                flush=True,
            )
            self._episode_t0 = now

    return SeededEvalCallback


# --------------------------------------------------------------------------- training
@dataclass(frozen=True)
class TrainPlan:
    """A run resolved before anything starts: hyper-parameters, budget and seeds."""

    hp: dict[str, Any]  # resolved hyper-parameters (load_hyperparams)
    steps: int  # env steps over all workers
    worker_seeds: list[int]  # the training workers' first scenario seeds
    eval_seeds: list[int]  # the evaluations' VAL_SEEDS
    config: dict[str, Any]  # the resolved config of run.yaml (what policies read back)

    @property
    def seeds(self) -> dict[str, Any]:
        """The seeds entry of run.yaml (the run seed is set by the caller)."""
        return {"train_workers": self.worker_seeds, "eval": self.eval_seeds}


def plan_run(cfg: TrainConfig) -> TrainPlan:
    """Resolve ``cfg``: the env id is checked (an unknown one fails before any worker
    starts), the recipe loaded and overridden, the budget and the seeds fixed.

    Raises:
        ValueError: see :func:`load_hyperparams`; a bad budget or run seed.
        gymnasium.error.Error: an unknown env id.
    """
    import gymnasium as gym

    import er_env  # noqa: F401  (registers the ids)
    from agents.seeding import train_seeds, val_seeds

    gym.spec(cfg.env_id)
    hp = load_hyperparams(cfg.algo, cfg.env_id, conf=cfg.conf, params=cfg.params)
    steps = cfg.steps if cfg.steps is not None else hp.get("n_timesteps")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ValueError(f"steps={steps!r} must be an integer >= 1 (or n_timesteps in YAML)")
    worker_seeds = train_seeds(cfg.seed, cfg.n_envs)
    eval_seeds = val_seeds(cfg.eval_episodes)
    config = {"algo": cfg.algo, "env_id": cfg.env_id, **hp, "n_timesteps": steps}
    if cfg.max_episode_steps is not None:
        config["max_episode_steps"] = cfg.max_episode_steps
    return TrainPlan(hp, steps, worker_seeds, eval_seeds, config)


def _holds_finished_run(out: Path) -> bool:
    """A final model, or a completed run record (a run that stopped early has neither)."""
    if (out / "model.zip").exists():
        return True
    record = out / "run.yaml"
    if not record.is_file():
        return False
    data = yaml.safe_load(record.read_text())
    return not isinstance(data, dict) or "steps" in data


def _env_fn(cfg: TrainConfig, plan: TrainPlan, seeds: list[int], repeat: bool, name: str):
    return functools.partial(
        make_env, cfg.env_id, plan.hp["env_kwargs"], seeds, repeat=repeat,
        max_episode_steps=cfg.max_episode_steps,
        monitor_file=str(cfg.out / "monitor" / name), action_repeat=plan.hp["action_repeat"],
    )  # fmt: skip


def _eval_env(cfg: TrainConfig, plan: TrainPlan):
    """The evaluation env, in this process (first: a bad env kwarg fails here, with its
    message)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    try:
        return DummyVecEnv([_env_fn(cfg, plan, plan.eval_seeds, True, "eval")])
    except TypeError as exc:
        raise ValueError(f"{cfg.env_id} with env_kwargs {plan.hp['env_kwargs']}: {exc}") from exc


def _train_envs(cfg: TrainConfig, plan: TrainPlan):
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [_env_fn(cfg, plan, [s], False, f"train_{i}") for i, s in enumerate(plan.worker_seeds)]
    return SubprocVecEnv(fns) if cfg.n_envs > 1 else DummyVecEnv(fns)


def _model(cfg: TrainConfig, plan: TrainPlan, vec_env: Any, eval_env: Any):
    """The algorithm on the training envs; the CNN pads azimuth circularly when the env's
    field of regard spans 360 deg."""
    from agents.policies import ALGOS

    field = getattr(eval_env.envs[0].unwrapped, "cfg", None)
    circular_az = field is not None and (
        field.field.az_deg[1] - field.field.az_deg[0] >= 360.0 - 1e-9
    )
    policy, kwargs = model_kwargs(plan.hp, circular_az=circular_az, env=eval_env.envs[0])
    return ALGOS[cfg.algo](
        policy, vec_env, seed=cfg.seed, device=cfg.device,
        tensorboard_log=str(cfg.out / "tb"), verbose=cfg.verbose, **kwargs,
    )  # fmt: skip


def _callbacks(cfg: TrainConfig, plan: TrainPlan, eval_env: Any) -> tuple[Any, Any]:
    """(the seeded evaluation callback, the checkpoint callback)."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    def calls(n_steps: int) -> int:  # env steps over all workers -> callback calls
        return max(n_steps // cfg.n_envs, 1)

    eval_cb = _eval_callback_class()(
        eval_env,
        n_eval_episodes=cfg.eval_episodes,
        eval_freq=calls(min(cfg.eval_freq, plan.steps)),
        log_path=str(cfg.out),
        best_model_save_path=str(cfg.out),
        deterministic=True,
        verbose=cfg.verbose,
    )
    ckpt_cb = CheckpointCallback(
        save_freq=calls(cfg.checkpoint_freq),
        save_path=str(cfg.out / "checkpoints"),
        name_prefix=cfg.algo,
    )
    return eval_cb, ckpt_cb


def _pretrain(cfg: TrainConfig, plan: TrainPlan, model: Any, vec_env: Any) -> dict | None:
    """Behaviour cloning of the recipe's ``pretrain`` entry (none: None); saves
    ``cloned.zip``."""
    if plan.hp.get("pretrain") is None:
        return None
    from agents.imitation import pretrain

    bc = pretrain(model, vec_env, cfg.env_id, plan.hp["env_kwargs"], plan.hp["pretrain"], cfg.seed)
    print(
        f"pretrained on {bc['transitions']} {bc['expert']} transitions: action "
        f"agreement {bc['action_agreement']:.3f}",
        flush=True,
    )
    model.save(cfg.out / "cloned.zip")
    return bc


def _learn(cfg: TrainConfig, plan: TrainPlan, model: Any, callbacks: list) -> float:
    """``model.learn`` over the budget; its wall time [s]."""
    t_learn = time.perf_counter()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Training and eval env are not of the same type")
        model.learn(
            total_timesteps=plan.steps,
            callback=callbacks,
            progress_bar=cfg.progress,
            tb_log_name=cfg.algo,
        )
    return time.perf_counter() - t_learn


def _results(
    cfg: TrainConfig, plan: TrainPlan, model: Any, eval_cb: Any, learn_s: float, wall_s: float
) -> dict[str, Any]:
    """The entries a finished run adds to run.yaml."""
    import torch

    done = int(model.num_timesteps)
    best = float(eval_cb.best_mean_reward)
    train_s = max(learn_s - eval_cb.eval_s, 1e-9)
    return {
        "steps": {"requested": plan.steps, "done": done, "n_envs": cfg.n_envs},
        "evaluations": {
            "episodes": cfg.eval_episodes,
            "count": len(eval_cb.evaluations_timesteps),
            "best_mean_reward": best if math.isfinite(best) else None,
        },
        "wall_time_s": round(wall_s, 3),
        "learn_s": round(learn_s, 3),
        "eval_s": round(eval_cb.eval_s, 3),
        "steps_per_s": round(done / learn_s, 2),
        "steps_per_s_excl_eval": round(done / train_s, 2),
        "torch_threads": torch.get_num_threads(),
    }


def evaluation_plan(cfg: TrainConfig, steps: int) -> str:
    """The line ``train`` prints before it starts: how much evaluation the budget holds
    (the evaluations of a short run can take longer than its training)."""
    every = min(cfg.eval_freq, steps)
    count = max(steps // every, 1)
    return (
        f"evaluations: about {count} of {cfg.eval_episodes} full episodes each (VAL_SEEDS), "
        f"every {every} env steps of the {steps}; --eval-episodes and --eval-freq set them"
    )


def train(cfg: TrainConfig, command: Sequence[str] = ()) -> dict[str, Any]:
    """Run one training (see the module docstring for what ``cfg.out`` receives).

    Args:
        cfg: the run.
        command: the command line that ran it, for run.yaml (empty: this process's).

    Returns:
        The run record, as written to ``run.yaml``.

    Raises:
        ValueError: a bad recipe, override, budget, seed or env kwarg.
        FileNotFoundError: the recipe is absent.
        FileExistsError: ``cfg.out`` holds a finished run and ``cfg.overwrite`` is False.
        gymnasium.error.Error: an unknown env id.
    """
    import torch

    from agents.records import write_record

    t_start = time.perf_counter()
    torch.set_num_threads(1)
    run = plan_run(cfg)
    out = cfg.out
    if not cfg.overwrite and _holds_finished_run(out):
        raise FileExistsError(f"{out} already holds a run (overwrite, --overwrite, replaces it)")
    (out / "monitor").mkdir(parents=True, exist_ok=True)
    seeds = {"seed": cfg.seed, **run.seeds}
    write_record(out, command, cfg, config=run.config, seeds=seeds)
    print(evaluation_plan(cfg, run.steps), flush=True)

    eval_env = _eval_env(cfg, run)
    vec_env = _train_envs(cfg, run)
    try:
        model = _model(cfg, run, vec_env, eval_env)
        eval_cb, ckpt_cb = _callbacks(cfg, run, eval_env)
        bc = _pretrain(cfg, run, model, vec_env)
        learn_s = _learn(cfg, run, model, [ckpt_cb, eval_cb])
        model.save(out / "model.zip")
    finally:
        vec_env.close()
        eval_env.close()
    results = _results(cfg, run, model, eval_cb, learn_s, time.perf_counter() - t_start)
    return write_record(out, command, cfg, config=run.config, seeds=seeds, **results, pretrain=bc)


def summary(record: dict[str, Any]) -> str:
    """One line on a finished run (its :func:`train` record): steps, speed, the model."""
    return (
        f"trained {record['steps']['done']} steps in {record['learn_s']:.1f} s: "
        f"{record['steps_per_s']:.1f} steps/s ({record['steps_per_s_excl_eval']:.1f} without "
        f"the evaluations); model in {Path(record['args']['out']) / 'model.zip'}"
    )
