"""Ground-truth label rows: the dtype of ``labels.csv`` (one row per object per window).

The first nine columns are the public contract of ``API.md``
(``t_us,track_id,x0,y0,x1,y1,class,range_m,freq_hz``); the rest are extras the synthetic
world writes. Boxes follow ``er_core.camera``'s pixel convention (integer = pixel centre)
with ``x1``/``y1`` exclusive; an object out of view has ``visible = 0`` and an empty box.
"""

from __future__ import annotations

import numpy as np

LABEL_FIELDS: tuple[tuple[str, str], ...] = (
    ("t_us", "<i8"),  # window midpoint [us]
    ("track_id", "<i4"),
    ("x0", "<i4"),  # [px], inclusive
    ("y0", "<i4"),
    ("x1", "<i4"),  # [px], exclusive
    ("y1", "<i4"),
    ("class", "<U12"),  # drone | bird | kite | aircraft | insect
    ("range_m", "<f8"),
    ("freq_hz", "<f8"),  # fundamental of the periodic train (blade pass for drones), 0 = none
    ("visible", "u1"),  # 1 = centre on the sensor
    ("az_rad", "<f8"),  # world bearing of the object's centre
    ("el_rad", "<f8"),
    ("rotor_hz", "<f8"),  # mean rotor speed [rev/s], 0 = not a rotorcraft
    ("state", "<U12"),  # flight state: hover | approach | translate | spin | flap | ...
    ("model", "<U12"),  # airframe / kind
    ("n_events", "<i8"),  # events the object generated in the window (before dead time)
    ("window_us", "<i8"),  # window length [us]
)
LABELS_DTYPE = np.dtype(list(LABEL_FIELDS))
REQUIRED_LABEL_COLUMNS = ("t_us", "track_id", "x0", "y0", "x1", "y1", "class")
OPTIONAL_LABEL_COLUMNS = ("range_m", "freq_hz")


def empty_labels() -> np.ndarray:
    return np.zeros(0, LABELS_DTYPE)
