what: the policy that `eventradar evaluate --policies pretrained` and `eventradar demo` load
trained_by: eventradar train --algo ppo --env EventRadar/Scan-v0 --seed 0 --n-envs 2 --eval-freq
  512 --eval-episodes 3 --checkpoint-freq 512 --no-progress --out runs/ppo_tiles6c
exported_by: python -c "from agents.policies import export_for_inference as e; e('ppo', 'runs/ppo_tiles6c/model.zip',
  'agents/pretrained/ppo_scan.zip')"
note: 'the export drops Adam''s moments and deflates the archive; the policy weights are the trained
  ones, bit for bit. The run: behaviour cloning of greedy@6 with max_stay=3 (3,000 decisions),
  then one PPO rollout of 512 decisions, which left the deterministic actions as cloned on the
  3 validation episodes of its evaluation'
config:
  algo: ppo
  env_id: EventRadar/Scan-v0
  policy: MultiInputPolicy
  features: tiles
  n_timesteps: 512
  n_steps: 256
  batch_size: 128
  n_epochs: 5
  learning_rate: 3.0e-05
  gamma: 0.95
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.001
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    net_arch:
    - 64
    - 64
    activation_fn: tanh
  action_repeat: 6
  pretrain:
    expert: greedy:dwell_steps=1,patience=1,max_dwell=4,cooldown_steps=9,still_rate_deg_s=2.0,max_stay=3
    steps: 3000
    epochs: 20
    batch_size: 128
    learning_rate: 0.001
    vf_coef: 0.5
    dagger_rounds: 0
    dagger_steps: 2000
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
  cpu: Intel(R) Xeon(R) Processor
  platform: Linux-6.18.44-fc-v1607-x86_64-with-glibc2.36
  algo: ppo
  env_id: EventRadar/Scan-v0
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
    requested: 512
    done: 512
    n_envs: 2
  evaluations:
    episodes: 3
    count: 1
    best_mean_reward: -0.36562399999999995
  wall_time_s: 1984.556
  learn_s: 513.182
  eval_s: 216.25
  steps_per_s: 1.0
  steps_per_s_excl_eval: 1.72
  torch_threads: 1
  pretrain:
    expert: greedy:dwell_steps=1,patience=1,max_dwell=4,cooldown_steps=9,still_rate_deg_s=2.0,max_stay=3
    steps: 3000
    epochs: 20
    batch_size: 128
    learning_rate: 0.001
    vf_coef: 0.5
    dagger_rounds: 0
    dagger_steps: 2000
    transitions: 3000
    expert_episodes: 25
    expert_mean_return: 0.087
    collect_s: 1459.05
    fit_s: 6.38
    nll_per_epoch:
    - 3.1388
    - 2.9943
    - 2.7186
    - 2.355
    - 2.0553
    - 1.8384
    - 1.6975
    - 1.6002
    - 1.521
    - 1.4487
    - 1.3833
    - 1.3274
    - 1.2726
    - 1.2202
    - 1.1663
    - 1.1308
    - 1.0907
    - 1.0543
    - 1.0237
    - 0.9941
    action_agreement: 0.721
    dagger: []
sha256: 2f307484ef19d4e31ef898eb9a58524950064782e4aa41d1a7d95f1835e60627  # of ppo_scan.zip
reproduce:
  status: frozen
  command: eventradar train --algo ppo --env EventRadar/Scan-v0 --seed 0 --n-envs 2 --eval-freq
    512 --eval-episodes 3 --checkpoint-freq 512 --no-progress --out runs/ppo_tiles6c
  reason: 'not retrained since it was shipped (33 min on 2 cores, then export_for_inference):
    the Scan-v0 results in docs/benchmark.md are measured with these bytes, and they are kept
    as shipped. It was trained on an Intel Xeon; these machines are AMD EPYC, on which the
    verifier v1 it plays with no longer retrains bit for bit (er_core/chg/weights/chg_lista_v1.json,
    reproduce), so a retrained policy is not expected to match this digest either.'
