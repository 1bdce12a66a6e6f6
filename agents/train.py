"""Train an SB3 agent on a scan-scheduling env: ``eventradar train``.

```
eventradar train --algo ppo|a2c|dqn|sac --env EventRadar/ScanEasy-Fast-v0 --steps 200000 \\
    --seed 0 --out runs/ppo_easy [--n-envs 2] [--eval-freq 10000] [--eval-episodes 5] \\
    [--params n_steps=64 policy_kwargs.net_arch=[32,32]] [--conf my_ppo.yaml]
```

Hyper-parameters come from ``configs/agents/<algo>.yaml`` (RL Zoo layout: per env id over
a ``default`` entry; see the comments in ``ppo.yaml``), then ``--params`` overrides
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
``config.yaml``              the resolved hyper-parameters, env id and env kwargs
``args.yaml``                the parsed arguments
``command.txt``              the exact command line, shell-quoted
``run.yaml``                 versions, seeds, wall time and steps/s (written at the end)
===========================  ==============================================================

Design notes. Workers are ``SubprocVecEnv`` processes (``DummyVecEnv`` for one env), each
built by the module-level :func:`make_env`, which sets ``torch.set_num_threads(1)`` first:
on two cores, torch's default intra-op threads in every process oversubscribe the CPU (PPO
~10x slower, measured in shared/research/rl_env_anchors.md). Scenario seeds are owned by
:class:`agents.seeding.ScenarioSeeds` (training worker i of ``--seed S`` gets
``S * 1000 + i``; evaluations replay the first ``--eval-episodes`` VAL_SEEDS). The
evaluation env runs in this process. ``--eval-freq`` and ``--checkpoint-freq`` count env
steps over all workers (SB3 counts calls per env; the conversion divides by ``--n-envs``);
with ``--steps`` below ``--eval-freq`` the one evaluation runs at the end, so
``best_model.zip`` always exists. ``steps/s`` is measured over ``model.learn`` (rollouts,
updates and evaluations); ``steps_per_s_excl_eval`` leaves the evaluations out. Calling
:func:`main` from a script needs the ``if __name__ == "__main__":`` guard: SubprocVecEnv
starts its workers with ``forkserver``, which re-imports the main module.
"""

from __future__ import annotations

import argparse
import copy
import functools
import inspect
import math
import platform
import shlex
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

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


