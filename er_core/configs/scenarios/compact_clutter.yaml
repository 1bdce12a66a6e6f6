# Compact static clutter under a short-sweep raster (issue 19): 40 deg/s sweeps of 100 ms
# between 300 ms dwells, 4 deg steps, over a horizon with ~300 (of 1,200 over the site) point-like static features
# (distant lights, pole and tree tops: 1-2 px, varied contrast, along the horizon and on
# the structure) and a hovering drone that appears at 8 s, after the background has been
# swept several times. The lens gives a 6 deg field of view at 1280x720, as in the case
# measured from outside.
inherit: default
name: compact_clutter
description: "short-sweep raster over 300 compact static features; a hovering drone appears at 8 s"
camera:
  focal_mm: 59.4               # 6.0 deg HFOV at 1280 x 4.86 um
scene:
  n_points: 1200               # ~300 of them within the scanned span
  point_size_deg: [0.005, 0.01] # 1-2 px at 59.4 mm [deg]
scan:
  pattern: raster
  az_range_deg: [-8.0, 8.0]
  el_deg: [1.0]
  step_deg: 4.0
  dwell_ms: 300.0
  slew_rate_deg_s: 40.0
targets:
  - {model: m30t, state: hover, az_deg: 1.0, range_m: 1100.0, alt_m: 45.0, speed_m_s: 0.0, direction: 1.0, rotor_rev_s: 0.0, spin_deg_s: 0.0, contrast: -0.5, appear_s: 8.0}
