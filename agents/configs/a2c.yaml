# A2C hyper-parameters for `eventradar train --algo a2c`; layout and extra keys as in
# ppo.yaml (per env id over `default`, plain YAML, floats with a dot).
default:
  policy: MultiInputPolicy
  features: cnn
  n_timesteps: 200000       # [env steps]
  n_steps: 16               # rollout length per env [steps]
  learning_rate: 7.0e-4
  gamma: 0.99               # per 100 ms window
  gae_lambda: 1.0
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
