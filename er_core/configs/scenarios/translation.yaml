# Translation stratum: drones crossing and approaching at 5 / 10 / 15 m/s.
inherit: default
name: translation
description: "raster with 400 ms dwells; drones translating across (5, 15 m/s) and approaching (10 m/s)"
# verification needs the camera still: under the default 60 deg/s sweep a drone's ROI holds
# 2,000-6,000 body-edge events against ~150 propeller events per window (no visible comb)
scan: {pattern: raster, az_range_deg: [-16.0, 16.0], el_deg: [1.5], step_deg: 8.0, dwell_ms: 400.0}
targets:
  - {model: m30t, state: translate, az_deg: -6.0, range_m: 900.0, alt_m: 50.0, speed_m_s: 5.0, direction: 1.0, rotor_rev_s: 0.0, spin_deg_s: 0.0, contrast: -0.5, appear_s: 0.0}
  - {model: mavic3, state: translate, az_deg: 6.0, range_m: 800.0, alt_m: 40.0, speed_m_s: 15.0, direction: -1.0, rotor_rev_s: 0.0, spin_deg_s: 0.0, contrast: -0.5, appear_s: 0.0}
  - {model: m30t, state: approach, az_deg: 0.0, range_m: 1400.0, alt_m: 80.0, speed_m_s: 10.0, direction: 1.0, rotor_rev_s: 0.0, spin_deg_s: 0.0, contrast: -0.5, appear_s: 0.0}