# --------------------------------------------------------------------------- hyper-parameters
def _merge_dotted(hp: dict[str, Any], key: str, value: Any) -> None:
    node = hp
    *parents, leaf = key.split(".")
    for p in parents:
        child = node.get(p)
        if child is None:
            child = node[p] = {}
        if not isinstance(child, dict):
            raise ValueError(f"--params {key}: {p!r} is not a mapping ({child!r})")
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
        one plays the same scenarios) and times the evaluations."""

        eval_s = 0.0

        def _on_step(self) -> bool:
            if not (self.eval_freq > 0 and self.n_calls % self.eval_freq == 0):
                return super()._on_step()
            self.eval_env.env_method("rewind")
            t0 = time.perf_counter()
            try:
                return super()._on_step()
            finally:
                self.eval_s += time.perf_counter() - t0

    return SeededEvalCallback


# --------------------------------------------------------------------------- run record
def _versions() -> dict[str, str]:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    import er_core

    return {
        "eventradar": er_core.__version__,
        "python": platform.python_version(),
        "torch": str(torch.__version__),
        "stable_baselines3": str(stable_baselines3.__version__),
        "gymnasium": str(gymnasium.__version__),
        "numpy": str(numpy.__version__),
    }


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def write_run_files(out: Path, prog: str, argv: Sequence[str], args: argparse.Namespace,
                    config: dict[str, Any]) -> None:  # fmt: skip
    """``config.yaml``, ``args.yaml`` and ``command.txt`` of a command run (train, evaluate)."""
    out.mkdir(parents=True, exist_ok=True)
    plain = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    (out / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    (out / "args.yaml").write_text(yaml.safe_dump(plain, sort_keys=False))
    (out / "command.txt").write_text(shlex.join([*prog.split(), *argv]) + "\n")


def write_run_record(out: Path, record: dict[str, Any]) -> None:
    """``run.yaml``: versions, machine, then ``record``."""
    full = {"versions": _versions(), "cpu": _cpu_model(), "platform": platform.platform()}
    full.update(record)
    (out / "run.yaml").write_text(yaml.safe_dump(full, sort_keys=False))


# --------------------------------------------------------------------------- training
def train(args: argparse.Namespace, argv: Sequence[str]) -> dict[str, Any]:
    """Run one training as parsed by :func:`build_parser`; returns the run record."""
    import gymnasium as gym
    import torch
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import er_env  # noqa: F401
    from agents.policies import ALGOS
    from agents.seeding import train_seeds, val_seeds

    t_start = time.perf_counter()
    torch.set_num_threads(1)
    gym.spec(args.env)  # an unknown id fails here, before any worker starts
    hp = load_hyperparams(args.algo, args.env, conf=args.conf, params=parse_params(args.params))
    steps = args.steps if args.steps is not None else hp.get("n_timesteps")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise ValueError(f"--steps={steps!r} must be an integer >= 1 (or n_timesteps in YAML)")
    for name in ("n_envs", "eval_freq", "eval_episodes", "checkpoint_freq"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')}={getattr(args, name)} must be >= 1")
    if args.max_episode_steps is not None and args.max_episode_steps < 1:
        raise ValueError(f"--max-episode-steps={args.max_episode_steps} must be >= 1")
    worker_seeds = train_seeds(args.seed, args.n_envs)
    eval_seeds = val_seeds(args.eval_episodes)

    out = Path(args.out)
    if not args.overwrite and any((out / f).exists() for f in ("model.zip", "run.yaml")):
        raise FileExistsError(f"{out} already holds a run (pass --overwrite to replace it)")
    (out / "monitor").mkdir(parents=True, exist_ok=True)
    env_kwargs = dict(hp["env_kwargs"])
    config = {"algo": args.algo, "env_id": args.env, **hp, "n_timesteps": steps}
    if args.max_episode_steps is not None:
        config["max_episode_steps"] = args.max_episode_steps
    write_run_files(out, "eventradar train", argv, args, config)

    def env_fn(seeds: list[int], repeat: bool, name: str):
        return functools.partial(
            make_env, args.env, env_kwargs, seeds, repeat=repeat,
            max_episode_steps=args.max_episode_steps,
            monitor_file=str(out / "monitor" / name), action_repeat=hp["action_repeat"],
        )  # fmt: skip

    def calls(n_steps: int) -> int:  # env steps over all workers -> callback calls
        return max(n_steps // args.n_envs, 1)

    # the evaluation env first, in this process: a bad env kwarg fails here with its message
    try:
        eval_env = DummyVecEnv([env_fn(eval_seeds, True, "eval")])
    except TypeError as exc:
        raise ValueError(f"{args.env} with env_kwargs {env_kwargs}: {exc}") from exc
    field = getattr(eval_env.envs[0].unwrapped, "cfg", None)
    circular_az = field is not None and (
        field.field.az_deg[1] - field.field.az_deg[0] >= 360.0 - 1e-9
    )
    fns = [env_fn([s], False, f"train_{i}") for i, s in enumerate(worker_seeds)]
    vec_env = SubprocVecEnv(fns) if args.n_envs > 1 else DummyVecEnv(fns)
    try:
        policy, kwargs = model_kwargs(hp, circular_az=circular_az, env=eval_env.envs[0])
        model = ALGOS[args.algo](
            policy, vec_env, seed=args.seed, device=args.device,
            tensorboard_log=str(out / "tb"), verbose=args.verbose, **kwargs,
        )  # fmt: skip
        eval_cb = _eval_callback_class()(
            eval_env,
            n_eval_episodes=args.eval_episodes,
            eval_freq=calls(min(args.eval_freq, steps)),
            log_path=str(out),
            best_model_save_path=str(out),
            deterministic=True,
            verbose=args.verbose,
        )
        ckpt_cb = CheckpointCallback(
            save_freq=calls(args.checkpoint_freq),
            save_path=str(out / "checkpoints"),
            name_prefix=args.algo,
        )
        bc = None
        if hp.get("pretrain") is not None:
            from agents.imitation import pretrain

            bc = pretrain(model, vec_env, args.env, env_kwargs, hp["pretrain"], args.seed)
            print(
                f"pretrained on {bc['transitions']} {bc['expert']} transitions: action "
                f"agreement {bc['action_agreement']:.3f}",
                flush=True,
            )
            model.save(out / "cloned.zip")
        t_learn = time.perf_counter()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "Training and eval env are not of the same type")
            model.learn(
                total_timesteps=steps,
                callback=[ckpt_cb, eval_cb],
                progress_bar=args.progress,
                tb_log_name=args.algo,
            )
        learn_s = time.perf_counter() - t_learn
        model.save(out / "model.zip")
    finally:
        vec_env.close()
        eval_env.close()

    done = int(model.num_timesteps)
    best = float(eval_cb.best_mean_reward)
    train_s = max(learn_s - eval_cb.eval_s, 1e-9)
    record = {
        "command": shlex.join(["eventradar", "train", *argv]),
        "algo": args.algo,
        "env_id": args.env,
        "seeds": {
            "seed": args.seed,
            "train_workers": worker_seeds,
            "eval": eval_seeds,
        },
        "steps": {"requested": steps, "done": done, "n_envs": args.n_envs},
        "evaluations": {
            "episodes": args.eval_episodes,
            "count": len(eval_cb.evaluations_timesteps),
            "best_mean_reward": best if math.isfinite(best) else None,
        },
        "wall_time_s": round(time.perf_counter() - t_start, 3),
        "learn_s": round(learn_s, 3),
        "eval_s": round(eval_cb.eval_s, 3),
        "steps_per_s": round(done / learn_s, 2),
        "steps_per_s_excl_eval": round(done / train_s, 2),
        "torch_threads": torch.get_num_threads(),
        "pretrain": bc,
    }
    write_run_record(out, record)
    return record


def build_parser() -> argparse.ArgumentParser:
    from agents.policies import ALGOS

    p = argparse.ArgumentParser(
        prog="eventradar train",
        description="Train an SB3 agent on a scan-scheduling env (see agents/train.py).",
    )
    p.add_argument("--algo", required=True, choices=tuple(ALGOS), help="SB3 algorithm")
    p.add_argument("--env", default="EventRadar/Scan-v0", help="env id (default Scan-v0)")
    p.add_argument("--steps", type=int, help="env steps (default: n_timesteps of the YAML)")
    p.add_argument("--seed", type=int, default=0, help="run seed: torch, workers' scenarios")
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--n-envs", type=int, default=2, help="training envs (SubprocVecEnv if > 1)")
    p.add_argument(
        "--eval-freq", type=int, default=10_000, help="env steps between evaluations (all envs)"
    )
    p.add_argument(
        "--eval-episodes", type=int, default=5, help="episodes per evaluation (VAL_SEEDS)"
    )
    p.add_argument(
        "--checkpoint-freq", type=int, default=50_000, help="env steps between checkpoints"
    )
    p.add_argument("--max-episode-steps", type=int, help="TimeLimit override (default: the id's)")
    p.add_argument("--conf", help="hyper-parameter YAML (default configs/agents/<algo>.yaml)")
    p.add_argument(
        "--params", nargs="*", default=[], metavar="KEY=VALUE",
        help="hyper-parameter overrides, YAML values, dotted keys: n_steps=64 "
             "policy_kwargs.net_arch=[32,32]",
    )  # fmt: skip
    p.add_argument("--device", default="cpu", help="torch device (default cpu)")
    p.add_argument("--verbose", type=int, default=0, choices=(0, 1, 2), help="SB3 verbosity")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no bar")
    p.add_argument("--overwrite", action="store_true", help="replace a run already in --out")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``eventradar train``: exit code 0, or 2 with a one-line message for a bad input."""
    import gymnasium as gym

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        rec = train(args, argv)
    except (ValueError, FileNotFoundError, FileExistsError, gym.error.Error) as exc:
        print(f"eventradar train: {exc}", file=sys.stderr)
        return 2
    print(
        f"trained {rec['steps']['done']} steps in {rec['learn_s']:.1f} s: "
        f"{rec['steps_per_s']:.1f} steps/s ({rec['steps_per_s_excl_eval']:.1f} without the "
        f"evaluations); model in {Path(args.out) / 'model.zip'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
