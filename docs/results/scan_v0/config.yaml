env_id: EventRadar/Scan-v0
max_steps: null
seeds:
- 1000000000
- 1000000001
- 1000000002
- 1000000003
- 1000000004
- 1000000005
- 1000000006
- 1000000007
- 1000000008
- 1000000009
policies:
- spec: random
  label: random
  env_kwargs: {}
  auxiliary: false
- spec: raster
  label: raster
  env_kwargs: {}
  auxiliary: false
- spec: sector_raster
  label: sector_raster
  env_kwargs: {}
  auxiliary: false
- spec: greedy
  label: greedy
  env_kwargs: {}
  auxiliary: false
- spec: greedy:dwell_steps=1,patience=1,max_dwell=4,cooldown_steps=9,still_rate_deg_s=2.0,repeat=6
  label: greedy:dwell_steps=1,patience=1,max_dwell=4,cooldown_steps=9,still_rate_deg_s=2.0,repeat=6
  env_kwargs: {}
  auxiliary: false
- spec: greedy:dwell_steps=1,patience=1,max_dwell=4,cooldown_steps=9,still_rate_deg_s=2.0,max_stay=3,repeat=6
  label: greedy:dwell_steps=1,patience=1,max_dwell=4,cooldown_steps=9,still_rate_deg_s=2.0,max_stay=3,repeat=6
  env_kwargs: {}
  auxiliary: false
- spec: oracle
  label: oracle
  env_kwargs: {}
  auxiliary: false
- spec: pretrained
  label: pretrained
  env_kwargs: {}
  auxiliary: false
score: episode return, per seed (R - R_random) / (R_oracle - R_random)
bootstrap:
  reps: 2000
  seed: 0
  ci: 0.95
deterministic: true
