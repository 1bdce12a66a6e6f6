"""The scan-scheduling environment: where should the narrow-FOV event camera look next?"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from er_core.camera import CameraModel
from er_core.chg import HarmonicVerifier
from er_core.chg.verifier import default_weights_path
from er_core.config import ConfigError, from_mapping, load_yaml, packaged, set_dotted
from er_core.pipeline import Detection, EventRadar, PipelineConfig
from er_core.sage import SageConfig
from er_env.actions import ACTIONS, PointingRange
from er_env.backends import BACKENDS, Backend
from er_env.config import EnvConfig, load_env_config
from er_env.observations import OBSERVATIONS
from er_env.recorder import EpisodeRecorder
from er_env.rewards import REWARDS
from er_env.task import TaskBook
from er_env.types import Frame, GimbalState

PIPELINE_DIR = packaged("er_core", "configs", "pipeline")
_FULL_WIDTH = 1280  # SAGE's fine cell is specified at the full EVK4 HD resolution

TRAIN_SEEDS = range(0, 1_000_000)
"""Scenario seeds for training (``reset(seed=s)``, vector envs use s, s+1, ...)."""
VAL_SEEDS = range(500_000_000, 500_001_000)
"""Scenario seeds for model selection during training (``EvalCallback``); disjoint from
:data:`TRAIN_SEEDS` and :data:`TEST_SEEDS`."""
TEST_SEEDS = range(1_000_000_000, 1_000_001_000)
"""Held-out scenario seeds for evaluation; disjoint from :data:`TRAIN_SEEDS`."""


def _pick(registry: dict[str, Any], kind: str, name: str) -> Any:
    if name not in registry:
        raise ValueError(f"unknown {kind} type {name!r} (valid: {', '.join(registry)})")
    return registry[name]


def detections_info(dets: Sequence[Detection]) -> list[dict[str, Any]]:
    """``info["detections"]``: one dict per verified candidate of the window (a list, so
    vector envs can batch windows with different counts). ``freq_hz`` 0 = no evidence."""
    return [
        {
            "bbox": tuple(int(v) for v in d.bbox),  # (x0, y0, x1, y1) [px]
            "az_rad": float(d.az_rad),
            "el_rad": float(d.el_rad),
            "freq_hz": float(d.freq_hz) if math.isfinite(d.freq_hz) else 0.0,
            "confidence": float(d.confidence),
            "support": int(d.support),
            "accepted": bool(d.accepted),
            "track_id": int(d.track_id),
        }
        for d in dets
    ]


@functools.cache
def shared_verifier(weights: str = "chg_lista_v1.npz") -> HarmonicVerifier:
    """A shipped CHG-LISTA (a file name in ``er_core/chg/weights`` or a path), loaded once
    per process and shared by its envs (inference only: ``verify_events`` keeps no state
    between calls)."""
    path = Path(weights)
    if not path.is_absolute() and path.parent == Path("."):
        path = default_weights_path().parent / path
    return HarmonicVerifier.pretrained(weights=path)


def build_detector(cfg: EnvConfig, camera: CameraModel) -> EventRadar:
    """The env's detector: the pipeline file ``cfg.detector.pipeline`` with the dotted
    ``cfg.detector.overrides`` applied, then what the env owns (the decision window, the
    field of regard and its readout cell), SAGE's fine cell scaled with the binning (it is
    specified at the full 1280 px width), and the pinned CHG-LISTA weights."""
    det = cfg.detector
    path: Any = Path(det.pipeline)
    if path.suffix not in (".yaml", ".yml"):
        path = PIPELINE_DIR / f"{det.pipeline}.yaml"
    if not path.is_file():
        raise ConfigError(f"{path}: no such pipeline config")
    data = set_dotted(load_yaml(path), det.overrides, f"{cfg.name}.detector.overrides")
    factor = max(1, round(_FULL_WIDTH / camera.width))
    owned = {
        "pipeline.window_us": cfg.window_us,
        "sage.grid.cell_deg": data["sage"]["grid"]["cell_deg"] * factor,
        "sage.grid.field_az_deg": list(cfg.field.az_deg),
        "sage.grid.field_el_deg": list(cfg.field.el_deg),
        "sage.grid.coarse_deg": cfg.field.cell_deg,
    }
    data = set_dotted(data, owned, f"{cfg.name}.detector")
    return EventRadar(
        camera,
        from_mapping(PipelineConfig, data["pipeline"], f"{cfg.name}.detector.pipeline"),
        sage=from_mapping(SageConfig, data["sage"], f"{cfg.name}.detector.sage"),
        verifier=shared_verifier(det.weights),
    )


class ScanEnv(gym.Env):
    """Active scan scheduling for a narrow-FOV event camera on a yaw/pitch gimbal.

    ## Description

    A gimbal points an event camera (EVK4 HD behind a 30 mm lens: 11.8 x 6.7 deg) over a
    field of regard of protected airspace. Drones spawn beyond detection range and fly at
    the site. Every step is one decision window (100 ms): the action becomes a gimbal
    command, the backend (the synthetic world, a recording replayed, a real gimbal later) returns
    the window's events and pose track, and the EventRadar detector (SAGE bearing memory ->
    CHG-LISTA verifier -> M-of-N tracker) turns them into detections and confirmed tracks.
    The policy sees SAGE's polar memory, the window's candidates and the gimbal state, and
    is rewarded for confirming each drone soon after it enters a protected sector.
    Slewing takes real time (rate and acceleration limits), during which the camera sees
    scan clutter rather than dwell-quality signal.

    ## Action Space

    Chosen by ``action.type``:

    * ``discrete_grid`` (default): ``Discrete(rows x cols)``, a tile of the FOV-sized tiling
      of the field of regard, row-major from the top-left (24 tiles by default); choosing
      the current tile is a dwell.
    * ``continuous``: ``Box(-1, 1, (2,), float32)``: yaw and pitch over the pointing range
      (``mode: absolute``) or a step of up to ``max_step_deg`` (``mode: relative``).
    * ``sector``: ``Discrete(n_sectors)`` (highest priority first); a built-in boustrophedon
      sweeps FOV tiles inside the chosen sector, ``dwell_steps`` windows per tile.

    A NaN, wrongly shaped or out-of-space action raises ``ValueError``.

    ## Observation Space

    ``observation.type: dict`` (default), all float32 and clipped to the bounds:

    | key | shape | bounds | content |
    |---|---|---|---|
    | ``memory`` | (7, 20, 94) | [0, 1] | polar memory over the field of regard, 1 deg |
    | | | | cells: activity, persistence, transient support, time since observed, |
    | | | | best candidate confidence, confirmed tracks, time in view without a |
    | | | | break (``MEMORY_CHANNELS``) |
    | ``candidates`` | (8, 8) | [0 / -1, 1] | top-K verified candidates of the window: |
    | | | | valid, az, el, confidence, frequency, support, track age, confirmed |
    | ``gimbal`` | (4,) | [-1, 1] | yaw, pitch over the field; rates / max slew rate |

    ``observation.type: flat`` concatenates the three into one ``Box`` for MLP policies.
    Ground truth is never in the observation; it is in ``info["truth"]``.

    ## Rewards

    Named components (``info["rewards"]``, weighted), summed: ``first_detection`` = w x
    sector priority x exp(-latency / latency_tau_s) per drone first confirmed (latency from
    entering a sector's watch volume, 0 if confirmed earlier); ``false_track`` = -w per
    confirmed track near no drone; ``breach`` = -w x priority per drone that crosses the
    perimeter undetected; ``slew`` = -w per degree of commanded slew.

    ## Starting State

    The gimbal at rest at the scenario's initial attitude, an empty scene memory and no
    tracks; the scenario's own targets and ``task.intruders.count`` approaching drones drawn
    from the reset seed (bearing, range, height, speed, airframe; ``task.intruders``: range
    1.8-2.3 km, 1.7-2.0 km in ScanEasy).

    ## Episode End

    Terminated when every drone of the episode is resolved (detected or breached); an
    episode without drones never terminates. Truncated by the registered ``TimeLimit``
    (``max_episode_steps``: 1200 steps = 120 s for the shipped tasks), or when the backend
    has no further window (a replay's end of recording; ``info["stop"]`` says why). The env
    has no autoreset.

    ## Arguments

    ```python
    gym.make("EventRadar/Scan-v0", render_mode=None, action="discrete_grid",
             observation="dict", binning=None, backend=None, **backend_kwargs)
    ```

    * ``config``: an :class:`EnvConfig`, a name in ``er_env/configs`` or a YAML path.
    * ``backend``, ``detector``, ``action``, ``observation``, ``reward``: an instance to
      inject, or a ``type`` name overriding the config. ``backend="replay"`` takes
      ``recording=PATH, mode="follow"|"crop"`` and the options of
      :class:`er_env.replay.ReplayBackend` as further keywords (or ``backend.options`` in
      the config); its field of regard replaces the config's.
    * ``record_to``: a directory; every episode is written there as a recording
      (:mod:`er_env.recorder`) that the replay backend plays back.
    * ``binning``: camera binning override (4 = the ``-Fast`` variants).
    * ``render_mode``: ``"rgb_array"`` (the panel of ``er_env.render``) or ``"human"``
      (an OpenCV window where the OpenCV build has a GUI).

    Ids (``import er_env`` registers them): ``EventRadar/ScanEasy-v0``, ``EventRadar/Scan-v0``
    (default), ``EventRadar/ScanHard-v0`` and the 320x180 ``EventRadar/ScanEasy-Fast-v0``,
    ``EventRadar/Scan-Fast-v0``, ``EventRadar/ScanHard-Fast-v0``. Train on seeds in
    :data:`TRAIN_SEEDS`, evaluate on :data:`TEST_SEEDS` (disjoint).

    ## Version History

    * v0: initial version (issue 6), declared provisional until that issue closed and
      changed in that time *after* test-seed results of it were published, which the
      version rule below forbids: before any result the per-window threshold became 2.0
      and the reward's latency decay 30 s and slew cost 1e-4 per degree; then the first
      leaderboard on the test seeds (Dec 13 21:34); then tracks confirm only on agreeing
      fundamentals (``freq_tol`` 0.03) at a per-window threshold of 1.2 (chosen on
      validation episodes, after the test table had shown the old rule failing), and the
      memory gained its 7th channel, ``dwell``; the published leaderboard was measured
      after both. Final with issue 6: it pins CHG-LISTA weights v1 (``detector.weights``,
      frozen: they no longer retrain bit for bit) now that the detector's default is v2.
      The compiled CHG layer pass of that release rounds differently from the torch ops it
      replaced (confidences within float32 epsilon, 1.2e-7 at most in a 120-step rollout):
      a decision exactly at a threshold could flip, so reruns of v0 results may differ in
      rare windows. v0's leaderboard keeps its numbers; how its test seeds were used is in
      ``docs/benchmark.md`` ("How v0's test seeds were used").

    * v0, same results (issue 15, structure): the env config's detector keys became
      dotted overrides of the pipeline file (``detector.threshold`` ->
      ``detector.overrides: {pipeline.threshold: 1.2}``, ``freq_tol`` and ``cell_deg``
      are the pipeline's own ``pipeline.tracker.freq_tol`` and ``sage.grid.cell_deg``,
      and v0's per-window scoring is ``pipeline.integration.windows: 1``); configs ship
      in ``er_env/configs``. Rollouts hash identical before and after
      (``bench/result_hashes.py``), so the id keeps its version.

    * v0, same results (issue 17, replay): ``Frame`` gained optional fields (joint
      feedback, labels, backend info, a stop reason), the backend config gained
      ``options``, and the task book reads an unknown (NaN) range as in range (synthetic
      ranges are always finite). Rollouts hash identical (``bench/result_hashes.py``).

    Version rule: any change that can alter an episode for a given seed and action
    sequence (scenario, task, reward weights, observation content or scaling, detector
    defaults, simulator physics) bumps ``-vN`` of every affected id; pure speed-ups that are
    bit-identical and new ids do not.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(
        self,
        config: EnvConfig | str | Path = "scan",
        *,
        render_mode: str | None = None,
        backend: Backend | str | None = None,
        detector: EventRadar | None = None,
        action: Any = None,
        observation: Any = None,
        reward: Any = None,
        binning: int | None = None,
        record_to: str | Path | None = None,
        **backend_kwargs: Any,
    ) -> None:
        cfg = config if isinstance(config, EnvConfig) else load_env_config(config)
        if isinstance(backend, str):
            cfg = dataclasses.replace(cfg, backend=dataclasses.replace(cfg.backend, type=backend))
        if binning is not None:
            cfg = dataclasses.replace(
                cfg, backend=dataclasses.replace(cfg.backend, binning=binning)
            )
        for name, part in (("action", action), ("observation", observation), ("reward", reward)):
            if isinstance(part, str):
                sub = dataclasses.replace(getattr(cfg, name), type=part)
                cfg = dataclasses.replace(cfg, **{name: sub})
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"{render_mode=} must be one of {self.metadata['render_modes']}")
        self.cfg, self.render_mode = cfg, render_mode
        self.window_us = cfg.window_us

        self.backend = (
            backend
            if backend is not None and not isinstance(backend, str)
            else self._make_backend(cfg, backend_kwargs)
        )
        cfg = self.cfg = self._backend_field(cfg, self.backend)
        cam = self.backend.camera
        self.detector = detector if detector is not None else build_detector(cfg, cam)
        self.task = TaskBook(cfg.task)
        pointing = PointingRange.of(cfg.field, cam.hfov_rad, cam.vfov_rad)
        self.action = (
            action
            if action is not None and not isinstance(action, str)
            else _pick(ACTIONS, "action", cfg.action.type)(cfg.action, pointing, self.task.sectors)
        )
        self.observation = (
            observation
            if observation is not None and not isinstance(observation, str)
            else _pick(OBSERVATIONS, "observation", cfg.observation.type)(
                cfg.observation, self.detector.snapshot(), self.backend.limits
            )
        )
        self.reward = (
            reward
            if reward is not None and not isinstance(reward, str)
            else _pick(REWARDS, "reward", cfg.reward.type)(cfg.reward)
        )
        self.action_space = self.action.space
        self.observation_space = self.observation.space
        self._last_frame: Frame | None = None
        self._window = None
        self.snapshot = self.detector.snapshot()
        """The detector's state after the latest window (a frozen ``DetectorSnapshot``)."""
        self.recorder = None if record_to is None else EpisodeRecorder(record_to, self._meta())
        """Writes every episode as a recording (``record_to=DIR``; ``er_env.recorder``)."""

    def _meta(self) -> dict[str, Any]:
        """What an episode recording's ``meta.yaml`` says of this env."""
        f, b = self.cfg.field, self.cfg.backend
        return {
            "camera": self.backend.camera.to_dict(),
            "source": f"er_env.ScanEnv ({b.type} backend)",
            "env": {
                "name": self.cfg.name,
                "window_us": self.window_us,
                "field_deg": [list(f.az_deg), list(f.el_deg)],
                "backend": b.type,
                "scenario": b.scenario if b.type == "synthetic" else None,
            },
        }

    @staticmethod
    def _backend_field(cfg: EnvConfig, backend: Backend) -> EnvConfig:
        """The config with the field of regard of a backend that has its own (a replay:
        what the recording covers); a warning when no protected sector overlaps it."""
        own = getattr(backend, "field_deg", None)
        if own is None:
            return cfg
        (a0, a1), (e0, e1) = own
        field = dataclasses.replace(cfg.field, az_deg=(a0, a1), el_deg=(e0, e1))
        if not any(
            s.az_deg[0] < a1 and a0 < s.az_deg[1] and s.el_deg[0] < e1 and e0 < s.el_deg[1]
            for s in cfg.task.sectors
        ):
            warnings.warn(
                f"no protected sector of {cfg.name!r} overlaps the backend's field of regard "
                f"(az {a0:.2f}..{a1:.2f}, el {e0:.2f}..{e1:.2f} deg): no latency will be "
                "booked; give the env a config whose task.sectors lie inside it",
                RuntimeWarning,
                stacklevel=3,
            )
        return dataclasses.replace(cfg, field=field)

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_config(cls, path: str | Path, **kwargs: Any) -> ScanEnv:
        """The env of a YAML file (``er_env/configs`` layout); kwargs as for the constructor."""
        return cls(load_env_config(path), **kwargs)

    @staticmethod
    def _make_backend(cfg: EnvConfig, kwargs: dict[str, Any]) -> Backend:
        make = _pick(BACKENDS, "backend", cfg.backend.type)
        if cfg.backend.type == "synthetic":
            if kwargs:
                raise TypeError(f"unexpected arguments for the synthetic backend: {sorted(kwargs)}")
            return make(
                cfg.backend.scenario, intruders=cfg.task.intruders, binning=cfg.backend.binning
            )
        if cfg.backend.type == "gimbal":  # the sim source renders the config's site
            sim = {"scenario": cfg.backend.scenario, "intruders": cfg.task.intruders}
            kwargs = {**sim, "binning": cfg.backend.binning, **kwargs}
        return make(**{**cfg.backend.options, **kwargs})

    # ----------------------------------------------------------------- episode
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options are not supported, got {sorted(options)}")
        backend_seed = int(self.np_random.integers(2**63 - 1))
        gimbal = self.backend.reset(backend_seed)
        self.detector.reset()
        self.task.reset()
        self.observation.reset()
        self.action.reset(gimbal)
        self._gimbal, self._cmd = gimbal, (gimbal.yaw_rad, gimbal.pitch_rad)
        self._steps, self._return = 0, 0.0
        self._path = [(gimbal.yaw_rad, gimbal.pitch_rad)]
        self._last_frame = None
        if self.recorder is not None:
            self.recorder.begin(seed, backend_seed, gimbal)
        peek = getattr(self.backend, "truth_at_reset", None)
        self._reset_truth = peek() if peek is not None else None
        self.snapshot = self.detector.snapshot()
        obs = self.observation.observe(self.snapshot, gimbal, 0.0)
        self._keep_memory()
        info = self._info(None, [], dict.fromkeys(self.reward.components, 0.0))
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action: Any):
        if self._path is None:
            raise RuntimeError("call reset() before step()")
        target = self.action.target(action, self._gimbal)
        slew_rad = math.hypot(target[0] - self._cmd[0], target[1] - self._cmd[1])
        self._cmd = target
        self.backend.command(*target)
        frame = self.backend.read(self.window_us)
        self.detector.process(frame.events, frame.poses, t0_us=frame.t0_us, t1_us=frame.t1_us)
        view = self.snapshot = self.detector.snapshot()
        # a track confirmed in this window is live: the ended ones need no look
        outcome = self.task.update(frame.truth, view.tracks)
        self._gimbal = frame.gimbal
        obs = self.observation.observe(view, frame.gimbal, self.window_us * 1e-6)
        rewards = self.reward(outcome, slew_rad)
        reward = float(sum(rewards.values()))
        terminated = self.task.done
        truncated = frame.stop is not None

        self._steps += 1
        self._return += reward
        self._path.append((frame.gimbal.yaw_rad, frame.gimbal.pitch_rad))
        del self._path[:-100]
        self._last_frame = frame
        self._keep_memory()
        info = self._info(frame, view.detections, rewards)
        info.update(frame.info)
        if self.recorder is not None:
            self.recorder.add(frame, action, target, reward, info["detections"])
        if truncated:
            info["stop"] = frame.stop
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    _path: list | None = None

    @property
    def truth(self):
        """Ground truth of the latest window (after ``reset``: at the episode's start), for
        evaluation-only policies such as the oracle; never part of the observation. None
        where the backend has none (a real gimbal)."""
        if self._last_frame is not None:
            return self._last_frame.truth
        return self._reset_truth

    def _keep_memory(self) -> None:
        if self.render_mode is not None:
            self.last_memory = self.observation.memory.copy()

    # ----------------------------------------------------------------- read-only views
    @property
    def gimbal(self) -> GimbalState:
        """The gimbal's state at the end of the latest window."""
        return self._gimbal

    @property
    def last_frame(self) -> Frame | None:
        """The latest window from the backend (None right after ``reset``)."""
        return self._last_frame

    @property
    def path(self) -> list[tuple[float, float]]:
        """The gimbal's (yaw, pitch) [rad] at the last <= 100 window ends, oldest first."""
        return list(self._path or [])

    @property
    def steps(self) -> int:
        """Windows stepped in this episode."""
        return self._steps

    @property
    def episode_return(self) -> float:
        """The summed reward of this episode so far."""
        return self._return

    def _info(
        self, frame: Frame | None, detections: Sequence[Detection], rewards: dict[str, float]
    ) -> dict[str, Any]:
        g = self._gimbal
        truth = frame.truth if frame is not None else None
        info: dict[str, Any] = {
            "t_us": 0 if frame is None else int(frame.t1_us),
            "dt_s": 0.0 if frame is None else (frame.t1_us - frame.t0_us) * 1e-6,
            "gimbal_rad": np.array([g.yaw_rad, g.pitch_rad]),
            "detections": detections_info(detections),
            "confirmed_tracks": self.task.confirmed_tracks,
            "sectors": self.task.summary(),
            "rewards": dict(rewards),
        }
        if truth is not None:
            st = [self.task.targets.get(int(t)) for t in truth.track_id]
            info["truth"] = {
                "track_id": truth.track_id.copy(),
                "az_rad": truth.az_rad.copy(),
                "el_rad": truth.el_rad.copy(),
                "range_m": truth.range_m.copy(),
                "in_view": truth.in_view.copy(),
                "detected": np.array(
                    [s is not None and s.detected_us is not None for s in st], bool
                ),
                "breached": np.array([s is not None and s.breached for s in st], bool),
            }
        return info

    # ----------------------------------------------------------------- rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._path is None:
            raise RuntimeError("call reset() before render()")
        from er_env.render import render_panel

        img = render_panel(self)
        if self.render_mode == "rgb_array":
            return img
        self._show(img)
        return None

    def _show(self, img: np.ndarray) -> None:
        import cv2

        if self._window is False:
            return
        try:
            cv2.imshow("EventRadar", img[..., ::-1])
            cv2.waitKey(1)
            self._window = True
        except cv2.error:
            warnings.warn(
                "render_mode='human' needs an OpenCV build with a GUI (opencv-python, not "
                "-headless); rendering is skipped",
                RuntimeWarning,
                stacklevel=3,
            )
            self._window = False

    def close(self) -> None:
        if self._window:
            import cv2

            cv2.destroyWindow("EventRadar")
            self._window = None
        if self.recorder is not None:
            self.recorder.end()
        self.backend.close()
