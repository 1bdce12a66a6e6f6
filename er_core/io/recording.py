"""Recordings: a directory of events, poses, labels and metadata (format in ``API.md``).

::

    <name>/
      meta.yaml      camera (width, height, K, dist), sensor, units, time origin, source, ...
      events.npy     EVENTS_DTYPE (default) | events.h5 (/events/{t,x,y,p}, needs h5py)
      poses.csv      t_us,yaw_rad,pitch_rad  or  t_us,qx,qy,qz,qw   (camera-to-world)
      labels.csv     t_us,track_id,x0,y0,x1,y1,class[,range_m,freq_hz][,extras...] (optional)

Design notes. A recording is written into a temporary sibling directory and renamed into
place at the end, so a crash never leaves a half-written recording under the final name,
and an existing path is never overwritten. Events stream to disk window by window
(:class:`RecordingWriter`): a 30 s scanning recording can hold 10^8 events, more than one
wants in memory. The ``.npy`` header is written with a fixed 512-byte length so the final
event count can be patched in at the end. Floats in the CSV files are written with
``repr`` (shortest round-trip form), so reading gives back the same bits.
"""

from __future__ import annotations

import ast
import contextlib
import csv
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from er_core.camera import CameraModel
from er_core.events import EVENTS_DTYPE, validate_events
from er_core.io.errors import RecordingError
from er_core.io.formats import H5_HINT, open_events
from er_core.io.labels import LABELS_DTYPE, REQUIRED_LABEL_COLUMNS
from er_core.pose import PoseTrack

POSE_YP_COLUMNS = ("t_us", "yaw_rad", "pitch_rad")
POSE_Q_COLUMNS = ("t_us", "qx", "qy", "qz", "qw")
POSE_YP_DTYPE = np.dtype([("t_us", "<i8"), ("yaw_rad", "<f8"), ("pitch_rad", "<f8")])
POSE_Q_DTYPE = np.dtype([("t_us", "<i8")] + [(c, "<f8") for c in POSE_Q_COLUMNS[1:]])
EVENT_FORMATS = ("npy", "h5")
FORMAT_VERSION = 1
_NPY_HEADER_LEN = 512


@dataclass
class Recording:
    """A recording read back from disk."""

    path: Path
    events: np.ndarray  # (n,) EVENTS_DTYPE, sorted
    poses: PoseTrack  # camera-to-world attitudes
    pose_samples: np.ndarray  # (m,) POSE_YP_DTYPE or POSE_Q_DTYPE, as stored
    labels: np.ndarray | None  # (k,) structured (LABELS_DTYPE columns + any extras)
    meta: dict[str, Any]

    @property
    def camera(self) -> CameraModel:
        return CameraModel.from_dict(self.meta["camera"], source=f"{self.path}/meta.yaml:camera")


# --------------------------------------------------------------------------- helpers
def _fmt(v: Any) -> str:
    if isinstance(v, float | np.floating):
        return repr(float(v))
    if isinstance(v, np.integer):
        return str(int(v))
    return str(v)


def _write_csv(path: Path, columns: tuple[str, ...], rows: np.ndarray, mode: str = "a") -> None:
    cols = [rows[c].tolist() for c in columns]
    with open(path, mode, newline="") as f:
        if mode == "w":
            f.write(",".join(columns) + "\n")
        f.writelines(",".join(_fmt(v) for v in r) + "\n" for r in zip(*cols, strict=True))


def _npy_header(n: int) -> bytes:
    d = {"descr": EVENTS_DTYPE.descr, "fortran_order": False, "shape": (n,)}
    text = repr(d).encode("latin1")
    pad = _NPY_HEADER_LEN - 10 - len(text) - 1
    return (
        b"\x93NUMPY\x01\x00"
        + (_NPY_HEADER_LEN - 10).to_bytes(2, "little")
        + text
        + b" " * pad
        + b"\n"
    )


def _as_pose_rows(poses: PoseTrack | np.ndarray) -> tuple[tuple[str, ...], np.ndarray]:
    if isinstance(poses, PoseTrack):
        rows = np.zeros(len(poses), POSE_Q_DTYPE)
        rows["t_us"] = poses.t_us
        for i, c in enumerate(POSE_Q_COLUMNS[1:]):
            rows[c] = poses.quat_xyzw[:, i]
        return POSE_Q_COLUMNS, rows
    if isinstance(poses, np.ndarray) and poses.dtype.names:
        if set(POSE_YP_COLUMNS) <= set(poses.dtype.names):
            return POSE_YP_COLUMNS, poses
        if set(POSE_Q_COLUMNS) <= set(poses.dtype.names):
            return POSE_Q_COLUMNS, poses
    raise TypeError(
        "poses: expected a PoseTrack or a structured array with fields "
        f"{POSE_YP_COLUMNS} or {POSE_Q_COLUMNS}, got {type(poses).__name__}"
    )


