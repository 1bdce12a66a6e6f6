# PPO hyper-parameters for `eventradar train --algo ppo` (agents.train), RL Zoo style:
# top-level keys are env ids; `default` applies to every id and an id's entry overrides it
# key by key (a nested mapping such as policy_kwargs is replaced whole). Values are plain
# YAML (numbers, strings, lists, mappings): nothing is evaluated as Python. Write floats
# with a dot (3.0e-4): YAML 1.1 reads 3e-4 as a string, which train rejects.
#
# Keys: the keyword arguments of stable_baselines3.PPO, plus
#   policy          MultiInputPolicy (Dict observation) | MlpPolicy (observation: flat)
#   features        cnn (agents.policies.PolarGridExtractor on the memory grid) | flatten
#                   (SB3's CombinedExtractor: every key flattened into the MLP) | tiles
#                   (agents.tile_policy.TilePolicy: one shared scorer per action tile,
#                   discrete_grid only; policy_kwargs.net_arch is then the critic's)
#   features_kwargs keyword arguments of PolarGridExtractor (channels, grid_dim) or of
#                   TileScoreExtractor (hidden)
#   env_kwargs      keyword arguments of gym.make(env_id, ...), e.g. {action: continuous}
#   n_timesteps     default of --steps [agent steps: decisions]
#   action_repeat   windows per decision (er_env.wrappers.ActionRepeat; evaluation holds
#                   the model's action as long, agents.policies.HeldPolicy); default 1
default:
  policy: MultiInputPolicy
  features: cnn
  n_timesteps: 200000       # [env steps]
  n_steps: 256              # rollout length per env [steps]; a rollout = n_steps x n_envs
  batch_size: 64            # minibatch [transitions]
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99               # per 100 ms window: a horizon of ~10 s
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]      # actor and critic MLP on the features
    activation_fn: tanh     # relu | tanh | elu | leaky_relu

EventRadar/ScanEasy-Fast-v0:
  n_steps: 128
EventRadar/Scan-Fast-v0:
  n_steps: 128
EventRadar/ScanHard-Fast-v0:
  n_steps: 128

# The leaderboard task: one decision per 600 ms (action_repeat 6, what the raster dwells per
# tile), the tile-scoring policy, behaviour cloning from the greedy heuristic at those
# decision points, then a gentle PPO (small step, few epochs, tight clip: PPO at 1e-4 and
# 10 epochs undid the clone in the previous recipe, docs/benchmark.md).
# The expert counts in decisions: one per tile, a candidate rejected when missing at one
# decision, at most 4 decisions on one, a rejected bearing ignored for 9, a window that
# ended at rest is trusted (still_rate_deg_s), and at most 3 decisions in a row on one tile
# (max_stay: without it the expert can chase a still camera's clutter candidates for good;
# the memory's dwell channel makes that cap observable to the learner). Per-window cloning
# (an earlier version) learnt "stay on the current tile": 5 of 6 of greedy's per-window
# actions repeat the last one (docs/benchmark.md).
EventRadar/Scan-v0:
  features: tiles
  action_repeat: 6
  n_timesteps: 512          # [decisions] = 3,072 windows: one rollout
  n_steps: 256              # per env [decisions]: 2 x 256 a rollout
  batch_size: 128
  gamma: 0.95               # per 600 ms decision: a horizon of ~12 s
  learning_rate: 3.0e-5
  n_epochs: 5
  clip_range: 0.1
  ent_coef: 0.001
  pretrain:
    expert: "greedy:dwell_steps=1,patience=1,max_dwell=4,cooldown_steps=9,still_rate_deg_s=2.0,max_stay=3"
    steps: 3000             # [decisions] over both workers (no DAgger: in states of
                            # the learner's the expert can chase clutter on one tile for
                            # good, and DAgger taught the clone to do that)
    epochs: 20
    batch_size: 128
    learning_rate: 1.0e-3
