"""A scan policy on a real gimbal, in real time: :func:`drive` of a :class:`DriveConfig`
(``eventradar drive --protocol gbl1 --port URL --policy P --source sim --duration 60s``).

The env's ``gimbal`` backend (``er_env.gimbal_backend``) connects to the device, the event
source gives the events (``sim``: the synthetic world rendered for the attitude the gimbal
reports; ``replay:REC``; ``camera:...``), and the detector and the policy run on 100 ms
windows. One status line on the terminal, refreshed every window: time, the per-sector tally
(detected / watched drones, where the source knows the truth), confirmed tracks, link health
and round trip, CRC errors, the window's lateness and the windows skipped so far. Late
windows are skipped, never queued (the backend's rule). Ctrl-C or SIGTERM parks (or
relaxes, ``--shutdown``) the gimbal, closes the port and the recording and says what was
kept. Outputs:

* ``--record DIR``: the session as a recording (``DIR/episode_0000``: events, the gimbal
  feedback as poses, labels and truth where the source has them, commands, detections) that
  the replay backend replays (``eventradar replay DIR/episode_0000``);
* ``--out DIR``: ``run.yaml`` (command, versions, config) with the windows run and skipped,
  per-window processing time and lateness percentiles, and the stop reason.
"""

from __future__ import annotations

import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.records import write_record


@dataclass(frozen=True)
class DriveConfig:
    """One drive session.

    Args:
        protocol: ``gbl1`` or ``mavlink``.
        port: the device (path or pyserial URL).
        policy: a policy spec (:mod:`agents.policies`).
        source: ``sim``, ``replay:REC`` or ``camera:PLUGIN[:DEVICE]``.
        env_config: the env config (sectors, detector, action type).
        duration_s: how long to drive [s].
        record: where to write the session's recording (None: not recorded).
        out: where to write ``run.yaml``.
        binning: sim source: camera binning (0: the scenario's 1280x720).
        shutdown: ``park`` or ``relax`` at the end, on Ctrl-C and SIGTERM.
        seed: the episode seed (the sim source's scene and drones; a sampling policy).
        limits: host limits ``{"yaw_deg": [lo, hi], "pitch_deg": [...], "max_rate_deg_s": r}``.
        source_options: further options of the source (``hfov_deg``, ``crop``).
    """

    protocol: str
    port: str
    policy: str
    source: str = "sim"
    env_config: str = "scan"
    duration_s: float = 60.0
    record: Path | None = None
    out: Path = Path("out/drive")
    binning: int = 0
    shutdown: str = "park"
    seed: int = 0
    limits: dict[str, Any] | None = None
    source_options: dict[str, Any] | None = None
    quiet: bool = False

    def __post_init__(self) -> None:
        if self.protocol not in ("gbl1", "mavlink"):
            raise ValueError(f"protocol={self.protocol!r} must be gbl1 or mavlink")
        if not self.duration_s > 0:
            raise ValueError(f"duration_s={self.duration_s} must be > 0")
        if self.shutdown not in ("park", "relax"):
            raise ValueError(f"shutdown={self.shutdown!r} must be park or relax")
        object.__setattr__(self, "out", Path(self.out))
        if self.record is not None:
            object.__setattr__(self, "record", Path(self.record))


def status_line(t_s: float, info: dict[str, Any], tracks: int) -> str:
    """The terminal's one line of a window."""
    link = info["link"]
    tally = " ".join(
        f"{name} {len(s['latencies_s'])}/{len(s['latencies_s']) + s['pending']}"
        for name, s in info["sectors"].items()
        if name != "unsectored" or s["latencies_s"] or s["pending"]
    )
    health = "ok" if link["healthy"] else link["reason"]
    return (
        f"t {t_s:6.1f} s | {tally} | tracks {tracks} | link {health} "
        f"rtt {link['rtt_s'] * 1e3:.2f} ms crc {link['crc_errors']} | "
        f"late {link['late_ms']:5.1f} ms skipped {link['skipped_windows']}"
    )


