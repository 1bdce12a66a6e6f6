# EventRadar detector defaults: the one place they are set (the dataclasses carry none).
# Units are in the key names (_us, _deg, _px, ...). Every key is required; an unknown or
# missing key fails with its dotted path. `eventradar detect --config F` reads a file of
# this layout; env configs override single keys by dotted path (er_env/configs/scan.yaml).

pipeline:  # the detector around SAGE and CHG-LISTA (er_core.pipeline.PipelineConfig)
  window_us: 100000             # decision window [us]
  max_verified: 32              # candidates verified per window (SAGE ranks by support) [-]
  threshold: null               # accept confidence >= this; null: the verifier's own [-]
  frequency_gate_hz: null       # ablation only: drop detections outside [lo, hi] [Hz]
  proposal: adaptive            # adaptive (SAGE) | frame | tile (the ablation's baselines)
  crossing_veto_bins: 1.0       # reject fundamentals within this many 1/window bins of the scene's pixel-crossing rate (x 1/3, 1/2, 1..8); 0: off [-]
  polarity_veto: 0.5            # reject a detection whose ROI events, pooled over its bearing's windows, are more one-sided than this, |ON - OFF| / (ON + OFF) (drones <= 0.29, drifting clouds >= 0.74 measured); 1: off [-]
  tracker:                      # M-of-N confirmation (er_core.tracker.TrackerConfig)
    confirm_m: 3                # accepted windows needed ...
    confirm_n: 5                # ... among the last N windows of a track
    gate_deg: 0.15              # bearing consistency gate between consecutive hits [deg]
    freq_tol: 0.03              # M hits' fundamentals within this fraction of one another; 0: off [-]
    timeout_us: 1000000         # a track not hit for this long is dropped [us]
    protect_radius_px: 12.0     # protected memory disc around a confirmed track [px]
    protect_hold_us: 2000000    # protection lasts this long past the last hit [us]
  integration:                  # evidence pooled per bearing (er_core.evidence.IntegrationConfig)
    windows: 16                 # spectra pooled per bearing cell; 1: off, the paper's per-window scores [-]
    gate_deg: 0.1               # candidate-to-cell association gate [deg]
    hold_us: 5000000            # a cell not updated this long is forgotten [us]
    null_rois: 4000             # white Poisson ROIs of the null calibration [-]
    null_groups: 20000          # random m-groups per m in the null [-]
    seed: 0                     # seed of the null calibration [-]

sage:
  max_rotation_err_px: 0.75     # fast-path pose error bound (one rotation per sub-window) [px]
  grid:
    cell_deg: 0.03              # fine equal-area memory cell side [deg] (3.2 px at 30 mm)
    field_az_deg: [-180.0, 180.0] # field of regard, azimuth [deg] (memory pages are only
    field_el_deg: [-10.0, 30.0]   # field of regard, elevation [deg]  resident where looked)
    coarse_deg: 0.25            # coverage / polar readout cell [deg]
  persistence:
    bin_us: 10000               # short time bin [us]
    ring: observed              # a cell's ring advances per observed bin | per time bin (time: env v0)
    n_bins: 32                  # bins in a cell's ring (<= 32) [bins]
    background_ratio: 0.5       # persistence ratio at which a swept cell is background [0..1]
    min_observed_bins: 3        # observed-while-moving bins before the ratio is trusted [bins]
    moving_rate_deg_s: 1.0      # camera rate above which static edges fire [deg/s]
    still_rate_deg_s: 0.25      # a bin is still when the camera stayed within this rate's cone ... [deg/s]
    still_settle_us: 50000      # ... over this long (a settling gimbal still fires edges; ring: observed) [us]
    still_ratio: 0.25           # firing in this share of still bins: a source, never background [0..1]
    count_tau_s: 5.0            # decay of the per-cell event count [s]
    readout_tau_s: 1.0          # decay of the polar readout's event channels [s]
  proposal:
    cell_px: 2                  # density raster cell [px]
    box_px: 5                   # density box filter side [px] (rounded up to whole cells)
    min_box_events: 6           # events a box needs to seed support [events]
    noise_sigma: 6.0            # seed threshold above the mean box count [sqrt units]
    min_support: 24             # events a candidate needs to form a time signal [events]
    max_extent_px: 40           # larger supports are extended structure [px]
    bbox_trim: 0.05             # outlier fraction left out of the box on each side [0..0.5)
    max_candidates: 32          # kept per window, ranked by support
    max_canvas_px: 4096         # cap on the motion-compensated image side [px]
    protect_hold_us: 400000     # a candidate's cells stay out of the background this long [us]
  hot_pixels:
    min_events: 8               # events per window for a pixel to count as a spike [events]
    ratio: 6.0                  # ... and this many times its neighbours' mean
    alpha: 0.1                  # EMA weight per moving window
    threshold: 0.5              # EMA above which a pixel is hot
    min_motion_px: 8.0          # image motion per window needed to learn from it [px]

