"""Policies by name: baselines, the shipped PPO model and trained SB3 models, plus the
small CNN feature extractor for the polar memory grid.

A *policy spec* is one of

* a baseline name from :data:`agents.baselines.BASELINES` (``raster``, ``sector_raster``,
  ``greedy``, ``random``, ``oracle``), optionally with keyword arguments after a colon:
  ``raster:dwell_steps=8`` or ``greedy:dwell_steps=4,patience=3`` (values are read as
  YAML scalars: ints, floats, booleans; never evaluated as Python);
* ``pretrained``: the PPO model shipped in ``agents/pretrained/ppo_scan.zip``;
* ``ALGO:PATH`` with ALGO in :data:`ALGOS`: an SB3 model file, e.g.
  ``ppo:runs/x/model.zip`` (what ``eventradar train`` writes);
* either learned form with ``stochastic=true`` after a comma (``pretrained:stochastic=true``,
  ``ppo:runs/x/model.zip,stochastic=true``): actions sampled from the policy's
  distribution instead of its mode, from the policy's own generator seeded by the scenario
  seed at every episode start (reproducible; RL Zoo's ``--stochastic``). A cloned policy whose
  distribution over tiles is flat-ish can have a degenerate mode (always the current tile)
  while its samples play like the expert.

Every loaded policy has SB3's ``predict(obs, state=None, episode_start=None,
deterministic=True)`` and a ``reset()`` called at the start of each episode. A model's env
keyword arguments (``env_kwargs`` of the config in the ``run.yaml`` that ``train`` wrote
beside it, e.g. ``action: continuous`` for SAC) are returned by :func:`policy_env_kwargs`,
so evaluation builds the env the model was trained on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from gymnasium import spaces
from stable_baselines3 import A2C, DQN, PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

ALGOS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "a2c": A2C, "dqn": DQN, "sac": SAC}
"""SB3 algorithms by the name used in specs, ``--algo`` and ``agents/configs/<name>.yaml``."""

PRETRAINED_PATH = Path(__file__).resolve().parent / "pretrained" / "ppo_scan.zip"
"""The PPO model that the ``pretrained`` spec loads."""

BASELINE_NAMES = ("random", "raster", "sector_raster", "greedy", "oracle")
"""The baseline names (kept here so errors can list them without importing the baselines)."""


def _baselines() -> dict[str, Any]:
    from agents.baselines import BASELINES  # lazily: the env stack is imported only on use

    return BASELINES


# --------------------------------------------------------------------------- specs
@dataclass(frozen=True)
class PolicySpec:
    """A parsed policy spec: ``kind`` is ``baseline``, ``pretrained`` or ``sb3``."""

    text: str
    kind: str
    name: str  # baseline name, or the algorithm
    path: Path | None = None  # sb3 / pretrained: the model file
    kwargs: tuple[tuple[str, Any], ...] = ()  # baseline / learned keyword arguments

    @property
    def learned(self) -> bool:
        return self.kind != "baseline"


def _scalar(text: str) -> Any:
    """A keyword value: int, float (``1e-3`` included), bool/null/list by YAML, else str."""
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    value = yaml.safe_load(text)
    return text if isinstance(value, dict) else value


def _valid_specs() -> str:
    return (
        f"{', '.join(BASELINE_NAMES)} (baselines, optionally NAME:key=value,...), "
        f"pretrained, or ALGO:PATH with ALGO in {', '.join(ALGOS)}"
    )


def parse_spec(spec: str) -> PolicySpec:
    """Parse a policy spec (see the module docstring).

    Raises:
        ValueError: an unknown name or algorithm, or a malformed keyword argument.
    """
    text = spec.strip()
    head, sep, rest = text.partition(":")
    head = head.strip()
    if head.lower() in ALGOS:
        head = head.lower()
    if head == "pretrained":
        kwargs = _learned_kwargs(spec, _kwargs(spec, rest) if sep else ())
        return PolicySpec(text, "pretrained", "ppo", PRETRAINED_PATH, kwargs)
    if head in ALGOS:
        path, _, extra = rest.partition(",")
        if not path.strip():
            raise ValueError(f"policy {spec!r}: {head}:PATH needs a model file path")
        kwargs = _learned_kwargs(spec, _kwargs(spec, extra) if extra else ())
        return PolicySpec(text, "sb3", head, Path(path.strip()).expanduser(), kwargs)
    if head in BASELINE_NAMES:
        return PolicySpec(text, "baseline", head, None, _kwargs(spec, rest) if sep else ())
    raise ValueError(f"unknown policy {spec!r} (valid: {_valid_specs()})")


def _kwargs(spec: str, text: str) -> tuple[tuple[str, Any], ...]:
    out = []
    for item in text.split(","):
        key, eq, value = item.partition("=")
        if not eq or not key.strip().isidentifier():
            raise ValueError(f"policy {spec!r}: {item!r} is not key=value")
        out.append((key.strip(), _scalar(value.strip())))
    return tuple(out)


def _learned_kwargs(spec: str, kwargs: tuple[tuple[str, Any], ...]) -> tuple:
    for key, value in kwargs:
        if key != "stochastic" or not isinstance(value, bool):
            raise ValueError(f"policy {spec!r}: learned policies take only stochastic=true|false")
    return kwargs


def split_policies(text: str) -> list[str]:
    """Split a ``--policies`` list at commas, keeping a baseline's ``key=value,...``
    together: ``"raster:dwell_steps=8,overlap=0.2,greedy"`` -> 2 specs."""
    out: list[str] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        if out and "=" in part and ":" not in part:
            out[-1] += "," + part
        else:
            out.append(part)
    if not out:
        raise ValueError(f"policies={text!r} names no policy")
    return out


def policy_label(spec: str) -> str:
    """Short row label of a spec: the baseline spec itself, ``pretrained``, or for a model
    file ``ALGO:RUN`` (``ppo:runs/x/model.zip`` -> ``ppo:x``; ``.../best_model.zip`` ->
    ``ppo:x/best_model``). A run folder named after its algorithm says nothing, so its
    parent is kept: ``ppo:runs/ppo/model.zip`` -> ``ppo:runs/ppo``."""
    p = parse_spec(spec)
    if p.kind != "sb3":
        return p.text
    assert p.path is not None
    folder = p.path.parent
    run = folder.name or "."
    if run == p.name and folder.parent.name:
        run = f"{folder.parent.name}/{run}"
    label = f"{p.name}:{run}" if p.path.stem == "model" else f"{p.name}:{run}/{p.path.stem}"
    return label + ",stochastic" if dict(p.kwargs).get("stochastic") else label


def model_file(p: PolicySpec) -> Path:
    """The model file of a learned spec (``.zip`` may be left off).

    Raises:
        FileNotFoundError: it is absent (for ``pretrained``: the shipped one).
    """
    assert p.path is not None
    path = p.path
    if not path.exists() and path.suffix != ".zip" and path.with_suffix(".zip").exists():
        path = path.with_suffix(".zip")
    if not path.is_file():
        what = "the shipped pretrained model" if p.kind == "pretrained" else "model file"
        raise FileNotFoundError(f"policy {p.text!r}: {what} {path} not found")
    return path


def run_config(p: PolicySpec) -> dict[str, Any]:
    """The resolved training config of a learned spec: the ``config`` of the ``run.yaml``
    that ``train`` wrote in the run directory holding the model file (beside it, or above a
    ``checkpoints/`` file), else that directory's ``config.yaml`` (runs written before
    run.yaml held the config), the ``config`` of ``ppo_scan.yaml`` for the shipped one;
    ``{}`` without any."""
    path = model_file(p)
    if p.kind == "pretrained":
        side = path.with_suffix(".yaml")
        data = yaml.safe_load(side.read_text()) if side.is_file() else None
        data, where = (data or {}).get("config") or {}, f"{side}: config"
    else:  # a run's model / best_model, or one of its checkpoints/
        run = path.parent.parent if path.parent.name == "checkpoints" else path.parent
        data, where = _run_dir_config(run)
    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a mapping, got {data!r}")
    return data


def _run_dir_config(run: Path) -> tuple[Any, str]:
    """(the training config of the run directory ``run``, where it was read)."""
    record = run / "run.yaml"
    if record.is_file():
        data = yaml.safe_load(record.read_text())
        if isinstance(data, dict) and "config" in data:
            return data["config"], f"{record}: config"
    cfg = run / "config.yaml"
    return (yaml.safe_load(cfg.read_text()) if cfg.is_file() else None) or {}, str(cfg)


def policy_env_kwargs(spec: str) -> dict[str, Any]:
    """Env keyword arguments a spec's model was trained with (``env_kwargs`` of its run
    config, see :func:`run_config`), ``{}`` for baselines or without that file."""
    p = parse_spec(spec)
    if not p.learned:
        return {}
    kwargs = run_config(p).get("env_kwargs") or {}
    if not isinstance(kwargs, dict):
        raise ValueError(f"policy {spec!r}: env_kwargs must be a mapping, got {kwargs!r}")
    return dict(kwargs)


def trained_env_id(spec: str) -> str | None:
    """The env id a learned spec's model was trained on (its run config's ``env_id``);
    None for baselines or without a record."""
    p = parse_spec(spec)
    if not p.learned:
        return None
    env_id = run_config(p).get("env_id")
    return str(env_id) if env_id else None


def env_mismatch(spec: str, env_id: str) -> str | None:
    """A warning when ``spec``'s model was trained on another env id than ``env_id`` (a
    ``-Fast`` tier's model on a full-fidelity id, or the reverse, said so); else None."""
    trained = trained_env_id(spec)
    if trained is None or trained == env_id:
        return None
    text = f"policy {spec!r} was trained on {trained} and is evaluated on {env_id}"
    if ("-Fast" in trained) != ("-Fast" in env_id):
        tier = "the -Fast tier" if "-Fast" in trained else "the full-fidelity tier"
        text += f": a model of {tier} on another tier (its observations differ)"
    return text


