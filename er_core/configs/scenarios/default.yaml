# EventRadar synthetic world: the default scenario (er_core.sim.config.ScenarioConfig).
# Every key is required here; other scenarios `inherit: default` and override a few keys.
# Units are in the key names (_deg, _us, _hz, _m, _px ...); contrasts are log_e units.
name: default
description: "60 deg/s sweep over a site with buildings, trees and masts; one M30T hovering at 1 km"
lighting: day                  # day | dusk | night (presets in er_core.sim.sensor.LIGHTING)
visibility_m: 15000.0          # contrast attenuation exp(-range / visibility) [m]
propeller_gain: 1.0            # x events per blade pass of the propeller model (uncalibrated) [-]
window_us: 100000              # step / ground-truth window [us]
substep_us: 1000               # finest linear sub-step while turning (coarser when linear) [us]
sky_timing: independent        # sky events' times while pitching: independent of the row | sweep (env v0)
edge_timing: crossing          # swept edges' event times: pixel threshold crossings | uniform (env v0)

camera:
  focal_mm: 50.0               # EVK4 HD behind a 50 mm lens: IFOV 0.097 mrad, HFOV 7.12 deg (docs/lens.md)
  binning: 1                   # 1 = 1280x720; 2 = 640x360, same field of view

sensor:
  contrast_on: 0.25            # mean ON threshold [log_e]
  contrast_off: 0.25           # mean OFF threshold [log_e]
  contrast_sigma: 0.03         # per-pixel threshold spread [log_e]
  refractory_us: 100           # pixel dead time [us]
  ba_rate_hz: 0.1              # median background activity per pixel, day [Hz]
  ba_spread_decades: 0.2       # log-normal spread of per-pixel BA rates [decades]
  ba_on_fraction: 0.6          # ON share of BA events [0..1]
  hot_pixel_fraction: 0.0002   # hot pixels, fixed in the image plane [0..1]
  hot_rate_hz: 100.0           # median hot-pixel rate [Hz]
  hot_spread_decades: 0.5      # log-normal spread of hot-pixel rates [decades]
  psf_sigma_px: 0.6            # optical blur sigma [px]
  jitter_us: 30.0              # signal timestamp jitter, day [us]
  rate_limit_ev_s: 0.0         # event-rate controller cap, 0 = off [events/s]
  rate_limit_slice_us: 1000    # controller time slice [us]
  fpn_seed: 7                  # fixed pattern (thresholds, hot pixels) belongs to the sensor

gimbal:
  yaw_limits_deg: [-170.0, 170.0]
  pitch_limits_deg: [-20.0, 60.0]
  max_rate_deg_s: 180.0        # direct-drive 2-axis gimbal [deg/s]
  max_accel_deg_s2: 720.0      # [deg/s^2]
  settle_hz: 25.0              # settling response natural frequency [Hz]
  settle_damping: 0.7          # [-]
  encoder_noise_urad: 15.0     # feedback noise, 1 sigma [urad]
  encoder_bits: 20             # encoder resolution per turn [bits]
  feedback_hz: 1000.0          # pose feedback rate [Hz]
  initial_yaw_deg: -15.0       # [deg]
  initial_pitch_deg: 1.5       # [deg]

scene:
  layout_seed: 3               # the site is fixed: its own seed
  field_az_deg: [-45.0, 45.0]  # [deg]
  horizon_el_deg: -0.3         # mean horizon elevation [deg]
  horizon_relief_deg: 0.25     # terrain undulation [deg]
  horizon_contrast: 0.9        # log(sky / ground) [log_e]
  n_buildings: 18
  building_height_deg: [0.1, 0.8]
  building_width_deg: [0.2, 1.5]
  building_contrast: [0.3, 1.2]
  n_trees: 30
  tree_size_deg: [0.15, 0.6]
  n_masts: 3
  n_clouds: 6
  cloud_contrast: 0.08         # [log_e]
  cloud_blur_px: 6.0           # soft edge sigma [px]
  cloud_drift_deg_s: 0.05      # [deg/s]
  sky_gradient_per_deg: 0.03   # sky log-brightness gradient in elevation [1/deg]
  n_points: 0                  # compact static features: lights, pole and tree tops [-]
  point_size_deg: [0.008, 0.02] # their side (1-2 px at 30 mm) [deg]
  point_contrast: [0.2, 1.0]   # |log contrast|, bright or dark at random [log_e]
  point_el_deg: [-0.2, 1.2]    # above the local horizon [deg]

scan:                          # the scan policy `eventradar simulate` drives the gimbal with
  pattern: sweep               # sweep | raster | stare
  az_range_deg: [-15.0, 15.0]  # [deg]
  el_deg: [1.5]                # raster rows; sweep and stare use the first [deg]
  rate_deg_s: 60.0             # sweep rate [deg/s]
  step_deg: 8.0                # raster step [deg]
  dwell_ms: 300.0              # raster dwell [ms]
  slew_rate_deg_s: 0.0         # raster step rate cap; 0 = the gimbal's max_rate_deg_s [deg/s]

targets:
  - model: m30t                # m30t (0.9 m class) | mavic3 (0.38 m class)
    state: hover               # hover | approach | translate | spin
    az_deg: 2.0                # [deg]
    range_m: 1000.0            # [m]
    alt_m: 45.0                # above the camera [m]
    speed_m_s: 0.0             # [m/s]
    direction: 1.0             # translation sense [-]
    rotor_rev_s: 0.0           # 0 = model default [rev/s]
    spin_deg_s: 90.0           # [deg/s]
    contrast: -0.5             # body against the sky [-]
    appear_s: 0.0              # absent before this time [s]

random_targets:
  count: 0
  range_m: [500.0, 2500.0]
  az_deg: [-20.0, 20.0]
  alt_m: [30.0, 200.0]
  speed_m_s: [3.0, 15.0]
  models: [m30t, mavic3]
  states: [hover, approach, translate, spin]

distractors: []

insects:
  rate_hz: 0.0                 # fly-bys per second
  size_px: [20.0, 80.0]
  speed_px_s: [1500.0, 6000.0]
  contrast: -0.15
  wingbeat_hz: [150.0, 400.0]