chg:  # CHG-LISTA harmonic verifier (er_core.chg.config.ChgConfig)
  window_us: 100000          # ROI window [us]
  n_bins: 640                # N samples per window (156.25 us bins; Nyquist 3.2 kHz > 3 x 800 Hz / 0.9)
  poly_degree: 1             # q, nuisance polynomial degree projected out [-]
  mad_eps: 1.0e-06           # added to the robust scale [counts]
  min_events: 8              # fewer ROI events -> zero confidence [events]
  f_min_hz: 40.0             # lowest candidate fundamental [Hz]
  f_max_hz: 800.0            # highest candidate fundamental [Hz]
  f_step_hz: 4.0             # grid spacing [Hz] (a 100 ms window resolves ~10 Hz)
  harmonics: [1, 2, 3]       # harmonic set H [-]
  harmonic_weight_power: 1.0 # w_h = h ** -power in the group score [-]
  m_sketch: 400              # M rows of the sparse binary sketch [-]
  sketch_ones_per_column: 1  # non-zeros per column of Phi, balanced rows [-]
  sketch_seed: 0             # seed of Phi [-]
  n_layers: 6                # K unfolded LISTA layers [-]
  group_eps: 1.0e-06         # group-shrinkage epsilon [coefficient units]
  guard_bins: 5              # guard half-width excluded from the reference (20 Hz: the Hann main lobe) [bins]
  reference_bins: 8          # reference bins per side beyond the guard [bins]
  score_eps: 0.5             # local-ratio floor [x white-noise reference level]
  reference: own             # local-ratio reference bins: own (recovered spectrum r) | dense (Hann DFT d, weights v1)
  readout: harmonic          # fundamental read-out: harmonic (v3, two-channel likelihood) | ratios (v1, v2) (er_core/chg/scoring.py)
  harmonic_presence: [0.95, 0.76, 0.61, 0.49, 0.39]  # prior P(line) of harmonics 1..5 of a blade-pass train, 0.95 x 0.8^(h-1) [-]
  mains_width_hz: 0.3        # harmonic: per-window scatter of a site mains line read-out (measured on the 120 Hz lamp recording; measure it at the site) [Hz]
  mains_prior: 0.05           # harmonic: prior of "mains" against "rotor" for a periodic window [-]
  mains_duty_width: 0.06     # harmonic: std of a lamp's ON -> OFF delay around half a period (the 120 Hz lamp recording: 0.48-0.63) [periods]
  octave_ratio: 0.2          # odd-line evidence to report f*/2 instead of f* [-]
  third_ratio: 0.4           # non-multiple-line evidence to report f*/3 instead of f* [-]
  octave_snr: 2.0            # that evidence must also exceed this x the noise level [-]
  octave_line_ratio: 1.3     # and f*/m must be a line of the dense spectrum (local ratio) [-]
  mains_hz: [100.0, 120.0]   # mains flicker fundamentals, labelled non-rotor [Hz]
  mains_tol_hz: 2.0          # ratios: a fundamental this close to mains is mains-locked [Hz]
  mains_gain: 0.0            # ratios: confidence factor of a mains-locked fundamental [-]
  threshold: 2.0             # uncalibrated decision threshold (~p97 of white noise; shipped weights carry calibrated ones) [-]
  train:
    seed: 0                  # training seed [-]
    steps: 300               # optimiser steps [-]
    batch: 96                # synthetic windows per step (+ 2 x batch/8 tones and octave traps) [windows]
    validate_every: 25       # steps between validation scores (best checkpoint kept) [-]
    lr: 0.01                 # Adam learning rate, step sizes and thresholds [-]
    lr_dict: 0.0005          # Adam learning rate, dictionary perturbation B [-]
    negative_fraction: 0.4   # share of hard negatives per batch [-]
    softmax_temperature: 0.25  # tau of the L_freq softmax over log(1 + c) [-]
    false_positive_rate: 0.001 # shipped thresholds: false positives per negative window (v3; v2 0.01, which its mains windows at 240 Hz held near 0.001 on the rest) [-]
    lambda_det: 0.3          # weight of the rotor / non-rotor logistic term [-]
    neutral_harmonics: false # true: 2f, 3f, f/2, f/3 are no L_freq rivals (left to the read-out)
    lambda_data: 0.001       # lambda_d, sketch data-consistency weight [-]
    lambda_sparse: 0.01      # lambda_s, group-sparsity weight [-]
    label_tolerance_bins: 1  # L_freq target half-width around a label [bins]
