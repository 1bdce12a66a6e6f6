"""The ``rgb_array`` panel: polar bearing memory (transient red over persistent blue, as in
the paper's figure) with sector outlines, the gimbal's path, the field of view and the true
targets; below it the camera's event frame of the window with candidate boxes and
confidences, and a text column (time, reward, per-sector latencies); at the bottom a
legend of every colour and marker (:data:`LEGEND`).

Colours are RGB (the panel is an RGB array; :class:`ClipWriter` converts for OpenCV).
"""

from __future__ import annotations

import functools
import math

import cv2
import numpy as np

CELL_PX = 6  # screen pixels per memory cell
FRAME_W = 320  # event frame width on screen [px]
TEXT_W = 260  # text column width [px]

SECTOR_RGB = (255, 220, 0)
PATH_RGB = (0, 200, 255)
FOV_RGB = (0, 255, 255)
TARGET_RGB = (255, 255, 0)  # a true drone not yet detected
DETECTED_RGB = (0, 255, 0)  # a true drone detected / an accepted candidate
REJECTED_RGB = (255, 60, 60)  # a candidate below the acceptance threshold
OFF_RGB = (255, 140, 0)

LEGEND: tuple[tuple[str, tuple[int, int, int], str], ...] = (
    ("fill", (0, 0, 255), "memory: persistent"),
    ("fill", (255, 0, 0), "transient/confident"),
    ("fill", (38, 38, 38), "seen (black: never)"),
    ("rect", SECTOR_RGB, "sector"),
    ("line", PATH_RGB, "gimbal path"),
    ("rect", FOV_RGB, "view"),
    ("circle", TARGET_RGB, "drone (truth): missed"),
    ("circle", DETECTED_RGB, "detected"),
    ("fill", (255, 255, 255), "events: ON"),
    ("fill", OFF_RGB, "OFF"),
    ("rect", DETECTED_RGB, "candidate: accepted (confidence)"),
    ("rect", REJECTED_RGB, "rejected"),
)
"""The legend strip under the panel: (marker kind, RGB, label), drawn left to right."""
LEGEND_ROW_PX = 15  # height of one legend row [px]


def _to_px(grid, az_rad: np.ndarray, el_rad: np.ndarray, scale: float) -> np.ndarray:
    """Screen coordinates (n, 2) of bearings on the memory panel."""
    col = np.mod(np.asarray(az_rad) - grid.az0, 2 * math.pi) / grid.d_az
    row = (grid.el1 - np.asarray(el_rad)) / grid.d_el
    return np.stack([col * scale, row * scale], -1)


def memory_image(memory: np.ndarray, scale: int) -> np.ndarray:
    """(H*s, W*s, 3) uint8 RGB of the observation memory (channels as MEMORY_CHANNELS)."""
    act, pers, trans, since, conf = memory[0], memory[1], memory[2], memory[3], memory[4]
    seen = 1.0 - 0.6 * since
    rgb = np.zeros((*act.shape, 3), np.float32)
    rgb[..., 2] = np.clip(1.6 * act * pers, 0, 1)  # persistent: blue
    rgb[..., 0] = np.clip(4.0 * trans + conf, 0, 1)  # transient / confident: red
    rgb[..., 1] = 0.25 * rgb[..., 2]
    rgb = np.maximum(rgb, (0.15 * seen)[..., None])  # observed sky is lighter than never seen
    img = (255 * rgb).astype(np.uint8)
    return cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)


def event_image(events: np.ndarray, width: int, height: int, out_w: int) -> np.ndarray:
    """(h, out_w, 3) uint8 RGB of the window's events binned to the screen: ON white, OFF
    orange, brightness growing with the count from 2 events per screen pixel (a lone noise event
    is not drawn)."""
    s = out_w / width
    out_h = max(1, round(height * s))
    img = np.full((out_h, out_w, 3), 16.0, np.float32)
    if events.size:
        x = np.minimum((events["x"] * s).astype(np.int64), out_w - 1)
        y = np.minimum((events["y"] * s).astype(np.int64), out_h - 1)
        flat = y * out_w + x
        on = events["p"] == 1
        n = out_h * out_w
        c_on = np.bincount(flat[on], minlength=n).reshape(out_h, out_w)
        c_off = np.bincount(flat[~on], minlength=n).reshape(out_h, out_w)
        a_on = np.clip((c_on - 1) / 5.0, 0.0, 1.0)[..., None]  # lone events hidden
        a_off = np.clip((c_off - 1) / 5.0, 0.0, 1.0)[..., None]
        img += a_off * (np.array(OFF_RGB, np.float64) - img)
        img += a_on * (255.0 - img)
    return img.astype(np.uint8)


