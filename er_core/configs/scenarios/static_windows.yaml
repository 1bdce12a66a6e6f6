# The paper's range-balanced static benchmark: hovering drones at 700-1500 m, raster scan
# with long dwells (the "static" flight-state stratum).
inherit: default
name: static_windows
description: "raster with 400 ms dwells; five hovering drones, range-balanced 700-1500 m"
scan:
  pattern: raster
  az_range_deg: [-16.0, 16.0]
  el_deg: [1.5]
  step_deg: 8.0
  dwell_ms: 400.0
targets:
  - {model: m30t, state: hover, az_deg: -16.0, range_m: 700.0, alt_m: 40.0, speed_m_s: 0.0, direction: 1.0, rotor_rev_s: 0.0, spin_deg_s: 0.0, contrast: -0.5, appear_s: 0.0}
  - {model: mavic3, state: hover, az_deg: -8.0, range_m: 900.0, alt_m: 50.0, speed_m_s: 0.0, direction: 1.0, rotor_rev_s: 0.0, spin_deg_s: 0.0, contrast: -0.5, appear_s: 0.0}
  - {model: m30t, state: hover, az_deg: 0.5, range_m: 1100.0, alt_m: 55.0, speed_m_s: 0.0, direction: 1.0, rotor_rev_s: 0.0, spin_deg_s: 0.0, contrast: -0.5, appear_s: 0.0}
  - {model: mavic3, state: hover, az_deg: 8.0, range_m: 1300.0, alt_m: 60.0, speed_m_s: 0.0, direction: 1.0, rotor_rev_s: 0.0, spin_deg_s: 0.0, contrast: -0.5, appear_s: 0.0}
  - {model: m30t, state: hover, az_deg: 16.0, range_m: 1500.0, alt_m: 70.0, speed_m_s: 0.0, direction: 1.0, rotor_rev_s: 0.0, spin_deg_s: 0.0, contrast: -0.5, appear_s: 0.0}
