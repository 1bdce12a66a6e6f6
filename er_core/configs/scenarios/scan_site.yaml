# The site of the scan-scheduling env (er_env): the default site and sensor, no scripted
# target. The env spawns its intruders per episode (configs/env/*.yaml, task.intruders).
inherit: default
name: scan_site
description: "default site by day; targets come from the env's intruder spawner"
targets: []
# the env ids v0 were measured with the sky's event times tied to their row (a comb at
# the sub-step rate on pitching slews, bench/clutter_spectrum.py); kept for their results
sky_timing: sweep
# and with the swept edges' event times uniform over each sub-step (no pixel-crossing line)
edge_timing: uniform  # env v0
# and behind the 30 mm lens (the scenarios' default is 50 mm since issue 19: docs/lens.md)
camera:
  focal_mm: 30.0               # env v0