def render_panel(env) -> np.ndarray:
    """The panel of the env's last step, (H, W, 3) uint8."""
    grid = env.snapshot.grid
    obs_mem = env.last_memory
    mem = memory_image(obs_mem, CELL_PX)
    s = float(CELL_PX)
    for sec in env.task.sectors:
        p0 = _to_px(grid, sec.az_rad[0], sec.el_rad[1], s)
        p1 = _to_px(grid, sec.az_rad[1], sec.el_rad[0], s)
        cv2.rectangle(mem, tuple(int(v) for v in p0), tuple(int(v) for v in p1), SECTOR_RGB, 1)
        cv2.putText(
            mem,
            sec.name,
            (int(p0[0]) + 2, int(p0[1]) + 10),
            cv2.FONT_HERSHEY_PLAIN,
            0.8,
            SECTOR_RGB,
            1,
        )
    path = env.path
    if len(path) > 1:
        pts = _to_px(grid, *np.array(path).T, s).astype(np.int32)
        cv2.polylines(mem, [pts.reshape(-1, 1, 2)], False, PATH_RGB, 1)
    g = env.gimbal
    cam = env.backend.camera
    c = _to_px(grid, g.yaw_rad, g.pitch_rad, s)
    half = np.array([cam.hfov_rad / grid.d_az, cam.vfov_rad / grid.d_el]) * s / 2
    cv2.rectangle(mem, tuple((c - half).astype(int)), tuple((c + half).astype(int)), FOV_RGB, 1)
    frame = env.last_frame
    truth = frame.truth if frame is not None else None
    if truth is not None:
        for k in range(truth.track_id.size):
            st = env.task.targets.get(int(truth.track_id[k]))
            col = DETECTED_RGB if st is not None and st.detected_us is not None else TARGET_RGB
            p = _to_px(grid, truth.az_rad[k], truth.el_rad[k], s).astype(int)
            cv2.circle(mem, tuple(p), 4, col, 1)

    ev = frame.events if frame is not None else np.zeros(0, [("x", "u2"), ("y", "u2"), ("p", "u1")])
    evi = event_image(ev, cam.width, cam.height, FRAME_W)
    sc = FRAME_W / cam.width
    for d in env.snapshot.detections:
        x0, y0, x1, y1 = (int(v * sc) for v in d.bbox)
        col = DETECTED_RGB if d.accepted else REJECTED_RGB
        cv2.rectangle(evi, (x0 - 2, y0 - 2), (x1 + 2, y1 + 2), col, 1)
        cv2.putText(
            evi, f"{d.confidence:.1f}", (x0, max(8, y0 - 4)), cv2.FONT_HERSHEY_PLAIN, 0.8, col, 1
        )

    text = np.zeros((evi.shape[0], TEXT_W, 3), np.uint8)
    t_s = (frame.t1_us if frame is not None else 0) * 1e-6
    lines = [f"t = {t_s:6.1f} s   step {env.steps}", f"reward {env.episode_return:+.2f}"]
    for name, sec in env.task.summary().items():
        lat = sec["latencies_s"]
        med = f"{np.median(lat):.1f}s" if lat else "-"
        lines.append(f"{name[:10]:10s} det {len(lat)} lat {med} br {sec['breaches']}")
    lines.append(f"false tracks {env.task.false_tracks}")
    for i, line in enumerate(lines):
        cv2.putText(text, line, (6, 16 + 16 * i), cv2.FONT_HERSHEY_PLAIN, 0.9, (220, 220, 220), 1)
    bottom = np.concatenate([evi, text], axis=1)
    width = max(mem.shape[1], bottom.shape[1])
    pad = lambda a: np.pad(a, ((0, 0), (0, width - a.shape[1]), (0, 0)))  # noqa: E731
    strip = legend_strip(width)
    return np.ascontiguousarray(np.concatenate([pad(mem), pad(bottom), strip], axis=0))


