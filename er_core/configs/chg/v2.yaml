# CHG-LISTA weights v2 (er_core/chg/weights/chg_lista_v2.npz): v1's learned layers under
# this config (the local ratio against the recovered spectrum's own reference bins, the
# hand-set octave ratios of the fundamental, mains within 2 Hz rejected), thresholds
# recalibrated. It rebuilds the shipped file bit for bit:
#   python -m er_core.chg.train --config er_core/configs/chg/v2.yaml \
#       --layers-from er_core/chg/weights/chg_lista_v1.npz --out runs/chg_lista_v2.npz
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
  readout: ratios            # v2: the hand-set octave ratios below
  harmonic_presence: [0.5]   # unused by the ratios read-out [-]
  mains_width_hz: 1.0        # unused by the ratios read-out [Hz]
  mains_prior: 0.0           # unused by the ratios read-out [-]
  mains_duty_width: 1.0      # unused by the ratios read-out [periods]
  octave_ratio: 0.2          # odd-line evidence to report f*/2 instead of f* [-]
  third_ratio: 0.4           # non-multiple-line evidence to report f*/3 instead of f* [-]
  octave_snr: 2.0            # that evidence must also exceed this x the noise level [-]
  octave_line_ratio: 1.3     # and f*/m must be a line of the dense spectrum (local ratio) [-]
  mains_hz: [100.0, 120.0]   # mains flicker fundamentals, labelled non-rotor [Hz]
  mains_tol_hz: 2.0          # a fundamental this close to mains is mains-locked [Hz]
  mains_gain: 0.0            # confidence factor of a mains-locked fundamental [-]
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
    false_positive_rate: 0.01  # shipped thresholds: false positives per negative window [-]
    lambda_det: 0.3          # weight of the rotor / non-rotor logistic term [-]
    neutral_harmonics: false # true: 2f, 3f, f/2, f/3 are no L_freq rivals (left to the read-out)
    lambda_data: 0.001       # lambda_d, sketch data-consistency weight [-]
    lambda_sparse: 0.01      # lambda_s, group-sparsity weight [-]
    label_tolerance_bins: 1  # L_freq target half-width around a label [bins]
