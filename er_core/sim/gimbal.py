"""Gimbal model: a rate- and acceleration-limited yaw/pitch drive with a settling response,
joint limits, encoder noise and feedback at a fixed rate.

Each axis runs a time-optimal (bang-bang, rate-capped) reference generator toward the
commanded angle; the joint follows the reference through a second-order settling response
``y'' = w^2 (r - y) - 2 zeta w y'`` (the closed loop of a direct-drive motor: small lag,
a few percent overshoot at zeta 0.7). The true joint angles drive the event generator;
the *feedback* (what the pipeline sees) is the true angle plus Gaussian encoder noise,
quantised to the encoder resolution, sampled at ``feedback_hz`` on the camera clock.

Design notes: the axes integrate at ``_INNER`` steps per feedback sample in a small numba
loop (2 axes x 100 samples x 10 steps per 100 ms window costs a few microseconds); the
same function runs as plain Python (``track_axis.py_func``) as the test reference.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from er_core.pose import PoseTrack
from er_core.sim.config import GimbalConfig

_INNER = 10  # integration steps per feedback sample


@numba.njit(cache=True, nogil=True)
def track_axis(
    state: np.ndarray,  # (4,) float64: reference r, reference rate rv, joint y, joint rate yv
    target: float,  # commanded angle [rad]
    vmax: float,  # rate cap [rad/s]
    amax: float,  # acceleration cap [rad/s^2]
    w: float,  # settling natural frequency [rad/s]
    zeta: float,  # damping ratio
    dt: float,  # feedback period [s]
    n: int,  # samples to produce
    out: np.ndarray,  # (n,) joint angle at the end of each sample period [rad]
) -> None:
    r, rv, y, yv = state[0], state[1], state[2], state[3]
    h = dt / _INNER
    for i in range(n):
        for _ in range(_INNER):
            e = target - r
            stop = rv * rv / (2.0 * amax)
            if abs(e) < 1e-12 and abs(rv) < amax * h:
                r, rv = target, 0.0
            else:
                sgn = 1.0 if e > 0 else -1.0
                # brake when the stopping distance reaches the remaining distance
                if rv * sgn > 0 and stop >= abs(e):
                    a = -sgn * min(amax, rv * rv / (2.0 * max(abs(e), 1e-15)))
                else:
                    a = sgn * amax
                rv_new = min(max(rv + a * h, -vmax), vmax)
                r_new = r + 0.5 * (rv + rv_new) * h
                if (target - r_new) * sgn <= 0:  # arrived (or overshot): clamp
                    r_new, rv_new = target, 0.0
                r, rv = r_new, rv_new
            ya = w * w * (r - y) - 2.0 * zeta * w * yv
            yv += ya * h
            y += yv * h
        out[i] = y
    state[0], state[1], state[2], state[3] = r, rv, y, yv


class GimbalModel:
    """Two-axis gimbal driven by angle commands; produces true angles and feedback.

    Args:
        cfg: limits, dynamics, encoder.
        rng: source of encoder noise.
    """

    def __init__(self, cfg: GimbalConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.period_us = round(1e6 / cfg.feedback_hz)
        self.w = 2 * math.pi * cfg.settle_hz
        self.amax = math.radians(cfg.max_accel_deg_s2)
        self.vmax = math.radians(cfg.max_rate_deg_s)
        self.limits = np.radians([cfg.yaw_limits_deg, cfg.pitch_limits_deg])  # (2, 2)
        self.quantum_rad = 2 * math.pi / 2**cfg.encoder_bits
        self.reset()

    def reset(self, yaw_rad: float | None = None, pitch_rad: float | None = None) -> None:
        """At rest at the initial attitude (or the one given)."""
        yaw = math.radians(self.cfg.initial_yaw_deg) if yaw_rad is None else yaw_rad
        pitch = math.radians(self.cfg.initial_pitch_deg) if pitch_rad is None else pitch_rad
        yaw, pitch = self._clip(yaw, pitch)
        self.state = np.array([[yaw, 0.0, yaw, 0.0], [pitch, 0.0, pitch, 0.0]])  # (2, 4)
        self.target = np.array([yaw, pitch])
        self.rate_cap = np.array([self.vmax, self.vmax])
        self.angles = np.array([yaw, pitch])  # true joint angles now [rad]
        self.feedback = self._read(self.angles[None, :])[0]

    def _clip(self, yaw: float, pitch: float) -> tuple[float, float]:
        return (
            float(np.clip(yaw, *self.limits[0])),
            float(np.clip(pitch, *self.limits[1])),
        )

    def command(self, yaw_rad: float, pitch_rad: float, rate_rad_s: float | None = None) -> None:
        """Set the target attitude (clipped to the joint limits) and an optional rate cap."""
        if not (math.isfinite(yaw_rad) and math.isfinite(pitch_rad)):
            raise ValueError(f"gimbal command must be finite, got {yaw_rad=}, {pitch_rad=}")
        if rate_rad_s is not None and not rate_rad_s > 0:
            raise ValueError(f"{rate_rad_s=} must be > 0")
        self.target = np.array(self._clip(yaw_rad, pitch_rad))
        cap = self.vmax if rate_rad_s is None else min(rate_rad_s, self.vmax)
        self.rate_cap = np.array([cap, cap])

    @property
    def at_rest(self) -> bool:
        """Reference and joint settled on the target (within 1e-9 rad, 1e-9 rad/s)."""
        s = self.state
        return bool(
            np.all(np.abs(s[:, 0] - self.target) < 1e-12)
            and np.all(np.abs(s[:, 1]) < 1e-12)
            and np.all(np.abs(s[:, 2] - self.target) < 1e-9)
            and np.all(np.abs(s[:, 3]) < 1e-9)
        )

    def advance(self, n: int) -> np.ndarray:
        """Run ``n`` feedback periods; returns (n + 1, 2) true [yaw, pitch] at the sample
        instants, the first row being the current angles [rad]."""
        out = np.empty((n + 1, 2))
        out[0] = self.angles
        if self.at_rest:
            out[1:] = self.state[:, 2]
        else:
            dt = self.period_us * 1e-6
            col = np.empty(n)
            for ax in range(2):
                track_axis(
                    self.state[ax], float(self.target[ax]), float(self.rate_cap[ax]),
                    self.amax, self.w, self.cfg.settle_damping, dt, n, col,
                )  # fmt: skip
                out[1:, ax] = col
        self.angles = out[-1].copy()
        return out

    def _read(self, true_rad: np.ndarray) -> np.ndarray:
        """Encoder reading of (m, 2) true angles: noise, then quantisation."""
        noisy = true_rad + self.rng.normal(0.0, self.cfg.encoder_noise_urad * 1e-6, true_rad.shape)
        return np.round(noisy / self.quantum_rad) * self.quantum_rad

    def feedback_samples(self, true_rad: np.ndarray) -> np.ndarray:
        """(n + 1, 2) feedback for the rows of :meth:`advance`; row 0 repeats the last
        reading so consecutive windows share their boundary sample."""
        fb = np.empty_like(true_rad)
        fb[0] = self.feedback
        fb[1:] = self._read(true_rad[1:])
        self.feedback = fb[-1].copy()
        return fb


def pose_track(t_us: np.ndarray, angles_rad: np.ndarray) -> PoseTrack:
    """PoseTrack of (n, 2) yaw/pitch samples at ``t_us``."""
    return PoseTrack.from_gimbal(t_us, angles_rad[:, 0], angles_rad[:, 1])


class FollowedGimbal:
    """A gimbal whose attitude comes from outside (a real or emulated device's reports):
    the world renders the events for the attitude the device *reports*, so a gimbal can be
    tested in closed loop without a camera (hardware in the loop).

    Before each ``SyntheticWorld.step`` call :meth:`follow` with the window's attitudes at
    the world's feedback instants; the reported attitude is both the true one (it drives
    the events) and the feedback (the device's encoders already carry their own noise).
    """

    def __init__(self, period_us: int, yaw_rad: float, pitch_rad: float) -> None:
        self.period_us = int(period_us)
        self.angles = np.array([yaw_rad, pitch_rad], dtype=np.float64)
        self.feedback = self.angles.copy()
        self._next: np.ndarray | None = None

    def follow(self, angles_rad: np.ndarray) -> None:
        """(n + 1, 2) yaw, pitch [rad] at the next window's feedback instants t0..t1."""
        a = np.asarray(angles_rad, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
            raise ValueError(f"angles_rad: expected finite (n + 1, 2) yaw/pitch, got {a.shape}")
        self._next = a

    def command(self, yaw_rad: float, pitch_rad: float, rate_rad_s: float | None = None) -> None:
        """Commands go to the device, not here."""

    def advance(self, n: int) -> np.ndarray:
        if self._next is None or self._next.shape[0] != n + 1:
            got = None if self._next is None else self._next.shape[0]
            raise RuntimeError(f"follow() {n + 1} attitudes before the window (got {got})")
        out, self._next = self._next, None
        self.angles = out[-1].copy()
        return out

    def feedback_samples(self, true_rad: np.ndarray) -> np.ndarray:
        self.feedback = true_rad[-1].copy()
        return true_rad.copy()
