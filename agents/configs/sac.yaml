# SAC hyper-parameters for `eventradar train --algo sac`; layout and extra keys as in
# ppo.yaml. SAC needs a Box action, so every entry makes the env with
# `env_kwargs: {action: continuous}` (Box(-1, 1, (2,)): absolute yaw/pitch over the
# pointing range); `eventradar evaluate` reads env_kwargs back from the run's run.yaml.
#
# Memory: as for DQN, buffer_size 10000 Dict transitions take ~0.9 GB.
default:
  policy: MultiInputPolicy
  features: cnn
  env_kwargs:
    action: continuous
  n_timesteps: 200000       # [env steps]
  buffer_size: 10000        # [transitions] (~0.9 GB)
  learning_starts: 1000     # [env steps] before the first update
  batch_size: 64
  learning_rate: 3.0e-4
  gamma: 0.99               # per 100 ms window
  tau: 0.005
  train_freq: 1             # [env steps per env] between updates
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: relu