# --------------------------------------------------------------------------- writing
class RecordingWriter:
    """Stream a recording to disk window by window; use as a context manager.

    Args:
        path: the recording directory to create (must not exist).
        meta: metadata; must hold ``camera`` (a :meth:`CameraModel.to_dict` mapping).
        events_format: ``"npy"`` (default) or ``"h5"`` (needs h5py).
        extra_files: name -> text of further files (resolved config, command, ...).
    """

    def __init__(
        self,
        path: str | Path,
        meta: dict[str, Any],
        *,
        events_format: str = "npy",
        extra_files: dict[str, str] | None = None,
    ) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f"{self.path}: already exists; recordings are never overwritten")
        if events_format not in EVENT_FORMATS:
            raise ValueError(f"{events_format=} is not one of {EVENT_FORMATS}")
        if "camera" not in meta:
            raise ValueError("meta: missing key 'camera' (CameraModel.to_dict())")
        self.camera = CameraModel.from_dict(dict(meta["camera"]), source="meta.camera")
        self.meta = dict(meta)
        self.format = events_format
        self.extra_files = dict(extra_files or {})
        self.tmp = self.path.with_name(f".{self.path.name}.tmp-{os.getpid()}")
        self.n_events = 0
        self.n_poses = 0
        self.n_labels = 0
        self._last_t = None
        self._last_pose_t = None
        self._pose_cols: tuple[str, ...] | None = None

    def __enter__(self) -> RecordingWriter:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        self.tmp.mkdir()
        if self.format == "npy":
            self._ev = open(self.tmp / "events.npy", "wb")
            self._ev.write(_npy_header(0))
        else:
            try:
                import h5py
            except ImportError as exc:
                raise ImportError(H5_HINT) from exc
            self._h5 = h5py.File(self.tmp / "events.h5", "w")
            g = self._h5.create_group("events")
            for name in EVENTS_DTYPE.names:
                g.create_dataset(
                    name, (0,), dtype=EVENTS_DTYPE[name], maxshape=(None,), chunks=(1 << 16,)
                )
        return self

    def append(
        self,
        events: np.ndarray,
        poses: PoseTrack | np.ndarray | None = None,
        labels: np.ndarray | None = None,
    ) -> None:
        """Append a time-ordered chunk. Pose samples at or before the last one written are
        skipped (consecutive windows share their boundary sample)."""
        validate_events(events, self.camera.width, self.camera.height, name="events")
        if events.size:
            if self._last_t is not None and int(events["t"][0]) < self._last_t:
                raise ValueError(
                    f"events: chunk starts at t={int(events['t'][0])} before the previous "
                    f"chunk's last event t={self._last_t} [us]"
                )
            self._last_t = int(events["t"][-1])
            if self.format == "npy":
                self._ev.write(np.ascontiguousarray(events).tobytes())
            else:
                g = self._h5["events"]
                n0 = self.n_events
                for name in EVENTS_DTYPE.names:
                    g[name].resize((n0 + events.size,))
                    g[name][n0:] = events[name]
            self.n_events += events.size
        if poses is not None:
            cols, rows = _as_pose_rows(poses)
            if self._pose_cols is None:
                self._pose_cols = cols
                _write_csv(self.tmp / "poses.csv", cols, rows[:0], "w")
            elif cols != self._pose_cols:
                raise ValueError(f"poses: columns {cols} differ from earlier {self._pose_cols}")
            if self._last_pose_t is not None:
                rows = rows[rows["t_us"] > self._last_pose_t]
            if rows.size:
                _write_csv(self.tmp / "poses.csv", cols, rows)
                self._last_pose_t = int(rows["t_us"][-1])
                self.n_poses += rows.size
        if labels is not None:
            for name in ("class", "state", "model"):
                if name in (labels.dtype.names or ()) and any("," in s for s in labels[name]):
                    raise ValueError(f"labels: {name} values must not contain commas")
            first = self.n_labels == 0 and not (self.tmp / "labels.csv").exists()
            _write_csv(self.tmp / "labels.csv", labels.dtype.names, labels, "w" if first else "a")
            self.n_labels += labels.size

    def write_table(self, name: str, rows: np.ndarray) -> None:
        """A sidecar CSV ``name`` of the structured array ``rows`` (header from its fields),
        e.g. the env's ``truth.csv`` and ``actions.csv``; read back with :func:`read_table`."""
        if name in ("meta.yaml", "poses.csv", "labels.csv") or name.startswith("events."):
            raise ValueError(f"{name!r} is a file of the recording itself, not a sidecar")
        _write_csv(self.tmp / name, rows.dtype.names, rows, "w")

    def close(self) -> None:
        if self.format == "npy":
            self._ev.seek(0)
            self._ev.write(_npy_header(self.n_events))
            self._ev.close()
        else:
            self._h5.close()
        if self._pose_cols is None:
            raise ValueError("poses: a recording needs at least one pose sample")
        meta = dict(self.meta)
        meta.setdefault("format_version", FORMAT_VERSION)
        meta.setdefault("units", {"t": "us", "x": "px", "y": "px", "angles": "rad"})
        meta.setdefault("time_origin", {"t0_us": 0, "clock": "camera"})
        meta.setdefault("source", "unknown")
        meta["events_file"] = f"events.{self.format}"
        meta["counts"] = {"events": self.n_events, "poses": self.n_poses, "labels": self.n_labels}
        (self.tmp / "meta.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
        for name, text in self.extra_files.items():
            (self.tmp / name).write_text(text)
        if self.path.exists():
            raise FileExistsError(f"{self.path}: appeared while writing; left {self.tmp}")
        os.rename(self.tmp, self.path)

    def abort(self) -> None:
        """Discard what was written (the final path is never created)."""
        with contextlib.suppress(Exception):
            (self._ev if self.format == "npy" else self._h5).close()
        shutil.rmtree(self.tmp, ignore_errors=True)

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
            return
        self.abort()


def write_recording(
    path: str | Path,
    events: np.ndarray,
    poses: PoseTrack | np.ndarray,
    labels: np.ndarray | None = None,
    meta: dict[str, Any] | None = None,
    *,
    events_format: str = "npy",
    extra_files: dict[str, str] | None = None,
) -> Path:
    """Write a whole recording at once; refuses to overwrite ``path``.

    Args:
        events: (n,) EVENTS_DTYPE, sorted.
        poses: a PoseTrack (written as quaternions) or a structured array with
            ``t_us, yaw_rad, pitch_rad`` (gimbal feedback; :data:`POSE_YP_DTYPE`).
        labels: optional structured array whose first columns are
            ``t_us, track_id, x0, y0, x1, y1, class`` (:data:`LABELS_DTYPE`).
        meta: must hold ``camera``; sensor, source, scenario, seed ... as available.
    """
    if meta is None or "camera" not in meta:
        raise ValueError("meta: missing key 'camera' (CameraModel.to_dict())")
    if labels is not None:
        names = labels.dtype.names or ()
        if tuple(names[:7]) != REQUIRED_LABEL_COLUMNS:
            raise ValueError(f"labels: first columns must be {REQUIRED_LABEL_COLUMNS}, got {names}")
    with RecordingWriter(path, meta, events_format=events_format, extra_files=extra_files) as w:
        w.append(events, poses, labels if labels is not None else None)
    return Path(path)


# --------------------------------------------------------------------------- reading
def _read_csv(path: Path, kinds: dict[str, str], required: tuple[str, ...] | None = None):
    """Parse a CSV with a header into a structured array (dtype per column from ``kinds``;
    unknown columns as strings). Errors name the file, line and column."""
    if not path.exists():
        raise RecordingError(f"{path}: missing")
    with open(path, newline="") as f:
        reader = csv.reader(f)
        try:
            header = next(reader)
        except StopIteration:
            raise RecordingError(f"{path}: empty file (no header line)") from None
        header = [h.strip() for h in header]
        if required is not None:
            missing = [c for c in required if c not in header]
            if missing:
                raise RecordingError(f"{path}:1: missing column {missing[0]!r} (header {header})")
        dtype = np.dtype([(h, kinds.get(h, "<U64")) for h in header])
        conv = []
        for h in header:
            k = np.dtype(kinds.get(h, "<U64")).kind
            conv.append(int if k in "iu" else float if k == "f" else str)
        rows = []
        for lineno, row in enumerate(reader, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise RecordingError(
                    f"{path}:{lineno}: expected {len(header)} fields, got {len(row)}"
                )
            vals = []
            for h, c, v in zip(header, conv, row, strict=True):
                try:
                    vals.append(c(v))
                except ValueError:
                    raise RecordingError(f"{path}:{lineno}: {h}: cannot parse {v!r}") from None
            rows.append(tuple(vals))
    return np.array(rows, dtype=dtype) if rows else np.zeros(0, dtype)


def read_poses(path: str | Path) -> tuple[PoseTrack, np.ndarray]:
    """A ``poses.csv``: the attitude track and its rows as stored (:data:`POSE_YP_DTYPE`
    or :data:`POSE_Q_DTYPE`)."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: missing")
    with open(path) as f:
        header = tuple(h.strip() for h in f.readline().strip().split(","))
    if header == POSE_YP_COLUMNS:
        rows = _read_csv(path, dict(POSE_YP_DTYPE.descr))
        make = lambda r: PoseTrack.from_gimbal(r["t_us"], r["yaw_rad"], r["pitch_rad"])  # noqa: E731
    elif header == POSE_Q_COLUMNS:
        rows = _read_csv(path, dict(POSE_Q_DTYPE.descr))

        def make(r):
            return PoseTrack(r["t_us"], np.stack([r[c] for c in POSE_Q_COLUMNS[1:]], axis=1))
    else:
        raise RecordingError(
            f"{path}:1: header {','.join(header)!r} is neither "
            f"{','.join(POSE_YP_COLUMNS)!r} nor {','.join(POSE_Q_COLUMNS)!r}"
        )
    if rows.size == 0:
        raise RecordingError(f"{path}: no pose samples")
    try:
        return make(rows), rows
    except ValueError as exc:
        raise RecordingError(f"{path}: {exc}") from exc


def _read_events(path: Path, width: int, height: int) -> np.ndarray:
    """The events file of a recording, any format of :mod:`er_core.io.formats`, checked
    against the camera's geometry."""
    with open_events(path) as stream:
        events = stream.read_all()
    try:
        return validate_events(events, width, height, name=str(path))
    except (TypeError, ValueError) as exc:
        raise RecordingError(str(exc)) from exc


def read_meta(path: str | Path) -> dict[str, Any]:
    """The ``meta.yaml`` of a recording, checked for the keys readers rely on."""
    mp = Path(path) / "meta.yaml"
    if not mp.exists():
        raise RecordingError(f"{mp}: missing")
    try:
        meta = yaml.safe_load(mp.read_text())
    except yaml.YAMLError as exc:
        raise RecordingError(f"{mp}: invalid YAML: {exc}") from exc
    if not isinstance(meta, dict):
        raise RecordingError(f"{mp}: expected a mapping at the top level")
    for key in ("camera", "units"):
        if key not in meta:
            raise RecordingError(f"{mp}: {key}: missing key")
    try:
        CameraModel.from_dict(meta["camera"], source=f"{mp}: camera")
    except ValueError as exc:
        raise RecordingError(str(exc)) from exc
    return meta


def events_file(path: str | Path, meta: dict[str, Any]) -> Path:
    """The events file of the recording directory ``path`` (``meta.yaml``'s
    ``events_file``, else its one ``events.<ext>``)."""
    path = Path(path)
    ev_name = meta.get("events_file")
    if ev_name is None:
        found = sorted(path.glob("events.*"))
        if len(found) != 1:
            raise RecordingError(f"{path}: expected one events.<ext> file, found {found}")
        return found[0]
    ev_path = path / str(ev_name)
    if not ev_path.exists():
        raise RecordingError(f"{ev_path}: missing (named by meta.yaml events_file)")
    return ev_path


def read_labels(path: str | Path) -> np.ndarray | None:
    """The ``labels.csv`` of a recording directory (None where it has none)."""
    p = Path(path) / "labels.csv"
    if not p.exists():
        return None
    return _read_csv(p, dict(LABELS_DTYPE.descr), REQUIRED_LABEL_COLUMNS)


def read_table(path: str | Path, dtype: np.dtype) -> np.ndarray:
    """A CSV with a header into a structured array of ``dtype``; every field of ``dtype``
    must be a column (a sidecar table such as ``truth.csv``)."""
    return _read_csv(Path(path), dict(dtype.descr), tuple(dtype.names))


def read_recording(path: str | Path) -> Recording:
    """Read a recording directory; errors name the file and the line or field at fault."""
    path = Path(path)
    if not path.is_dir():
        raise RecordingError(f"{path}: not a recording directory")
    meta = read_meta(path)
    cam = CameraModel.from_dict(meta["camera"])
    ev_path = events_file(path, meta)
    events = _read_events(ev_path, cam.width, cam.height)
    poses, pose_rows = read_poses(path / "poses.csv")
    labels = read_labels(path)
    counts = meta.get("counts", {})
    if "events" in counts and counts["events"] != events.size:
        raise RecordingError(
            f"{ev_path}: holds {events.size} events, meta.yaml counts.events says "
            f"{counts['events']} (truncated?)"
        )
    return Recording(path, events, poses, pose_rows, labels, meta)


def parse_duration_us(text: str) -> int:
    """``"30s"``, ``"500ms"``, ``"250us"``, ``"2.5"`` (seconds) -> microseconds."""
    s = str(text).strip().lower()
    for unit, scale in (("us", 1), ("ms", 1000), ("s", 1_000_000), ("min", 60_000_000)):
        if s.endswith(unit) and not (unit == "s" and s.endswith(("us", "ms"))):
            s, mult = s[: -len(unit)], scale
            break
    else:
        mult = 1_000_000
    try:
        value = float(ast.literal_eval(s.strip()))
    except (ValueError, SyntaxError):
        raise ValueError(f"duration {text!r}: expected e.g. 30s, 500ms, 2.5") from None
    if not value > 0:
        raise ValueError(f"duration {text!r} must be > 0")
    return round(value * mult)