def _percentiles(x: list[float]) -> dict[str, float]:
    if not x:
        return {}
    p = np.percentile(np.asarray(x) * 1e3, [50, 90, 99, 100])
    return {k: round(float(v), 2) for k, v in zip(("p50", "p90", "p99", "max"), p, strict=True)}


def _make_env(cfg: DriveConfig, link: Any) -> Any:
    from er_env import ScanEnv

    return ScanEnv(
        cfg.env_config,
        backend="gimbal",
        binning=cfg.binning,
        link=link,
        source=cfg.source,
        record_to=cfg.record,
        **(cfg.source_options or {}),
    )


def _loop(cfg: DriveConfig, env: Any, policy: Any, log: dict[str, Any]) -> None:
    obs, _ = env.reset(seed=cfg.seed)
    t_start = time.monotonic()
    while time.monotonic() - t_start < cfg.duration_s:
        t0 = time.perf_counter()
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, _, truncated, info = env.step(action)
        # processing: the step's wall time less the wait for its window to end
        log["process_s"].append(time.perf_counter() - t0 - info["link"]["wait_ms"] * 1e-3)
        log["late_s"].append(info["link"]["late_ms"] * 1e-3)
        log["windows"] += 1
        log["skipped"] = info["link"]["skipped_windows"]
        if not cfg.quiet:
            line = status_line(info["t_us"] * 1e-6, info, env.unwrapped.task.confirmed_tracks)
            print("\r" + line, end="", file=sys.stderr, flush=True)
        if truncated:
            log["stop"] = info.get("stop", "truncated")
            return
    log["stop"] = f"duration {cfg.duration_s} s"


def drive(cfg: DriveConfig, command: Sequence[str] = ()) -> dict[str, Any]:
    """Drive the gimbal with the policy for ``cfg.duration_s`` (see the module docstring).

    Returns:
        The run record, as written to ``run.yaml``.
    """
    import torch

    from agents.policies import load_policy
    from er_core.gimbal import LinkSettings, open_link
    from er_env.gimbal_backend import joint_limits

    torch.set_num_threads(1)
    config = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(cfg).items()}
    write_record(cfg.out, command, cfg, config=config, seeds=[cfg.seed])
    log: dict[str, Any] = {"windows": 0, "skipped": 0, "process_s": [], "late_s": [], "stop": ""}
    settings = LinkSettings(shutdown=cfg.shutdown)
    link = open_link(cfg.protocol, cfg.port, limits=joint_limits(cfg.limits), settings=settings)
    env = None
    # Ctrl-C and SIGTERM end the session the same way, even where SIGINT was ignored at
    # start (a background job of a non-interactive shell inherits it ignored)
    previous = {
        sig: signal.signal(sig, _raise_interrupt) for sig in (signal.SIGINT, signal.SIGTERM)
    }
    try:  # from here on, whatever stops the session, the link is closed (parked)
        link.connect()
        env = _make_env(cfg, link)
        policy = load_policy(cfg.policy, env, seed=cfg.seed)
        _loop(cfg, env, policy, log)
    except KeyboardInterrupt:
        log["stop"] = "interrupted (Ctrl-C or SIGTERM)"
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if env is not None:
            env.close()  # ends the recording, parks or relaxes, closes the port
        else:
            link.close()
    recorder = env.unwrapped.recorder if env is not None else None
    written = recorder.written if recorder is not None else []
    if not cfg.quiet:
        kept = f"; recording {written[0]}" if written else ""
        print(f"\nstopped: {log['stop']}; {log['windows']} windows{kept}", file=sys.stderr)
    return write_record(
        cfg.out, command, cfg, config=config, seeds=[cfg.seed],
        windows=log["windows"], skipped_windows=log["skipped"], stop=log["stop"],
        process_ms=_percentiles(log["process_s"]), late_ms=_percentiles(log["late_s"]),
        recording=[str(p) for p in written],
    )  # fmt: skip


def _raise_interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt
