what: the policy that `eventradar evaluate --policies pretrained` and `eventradar
  demo` load
trained_by: eventradar train --algo ppo --env EventRadar/Scan-v0 --seed 0 --n-envs
  2 --eval-freq 4096 --eval-episodes 3 --checkpoint-freq 2048 --out runs/ppo_scan
exported_by: python -c "from agents.policies import export_for_inference as e; e('ppo',
  'runs/ppo_scan/model.zip', 'agents/pretrained/ppo_scan.zip')"
note: the run's --out was a temporary directory (it does not enter the result); the export drops Adam's moments and deflates the archive; the policy weights
  are the trained ones, bit for bit
config:
  algo: ppo
  env_id: EventRadar/Scan-v0
  policy: MultiInputPolicy
  features: cnn
  n_timesteps: 4096
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-05
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.001
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
    - 64
    - 64
    activation_fn: tanh
  pretrain:
    expert: greedy
    steps: 6000
    epochs: 10
    batch_size: 128
    learning_rate: 0.001
    vf_coef: 0.5
  features_kwargs: {}
  env_kwargs: {}
run:
  versions:
    eventradar: 0.1.0
    python: 3.11.7
    torch: 2.13.0+cpu
    stable_baselines3: 2.9.2
    gymnasium: 1.4.0
    numpy: 2.4.6
  seeds:
    seed: 0
    train_workers:
    - 0
    - 1
    eval:
    - 500000000
    - 500000001
    - 500000002
  steps:
    requested: 4096
    done: 4096
    n_envs: 2
  evaluations:
    episodes: 3
    count: 1
    best_mean_reward: -1.501602
  wall_time_s: 1217.304
  learn_s: 563.701
  steps_per_s: 7.27
  pretrain:
    expert: greedy
    steps: 6000
    epochs: 10
    batch_size: 128
    learning_rate: 0.001
    vf_coef: 0.5
    transitions: 6000
    expert_episodes: 6
    expert_mean_return: -0.7415
    collect_s: 631.62
    fit_s: 16.84
    nll_per_epoch:
    - 2.6337
    - 1.8768
    - 1.4542
    - 1.1532
    - 0.974
    - 0.8468
    - 0.7606
    - 0.682
    - 0.6224
    - 0.5807
    action_agreement: 0.8665
