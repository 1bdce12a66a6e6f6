# The hard env task's site: night, two birds, a kite and insect fly-bys; no scripted target.
inherit: scan_site
name: scan_site_hard
description: "default site at night with birds, a kite and insects; intruders from the env"
lighting: night
distractors:
  - {kind: bird, az_deg: -8.0, el_deg: 1.5, range_m: 200.0, speed_m_s: 11.0, size_m: 0.5, freq_hz: 10.0, contrast: -0.5}
  - {kind: bird, az_deg: 20.0, el_deg: 4.0, range_m: 500.0, speed_m_s: -7.0, size_m: 1.2, freq_hz: 4.0, contrast: -0.5}
  - {kind: kite, az_deg: -25.0, el_deg: 6.0, range_m: 150.0, speed_m_s: 0.5, size_m: 1.0, freq_hz: 3.0, contrast: -0.4}
insects:
  rate_hz: 0.5