def _legend_layout(width: int) -> list[tuple[int, int]]:
    """(x, row) of each :data:`LEGEND` entry, wrapped to ``width`` [px]."""
    x, row, places = 4, 0, []
    for _, _, label in LEGEND:
        w = 16 + cv2.getTextSize(label, cv2.FONT_HERSHEY_PLAIN, 0.8, 1)[0][0] + 10
        if x + w > width and x > 4:
            x, row = 4, row + 1
        places.append((x, row))
        x += w
    return places


@functools.lru_cache(maxsize=4)
def legend_strip(width: int) -> np.ndarray:
    """(rows * LEGEND_ROW_PX, width, 3) uint8: the :data:`LEGEND` entries, each its marker
    (a filled swatch, an outline, a line or a circle in its colour) and label."""
    places = _legend_layout(width)
    rows = 1 + max(r for _, r in places)
    h = rows * LEGEND_ROW_PX + 4
    img = np.zeros((h + h % 2, width, 3), np.uint8)  # even: video frames have even sides
    img[:, :] = (24, 24, 24)
    for (kind, rgb, label), (x, row) in zip(LEGEND, places, strict=True):
        yc = 2 + row * LEGEND_ROW_PX + LEGEND_ROW_PX // 2
        if kind == "fill":
            cv2.rectangle(img, (x, yc - 4), (x + 10, yc + 4), rgb, -1)
            cv2.rectangle(img, (x, yc - 4), (x + 10, yc + 4), (90, 90, 90), 1)
        elif kind == "rect":
            cv2.rectangle(img, (x, yc - 4), (x + 10, yc + 4), rgb, 1)
        elif kind == "line":
            cv2.line(img, (x, yc), (x + 10, yc), rgb, 1)
        else:
            cv2.circle(img, (x + 5, yc), 4, rgb, 1)
        cv2.putText(img, label, (x + 15, yc + 4), cv2.FONT_HERSHEY_PLAIN, 0.8, (220, 220, 220), 1)
    img.flags.writeable = False  # cached: shared by every panel of this width
    return img


class ClipWriter:
    """Panels into an MP4 (OpenCV, mp4v) at ``fps``; the size is fixed by the first frame.

    Raises:
        OSError: OpenCV cannot open an mp4v writer here.
    """

    def __init__(self, path, fps: float) -> None:
        self.path, self.fps = path, fps
        self.frames = 0
        self._out = None

    def write(self, frame: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 RGB panel."""
        if self._out is None:
            h, w = frame.shape[:2]
            self._out = cv2.VideoWriter(
                str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, (w, h)
            )
            if not self._out.isOpened():
                raise OSError(f"{self.path}: OpenCV cannot open an mp4v writer here")
        self._out.write(np.ascontiguousarray(frame[..., ::-1]))
        self.frames += 1

    def close(self) -> None:
        if self._out is not None:
            self._out.release()


def record_clip(env, policy, path, *, steps: int, seed: int) -> int:
    """Play ``policy`` (SB3 ``predict``) on ``env`` (made with ``render_mode="rgb_array"``)
    from ``reset(seed=seed)`` for up to ``steps`` windows and write the panels as an MP4
    (:class:`ClipWriter`, the env's ``render_fps``); returns the frames written."""
    obs, _ = env.reset(seed=seed)
    if hasattr(policy, "reset"):
        policy.reset()
    clip = ClipWriter(path, env.metadata.get("render_fps", 10))
    try:
        clip.write(env.render())
        for _ in range(steps):
            action, _ = policy.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            clip.write(env.render())
            if terminated or truncated:
                break
    finally:
        clip.close()
    return clip.frames