# --------------------------------------------------------------------------- loading
class SB3Policy:
    """An SB3 model behind the policy interface (the models here are feed-forward).
    ``stochastic``: sample actions whatever ``deterministic`` asks, from the policy's own
    generator (seeded by :meth:`seed_episode`): SB3 samples from torch's global one, so each
    call runs inside ``torch.random.fork_rng`` seeded from it, and the caller's torch state
    is left as it was."""

    def __init__(self, model: BaseAlgorithm, path: Path, stochastic: bool = False) -> None:
        self.model, self.path, self.stochastic = model, path, stochastic
        self._rng = np.random.default_rng(0)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if not self.stochastic:
            return self.model.predict(
                observation, state=state, episode_start=episode_start, deterministic=deterministic
            )
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(int(self._rng.integers(2**63)))
            return self.model.predict(
                observation, state=state, episode_start=episode_start, deterministic=False
            )

    def reset(self) -> None:
        pass

    def seed_episode(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)

    def __repr__(self) -> str:
        how = ", stochastic" if self.stochastic else ""
        return f"SB3Policy({type(self.model).__name__}, {str(self.path)!r}{how})"


class HeldPolicy:
    """Any policy deciding every ``repeat``-th window and holding that action in between:
    the per-window form of :class:`er_env.wrappers.ActionRepeat`. A model trained behind
    that wrapper (``action_repeat`` in its run config), or a baseline spec with
    ``repeat=k``, plays the plain env this way and sees exactly the observations it would
    see behind the wrapper. :meth:`reset` (episode start) makes the next call a decision.
    """

    def __init__(self, policy: Any, repeat: int) -> None:
        self.policy, self.repeat = policy, check_repeat(repeat, f"{policy!r}: action_repeat")
        self._held: tuple[Any, Any] | None = None
        self._left = 0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        if self._held is None or self._left == 0:
            self._held = self.policy.predict(
                observation, state=state, episode_start=episode_start, deterministic=deterministic
            )
            self._left = self.repeat
        self._left -= 1
        return self._held

    def reset(self) -> None:
        self._held, self._left = None, 0
        if hasattr(self.policy, "reset"):
            self.policy.reset()

    def seed_episode(self, seed: int) -> None:
        if hasattr(self.policy, "seed_episode"):
            self.policy.seed_episode(seed)

    def __getattr__(self, name: str) -> Any:  # the inner policy's attributes (model, path)
        if name == "policy":
            raise AttributeError(name)
        return getattr(self.policy, name)

    def __repr__(self) -> str:
        return f"HeldPolicy({self.policy!r}, repeat={self.repeat})"


