# EventRadar detector defaults. Units are in the key names (_us, _deg, _px, ...).
# Every key is required; an unknown or missing key fails with its dotted path.

sage:
  max_rotation_err_px: 0.5      # fast-path pose error bound (one rotation per sub-window) [px]
  grid:
    cell_deg: 0.03              # fine equal-area memory cell side [deg] (3.2 px at 30 mm)
    field_az_deg: [-45.0, 45.0] # field of regard, azimuth [deg]
    field_el_deg: [-3.0, 15.0]  # field of regard, elevation [deg]
    coarse_deg: 0.25            # coverage / polar readout cell [deg]
  persistence:
    bin_us: 10000               # short time bin [us]
    n_bins: 32                  # bins in the recent scan window (<= 32) [bins]
    background_ratio: 0.5       # persistence ratio at which a swept cell is background [0..1]
    min_observed_bins: 3        # observed-while-moving bins before the ratio is trusted [bins]
    moving_rate_deg_s: 1.0      # camera rate above which static edges fire [deg/s]
    count_tau_s: 5.0            # decay of the per-cell event count [s]
    readout_tau_s: 1.0          # decay of the polar readout's event channels [s]
  proposal:
    box_px: 5                   # density box filter side [px]
    min_box_events: 6           # events a box needs to seed support [events]
    noise_sigma: 6.0            # seed threshold above the mean box count [sqrt units]
    min_support: 24             # events a candidate needs to form a time signal [events]
    max_extent_px: 40           # larger supports are extended structure [px]
    max_candidates: 32          # kept per window, ranked by support
    max_canvas_px: 4096         # cap on the motion-compensated image side [px]
    protect_hold_us: 400000     # a candidate's cells stay out of the background this long [us]
  hot_pixels:
    min_events: 8               # events per window for a pixel to count as a spike [events]
    ratio: 6.0                  # ... and this many times its neighbours' mean
    alpha: 0.1                  # EMA weight per moving window
    threshold: 0.5              # EMA above which a pixel is hot
    min_motion_px: 8.0          # image motion per window needed to learn from it [px]
