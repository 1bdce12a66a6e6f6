"""The rgb_array panel and video recording."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import er_env  # noqa: F401

torch.set_num_threads(1)

FAST = "EventRadar/Scan-Fast-v0"


def test_rgb_array_panel_has_a_fixed_shape_and_shows_the_memory_and_events():
    env = gym.make(FAST, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert first.dtype == np.uint8 and first.ndim == 3 and first.shape[2] == 3
    for a in (3, 3, 12, 12):
        env.step(a)
    img = env.render()
    assert img.shape == first.shape
    assert not np.array_equal(img, first)  # the memory and the event frame changed
    # sector outlines are drawn in their colour (255, 220, 0)
    assert np.any(np.all(img == (255, 220, 0), axis=-1))


def test_render_without_a_mode_warns_and_returns_none():
    env = gym.make(FAST).unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_metadata_carries_what_video_recording_needs():
    env = gym.make(FAST, render_mode="rgb_array")
    assert env.metadata["render_fps"] == 10
    assert "rgb_array" in env.metadata["render_modes"]


class _Tiles:
    """A policy with SB3's predict that plays a fixed tile sequence."""

    def __init__(self, tiles):
        self.tiles, self.k = tiles, 0

    def predict(self, obs, deterministic=True):
        self.k += 1
        return np.int64(self.tiles[(self.k - 1) % len(self.tiles)]), None


def test_record_clip_writes_the_panels_with_opencv(tmp_path):
    """The writer the project ships (``er_env.render.record_clip``: OpenCV, mp4v; the docs
    clip and ``eventradar demo``): every panel is a frame of the file, in order."""
    import cv2

    from er_env.render import record_clip

    env = gym.make(FAST, render_mode="rgb_array")
    panels = []
    render = env.render
    env.render = lambda: panels.append(render()) or panels[-1]  # keep what was written
    path = tmp_path / "clip.mp4"
    n = record_clip(env, _Tiles((3, 3, 12, 12, 20, 20)), path, steps=6, seed=0)
    env.close()
    assert n == len(panels) == 7  # the reset's panel + 6 steps
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened() and int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == n
    assert cap.get(cv2.CAP_PROP_FPS) == env.metadata["render_fps"]
    frames = []
    while (got := cap.read())[0]:
        frames.append(got[1][..., ::-1])  # BGR -> RGB
    cap.release()
    assert len(frames) == n and frames[0].shape == panels[0].shape
    # lossy mp4v: each decoded frame is nearest to its own panel among all panels
    err = np.array([[np.abs(f.astype(int) - p).mean() for p in panels] for f in frames])
    assert (err.argmin(axis=1) == np.arange(n)).all(), err.round(1)
    assert err.diagonal().max() < 8.0, err.diagonal()


def test_record_clip_refuses_a_path_opencv_cannot_write(tmp_path):
    from er_env.render import record_clip

    env = gym.make(FAST, render_mode="rgb_array")
    with pytest.raises(OSError, match="cannot open an mp4v writer"):
        record_clip(env, _Tiles((3,)), tmp_path / "no" / "clip.mp4", steps=1, seed=0)
    env.close()


def test_record_video_collects_the_panels_with_moviepy_stubbed(tmp_path, monkeypatch):
    """moviepy is not a dependency (the project writes video with OpenCV, above): stub its
    writer and check that gymnasium's RecordVideo captures one panel per reset/step and
    hands them over at the episode's end."""
    import sys
    import types

    from gymnasium.wrappers import RecordVideo

    written = []

    class ImageSequenceClip:
        def __init__(self, frames, fps):
            written.append((np.stack(frames), fps))

        def write_videofile(self, path, logger=None):
            open(path, "wb").close()

    mods = {
        name: types.ModuleType(name)
        for name in (
            "moviepy",
            "moviepy.video",
            "moviepy.video.io",
            "moviepy.video.io.ImageSequenceClip",
        )
    }
    mods["moviepy.video.io.ImageSequenceClip"].ImageSequenceClip = ImageSequenceClip
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    env = RecordVideo(
        gym.make(FAST, render_mode="rgb_array"),
        str(tmp_path / "videos"),
        episode_trigger=lambda e: True,
    )
    env.reset(seed=0)
    for _ in range(4):
        env.step(env.action_space.sample())
    env.close()
    ((frames, fps),) = written
    assert frames.shape[0] == 5 and frames.dtype == np.uint8 and fps == 10


def test_the_panel_ends_with_a_legend_of_every_colour_it_draws():
    from er_env.render import LEGEND, legend_strip

    env = gym.make(FAST, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    strip = legend_strip(img.shape[1])
    assert np.array_equal(img[-strip.shape[0] :], strip)  # the panel's foot is the legend
    for _, rgb, label in LEGEND:
        assert np.any(np.all(strip == rgb, axis=-1)), label  # each entry drawn in its colour
    labels = " ".join(label for *_, label in LEGEND)
    for word in ("persistent", "sector", "gimbal path", "drone", "ON", "OFF", "rejected"):
        assert word in labels