def check_repeat(value: Any, where: str) -> int:
    """``value`` as an action repeat (an integer >= 1), else a ValueError whose message
    starts with ``where``."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{where} {value!r} must be an integer >= 1")
    return value


def _check_spaces(model: BaseAlgorithm, env: Any, spec: str) -> None:
    for name in ("observation_space", "action_space"):
        want, have = getattr(model, name), getattr(env, name)
        if want != have:
            raise ValueError(
                f"policy {spec!r} was trained with {name} {want}, the env has {have} "
                "(build the env with the model's env_kwargs: agents.policies.policy_env_kwargs)"
            )


def load_policy(spec: str, env: Any, seed: int = 0) -> Any:
    """The policy of a spec, for ``env`` (a single gymnasium env).

    Args:
        spec: see the module docstring.
        env: the env the policy acts in (baselines read its geometry).
        seed: the baseline's own seed (only ``random`` draws from it); SB3 models are
            evaluated deterministically and ignore it.

    Raises:
        ValueError: an unknown spec, bad keyword arguments, or a model whose spaces differ
            from the env's.
        FileNotFoundError: the model file (for ``pretrained``: the shipped one) is absent.
    """
    p = parse_spec(spec)
    if p.kind == "baseline":
        cls = _baselines()[p.name]
        kwargs = dict(p.kwargs)
        repeat = check_repeat(kwargs.pop("repeat", 1), f"policy {spec!r}: action_repeat")
        try:
            policy = cls(env, seed=seed, **kwargs)
        except TypeError as exc:
            raise ValueError(f"policy {spec!r}: {exc}") from exc
    else:
        path = model_file(p)
        model = ALGOS[p.name].load(path, device="cpu")
        _check_spaces(model, env, spec)
        policy = SB3Policy(model, path, stochastic=dict(p.kwargs).get("stochastic", False))
        repeat = check_repeat(
            run_config(p).get("action_repeat", 1), f"policy {spec!r}: action_repeat"
        )
    return HeldPolicy(policy, repeat) if repeat > 1 else policy


def export_for_inference(algo: str, src: str | Path, dst: str | Path) -> Path:
    """A copy of a trained SB3 model for shipping: the optimizer's running moments are
    dropped (a fresh optimizer of the same kind and step size is saved in their place, so
    ``ALGO.load`` and fine-tuning work; fine-tuning restarts Adam's moments) and the archive
    is deflate-compressed. The policy's weights are unchanged, so are its actions."""
    import tempfile
    import zipfile

    model = ALGOS[algo].load(src, device="cpu")
    opt = model.policy.optimizer
    model.policy.optimizer = type(opt)(model.policy.parameters(), **opt.defaults)
    dst = Path(dst)
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "model.zip"
        model.save(raw)
        with (
            zipfile.ZipFile(raw) as zin,
            zipfile.ZipFile(dst, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zout,
        ):
            for item in zin.infolist():
                zout.writestr(item.filename, zin.read(item.filename))
    return dst


# --------------------------------------------------------------------------- CNN
class GridConv(nn.Module):
    """3x3 conv, stride 2, over a (B, C, n_el, n_az) grid: zero padding in elevation,
    circular (``circular_az``) or zero padding in azimuth."""

    def __init__(self, c_in: int, c_out: int, *, circular_az: bool) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, 3, stride=2)
        self.az_mode = "circular" if circular_az else "constant"

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = nn.functional.pad(x, (1, 1, 0, 0), mode=self.az_mode)
        return self.conv(nn.functional.pad(x, (0, 0, 1, 1)))


class PolarGridExtractor(BaseFeaturesExtractor):
    """Features of the Dict observation: two strided 3x3 convs + a linear layer over the
    polar memory grid (``grid_key``), the other keys flattened, all concatenated.

    Args:
        observation_space: the env's ``Dict`` space; ``grid_key`` must be a (C, n_el, n_az)
            ``Box``.
        channels: output channels of the two convs.
        grid_dim: size of the grid's feature vector.
        circular_az: pad azimuth circularly; right only when the grid spans 360 deg of
            azimuth (``agents.train`` sets it from the env's field of regard).
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        *,
        grid_key: str = "memory",
        channels: tuple[int, int] = (16, 32),
        grid_dim: int = 128,
        circular_az: bool = False,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict) or grid_key not in (
            observation_space.spaces
        ):
            raise ValueError(
                f"features: cnn needs a Dict observation with a {grid_key!r} key "
                f"(observation: dict), got {type(observation_space).__name__}"
            )
        grid = observation_space[grid_key]
        if len(grid.shape) != 3:
            raise ValueError(f"observation[{grid_key!r}] shape {grid.shape} is not (C, H, W)")
        others = [k for k in observation_space.spaces if k != grid_key]
        flat = sum(math.prod(observation_space[k].shape) for k in others)
        super().__init__(observation_space, features_dim=grid_dim + flat)
        c1, c2 = channels
        self.grid_key, self.others = grid_key, others
        self.cnn = nn.Sequential(
            GridConv(grid.shape[0], c1, circular_az=circular_az),
            nn.ReLU(),
            GridConv(c1, c2, circular_az=circular_az),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n = self.cnn(torch.zeros(1, *grid.shape)).shape[1]
        self.linear = nn.Sequential(nn.Linear(n, grid_dim), nn.ReLU())

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        parts = [self.linear(self.cnn(observations[self.grid_key]))]
        parts += [torch.flatten(observations[k], start_dim=1) for k in self.others]
        return torch.cat(parts, dim=1)


ACTIVATIONS: dict[str, type[nn.Module]] = {
    "relu": nn.ReLU,
    "tanh": nn.Tanh,
    "elu": nn.ELU,
    "leaky_relu": nn.LeakyReLU,
}
"""``policy_kwargs.activation_fn`` values allowed in ``agents/configs/*.yaml``."""

__all__ = [
    "ACTIVATIONS",
    "ALGOS",
    "BASELINE_NAMES",
    "PRETRAINED_PATH",
    "GridConv",
    "PolarGridExtractor",
    "PolicySpec",
    "SB3Policy",
    "env_mismatch",
    "load_policy",
    "model_file",
    "parse_spec",
    "policy_env_kwargs",
    "policy_label",
    "run_config",
    "split_policies",
    "trained_env_id",
]
