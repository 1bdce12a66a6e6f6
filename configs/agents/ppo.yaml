# PPO hyper-parameters for `eventradar train --algo ppo` (agents.train), RL Zoo style:
# top-level keys are env ids; `default` applies to every id and an id's entry overrides it
# key by key (a nested mapping such as policy_kwargs is replaced whole). Values are plain
# YAML (numbers, strings, lists, mappings): nothing is evaluated as Python. Write floats
# with a dot (3.0e-4): YAML 1.1 reads 3e-4 as a string, which train rejects.
#
# Keys: the keyword arguments of stable_baselines3.PPO, plus
#   policy          MultiInputPolicy (Dict observation) | MlpPolicy (observation: flat)
#   features        cnn (agents.policies.PolarGridExtractor on the memory grid) | flatten
#                   (SB3's CombinedExtractor: every key flattened into the MLP)
#   features_kwargs keyword arguments of PolarGridExtractor (channels, grid_dim)
#   env_kwargs      keyword arguments of gym.make(env_id, ...), e.g. {action: continuous}
#   n_timesteps     default of --steps [env steps]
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

# The leaderboard task: behaviour cloning from the greedy heuristic first (agents.imitation),
# then a short PPO phase at a small step size (docs/benchmark.md: the resulting policy stares
# at one tile; a 1e-4, 40k-step run stopped at ~9k steps looked the same in its returns).
EventRadar/Scan-v0:
  n_timesteps: 4096
  n_steps: 512
  batch_size: 128
  learning_rate: 3.0e-5
  ent_coef: 0.001
  pretrain: {expert: greedy, steps: 6000, epochs: 10, batch_size: 128, learning_rate: 1.0e-3}
