# DQN hyper-parameters for `eventradar train --algo dqn` (the default discrete_grid action
# is Discrete(24), which DQN needs); layout and extra keys as in ppo.yaml.
#
# Memory: one Dict observation is ~45 kB (the (7, 20, 94) float32 grid), and the replay
# buffer keeps obs and next_obs, so buffer_size 10000 takes ~0.9 GB.
default:
  policy: MultiInputPolicy
  features: cnn
  n_timesteps: 200000       # [env steps]
  buffer_size: 10000        # [transitions] (~0.9 GB, see above)
  learning_starts: 1000     # [env steps] before the first update
  batch_size: 32
  learning_rate: 1.0e-4
  gamma: 0.99               # per 100 ms window
  train_freq: 4             # [env steps per env] between updates
  gradient_steps: 1
  target_update_interval: 1000  # [env steps]
  exploration_fraction: 0.2     # of n_timesteps
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: relu
