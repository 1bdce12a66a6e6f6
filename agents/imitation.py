"""Behaviour cloning from a baseline before RL: the ``pretrain`` entry of an agent's YAML.

```yaml
EventRadar/Scan-v0:
  pretrain: {expert: greedy, steps: 6000, epochs: 8, batch_size: 256, learning_rate: 1.0e-3}
```

With ``dagger_rounds: N`` the cloned policy then plays ``dagger_steps`` more windows per
round while the expert, fed the same observations, labels them (DAgger: the learner's own
states get the expert's answer), and the policy is refitted on the aggregate.

The expert (any baseline spec of :mod:`agents.baselines`, e.g. ``greedy``; never the
oracle, which reads ground truth the learner cannot see) plays the training envs for
``steps`` env steps (all workers together), one expert per worker, each built on a local env
of the same id (the geometry) and reset with its worker's episodes. The learner's policy
is then fitted by minibatch Adam to maximise the log-likelihood of the expert's actions
and, for actor-critic policies, to regress its value on the discounted returns of the
demonstrations (``vf_coef`` weights that term; the tails of unfinished episodes bootstrap
with 0). RL then starts from this policy instead of from a random one: with the env's
sparse detection reward, PPO from scratch first learns to stop slewing (see
``tests/agents/test_train_eval.py::test_short_ppo_beats_random``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

DEFAULTS: dict[str, Any] = {
    "expert": "greedy",
    "steps": 4000,
    "epochs": 8,
    "batch_size": 256,
    "learning_rate": 1.0e-3,
    "vf_coef": 0.5,
    "dagger_rounds": 0,
    "dagger_steps": 2000,
}
"""Keys (and defaults) of the ``pretrain`` mapping."""


@dataclass
class Demonstrations:
    obs: dict[str, np.ndarray] | np.ndarray  # (T, ...) per key
    actions: np.ndarray  # (T, ...) as the env takes them
    returns: np.ndarray  # (T,) discounted returns-to-go
    episodes: int  # finished episodes
    reward: float  # mean return of the finished episodes (nan if none)


def check_config(cfg: dict[str, Any], where: str) -> dict[str, Any]:
    """``cfg`` over :data:`DEFAULTS`, validated (``where`` names it in errors)."""
    from agents.policies import parse_spec

    if not isinstance(cfg, dict):
        raise ValueError(f"{where}: must be a mapping, got {cfg!r}")
    unknown = sorted(set(cfg) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"{where}.{unknown[0]}: unknown key (valid: {', '.join(DEFAULTS)})")
    out = {**DEFAULTS, **cfg}
    spec = parse_spec(str(out["expert"]))
    if spec.learned or spec.name == "oracle":
        raise ValueError(f"{where}.expert: {out['expert']!r} must be a baseline other than oracle")
    for key in ("dagger_rounds",):
        if not isinstance(out[key], int) or out[key] < 0:
            raise ValueError(f"{where}.{key}: {out[key]!r} must be an integer >= 0")
    for key in ("steps", "epochs", "batch_size", "dagger_steps"):
        if not isinstance(out[key], int) or out[key] < 1:
            raise ValueError(f"{where}.{key}: {out[key]!r} must be an integer >= 1")
    for key in ("learning_rate", "vf_coef"):
        if not isinstance(out[key], int | float) or out[key] < 0:
            raise ValueError(f"{where}.{key}: {out[key]!r} must be a number >= 0")
    return out


def _take(obs: Any, i: int) -> Any:
    if isinstance(obs, dict):
        return {k: v[i] for k, v in obs.items()}
    return obs[i]


def collect(
    vec_env: Any,
    env_id: str,
    env_kwargs: dict[str, Any],
    expert: str,
    steps: int,
    gamma: float,
    learner: Any = None,
) -> Demonstrations:
    """``steps`` transitions labelled by ``expert`` on every env of ``vec_env`` (an SB3
    VecEnv). The expert plays; with ``learner`` (an SB3 model) the learner plays
    (deterministically) and the expert, fed the same observations, only labels them: a
    DAgger round."""
    import gymnasium as gym

    from agents.policies import load_policy
    from er_core.pipeline import progress_iter

    n = vec_env.num_envs
    local = gym.make(env_id, **env_kwargs)  # geometry only: the experts read obs
    experts = [load_policy(expert, local, seed=i) for i in range(n)]
    obs = vec_env.reset()
    rows = -(-steps // n)
    keep_obs: list[Any] = []
    acts, rews, dones = [], [], []
    finished: list[float] = []
    running = np.zeros(n)
    for _ in progress_iter(range(rows), rows, unit="step", desc=f"expert {expert}", tty_only=True):
        a = np.stack([np.asarray(e.predict(_take(obs, i))[0]) for i, e in enumerate(experts)])
        keep_obs.append(obs)
        play = a if learner is None else learner.predict(obs, deterministic=True)[0]
        nxt, r, d, _ = vec_env.step(play)
        acts.append(a)
        rews.append(np.asarray(r, np.float64))
        dones.append(np.asarray(d, bool))
        running += r
        for i in np.flatnonzero(d):
            experts[i].reset()
            finished.append(float(running[i]))
            running[i] = 0.0
        obs = nxt
    local.close()
    R, D = np.stack(rews), np.stack(dones)  # (rows, n)
    ret = np.zeros_like(R)
    acc = np.zeros(n)
    for t in range(rows - 1, -1, -1):
        acc = R[t] + gamma * acc * (~D[t])
        ret[t] = acc
    order = [(t, i) for i in range(n) for t in range(rows)][: max(steps, 1)]
    ts, idx = np.array([t for t, _ in order]), np.array([i for _, i in order])
    if isinstance(keep_obs[0], dict):
        stacked = {k: np.stack([o[k] for o in keep_obs]) for k in keep_obs[0]}
        obs_out: Any = {k: v[ts, idx] for k, v in stacked.items()}
    else:
        obs_out = np.stack(keep_obs)[ts, idx]
    return Demonstrations(
        obs_out,
        np.stack(acts)[ts, idx],
        ret[ts, idx],
        len(finished),
        float(np.mean(finished)) if finished else float("nan"),
    )


def clone(model: Any, demo: Demonstrations, cfg: dict[str, Any], seed: int) -> dict[str, Any]:
    """Fit ``model.policy`` to the demonstrations (see the module docstring)."""
    import torch

    policy = model.policy
    policy.set_training_mode(True)
    opt = torch.optim.Adam(policy.parameters(), lr=float(cfg["learning_rate"]))
    g = np.random.default_rng(seed)
    t_n = demo.actions.shape[0]
    obs_t, _ = policy.obs_to_tensor(demo.obs)
    act_t = torch.as_tensor(demo.actions, device=policy.device)
    ret_t = torch.as_tensor(demo.returns, dtype=torch.float32, device=policy.device)
    if not hasattr(policy, "evaluate_actions"):  # e.g. DQN: no action distribution to fit
        raise ValueError("pretrain needs an actor-critic policy (ppo, a2c)")
    history = []
    for _ in range(int(cfg["epochs"])):
        perm = g.permutation(t_n)
        nll_sum, n_sum = 0.0, 0
        for s in range(0, t_n, int(cfg["batch_size"])):
            b = torch.as_tensor(perm[s : s + int(cfg["batch_size"])], device=policy.device)
            ob = {k: v[b] for k, v in obs_t.items()} if isinstance(obs_t, dict) else obs_t[b]
            values, logp, _ = policy.evaluate_actions(ob, act_t[b])
            v_loss = torch.nn.functional.mse_loss(values.flatten(), ret_t[b])
            loss = -logp.mean() + float(cfg["vf_coef"]) * v_loss
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
            opt.step()
            nll_sum += float(-logp.detach().sum())
            n_sum += int(b.numel())
        history.append(nll_sum / max(n_sum, 1))
    policy.set_training_mode(False)
    pred = []
    with torch.no_grad():
        for s in range(0, t_n, 512):
            b = slice(s, s + 512)
            ob = {k: v[b] for k, v in obs_t.items()} if isinstance(obs_t, dict) else obs_t[b]
            dist = policy.get_distribution(ob)  # what SB3's predict samples from
            pred.append(dist.get_actions(deterministic=True).cpu().numpy())
    pred_a = np.concatenate(pred).reshape(demo.actions.shape)
    agree = float(np.mean(np.all((pred_a == demo.actions).reshape(t_n, -1), axis=1)))
    return {"nll_per_epoch": [round(v, 4) for v in history], "action_agreement": agree}


def pretrain(
    model: Any,
    vec_env: Any,
    env_id: str,
    env_kwargs: dict[str, Any],
    cfg: dict[str, Any],
    seed: int,
) -> dict[str, Any]:
    """Collect the expert's demonstrations and clone them into ``model``; the record for
    ``run.yaml``."""
    t0 = time.perf_counter()
    gamma = float(getattr(model, "gamma", 0.99))
    expert = str(cfg["expert"])
    demo = collect(vec_env, env_id, env_kwargs, expert, int(cfg["steps"]), gamma)
    t1 = time.perf_counter()
    fit = clone(model, demo, cfg, seed)
    rounds = []
    for k in range(int(cfg["dagger_rounds"])):
        new = collect(vec_env, env_id, env_kwargs, expert, int(cfg["dagger_steps"]), gamma,
                      learner=model)  # fmt: skip
        demo = _concat(demo, new)
        step = clone(model, demo, cfg, seed + 1 + k)
        rounds.append(
            {
                "learner_episodes": new.episodes,
                "learner_mean_return": None if np.isnan(new.reward) else round(new.reward, 4),
                "transitions": int(demo.actions.shape[0]),
                "action_agreement": step["action_agreement"],
            }
        )
    return {
        **cfg,
        "transitions": int(demo.actions.shape[0]),
        "expert_episodes": demo.episodes,
        "expert_mean_return": None if np.isnan(demo.reward) else round(demo.reward, 4),
        "collect_s": round(t1 - t0, 2),
        "fit_s": round(time.perf_counter() - t1, 2),
        **fit,
        "dagger": rounds,
    }


def _concat(a: Demonstrations, b: Demonstrations) -> Demonstrations:
    """The aggregate data set of a DAgger round (the first set's episode statistics kept)."""
    if isinstance(a.obs, dict):
        obs: Any = {k: np.concatenate([a.obs[k], b.obs[k]]) for k in a.obs}
    else:
        obs = np.concatenate([a.obs, b.obs])
    return Demonstrations(
        obs,
        np.concatenate([a.actions, b.actions]),
        np.concatenate([a.returns, b.returns]),
        a.episodes,
        a.reward,
    )
