# Twelve drones drawn per episode (all models and states), plus birds and insects.
inherit: default
name: many_targets
description: "sweep; 12 random drones 500-2500 m, two birds, insects"
targets: []
random_targets:
  count: 12
distractors:
  - {kind: bird, az_deg: -8.0, el_deg: 1.5, range_m: 200.0, speed_m_s: 11.0, size_m: 0.5, freq_hz: 10.0, contrast: -0.5}
  - {kind: bird, az_deg: 9.0, el_deg: 4.0, range_m: 500.0, speed_m_s: -7.0, size_m: 1.2, freq_hz: 4.0, contrast: -0.5}
insects:
  rate_hz: 1.0
