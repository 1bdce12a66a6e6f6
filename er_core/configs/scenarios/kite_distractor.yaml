# A fluttering kite and a bird near the hovering drone; an airliner far behind.
inherit: default
name: kite_distractor
description: "raster with 400 ms dwells; hovering M30T at 1 km, a kite at 250 m, a bird at 300 m, an aircraft at 12 km"
# verification needs the camera still: under the default 60 deg/s sweep a drone's ROI holds
# 2,000-6,000 body-edge events against ~150 propeller events per window (no visible comb)
scan: {pattern: raster, az_range_deg: [-16.0, 16.0], el_deg: [1.5], step_deg: 8.0, dwell_ms: 400.0}
distractors:
  - {kind: kite, az_deg: 4.0, el_deg: 3.0, range_m: 250.0, speed_m_s: 0.0, size_m: 1.5, freq_hz: 12.0, contrast: -0.6}
  - {kind: bird, az_deg: -3.0, el_deg: 2.0, range_m: 300.0, speed_m_s: 9.0, size_m: 0.7, freq_hz: 8.0, contrast: -0.5}
  - {kind: aircraft, az_deg: -10.0, el_deg: 3.5, range_m: 12000.0, speed_m_s: -180.0, size_m: 40.0, freq_hz: 0.0, contrast: -0.3}
insects:
  rate_hz: 0.5
