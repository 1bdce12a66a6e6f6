# EventRadar/Scan-v0 (er_env.config.EnvConfig). Every key is required here; the other
# tasks `inherit: scan` and override a few keys. Units are in the key names.
name: scan
description: "two intruders approaching a site with three protected sectors, by day"
window_us: 100000              # one step = one decision window [us]
max_episode_steps: 1200        # TimeLimit of the registered id (120 s) [steps]

field:                         # field of regard = the polar memory's extent
  az_deg: [-47.0, 47.0]        # [deg] (8 FOV tiles of 11.8 deg)
  el_deg: [-2.0, 18.0]         # [deg] (3 FOV tiles of 6.7 deg)
  cell_deg: 1.0                # observation / readout cell [deg]

task:
  watch_range_m: 1500.0        # in a sector and nearer than this: watched, latency runs [m]
  perimeter_m: 500.0           # crossing it undetected is a breach [m]
  match_deg: 0.5               # a confirmed track this close to a drone detects it [deg]
  unsectored_priority: 0.25    # priority of a drone outside every sector [-]
  sectors:
    - {name: runway, az_deg: [-10.0, 10.0], el_deg: [0.0, 15.0], priority: 1.0}
    - {name: west, az_deg: [-45.0, -10.0], el_deg: [0.0, 15.0], priority: 0.5}
    - {name: east, az_deg: [10.0, 45.0], el_deg: [0.0, 15.0], priority: 0.5}
  intruders:
    count: 2                   # per episode [-]
    models: [m30t, mavic3]
    az_deg: [-40.0, 40.0]      # spawn bearing [deg]
    range_m: [1800.0, 2300.0]  # spawn range, beyond detection range [m]
    alt_m: [40.0, 150.0]       # above the camera [m]
    speed_m_s: [15.0, 25.0]    # straight at the site [m/s]

backend:
  type: synthetic              # synthetic | replay | gimbal (er_env.backends.BACKENDS)
  scenario: scan_site          # configs/scenarios/<name>.yaml
  binning: 0                   # 0 = the scenario's camera; 4 = 320x180 (-Fast ids)
  options: {}                  # backend keyword arguments (replay: recording, mode, ...)

detector:
  pipeline: default            # er_core/configs/pipeline/<name>.yaml (or a path)
  weights: chg_lista_v1.npz    # CHG-LISTA weights v1 (v2's operating point confirms 4/12 drones, see docs/env.md)
  overrides:                   # keys of the pipeline file, by dotted path
    # per-window acceptance (the verifier's single-window 1 % FPR point is 3.62); a track
    # is confirmed by 3 of 5 windows inside a 0.15 deg gate whose fundamentals agree to
    # pipeline.tracker.freq_tol (0.03), which keeps false tracks rare at 1.2 (docs/env.md)
    pipeline.threshold: 1.2
    # v0's operating point was measured on per-window confidences (no evidence pooling)
    pipeline.integration.windows: 1
    # v0's scenes have uniform edge timing (no pixel-crossing lines): no veto, as measured
    pipeline.crossing_veto_bins: 0.0
    pipeline.polarity_veto: 1.0
    # v0's memory: the ring of fired bits advances per time bin (the detector's default
    # now advances it per observed bin, which absorbs compact static clutter)
    sage.persistence.ring: time

action:
  type: discrete_grid          # discrete_grid | continuous | sector
  mode: absolute               # continuous: absolute | relative
  max_step_deg: 12.0           # continuous relative: largest step per axis [deg]
  dwell_steps: 3               # sector: windows per tile of the built-in sweep

observation:
  type: dict                   # dict | flat
  top_k: 8                     # candidate table rows
  since_cap_s: 30.0            # time-since-observed saturates here [s]
  rate_scale: 2000.0           # event rates r -> r / (r + scale) [events/s/cell]
  confidence_tau_s: 2.0        # decay of the candidate-confidence channel [s]
  max_freq_hz: 800.0           # frequency normalisation [Hz]
  max_age_s: 10.0              # track age and dwell-channel normalisation [s]

reward:
  type: weighted
  first_detection: 1.0         # x priority x exp(-latency / latency_tau_s)
  latency_tau_s: 30.0          # [s] (confirming takes ~0.5 km of approach, 20-40 s: with
                               # 10 s every realistic detection was worth < 0.05)
  false_track: 0.2             # per false confirmed track
  breach: 1.0                  # x priority, per breach
  slew: 0.0001                 # per degree of commanded slew [1/deg] (a raster slews
                               # ~2 deg per window: 0.001 outweighed every detection)
