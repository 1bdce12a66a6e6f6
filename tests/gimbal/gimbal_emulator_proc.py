"""The device emulator as a separate process (``eventradar gimbal-emulator --control``)
for the link tests, with its ground truth one JSON line away."""

from __future__ import annotations

import contextlib
import json
import os
import select
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]


class EmulatorProc:
    """``eventradar gimbal-emulator --protocol P --pty --link DIR/gimbal-P --control ...``."""

    def __init__(self, tmp: Path, protocol: str, *args: str) -> None:
        self.protocol = protocol
        link = tmp / f"gimbal-{protocol}"
        env = dict(
            os.environ,
            PYTHONPATH=os.pathsep.join([str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])]),
        )
        cmd = [
            sys.executable,
            "-m",
            "eventradar",
            "gimbal-emulator",
            "--protocol",
            protocol,
            "--pty",
            "--link",
            str(link),
            "--control",
            *args,
        ]
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=REPO
        )
        self.events: list[dict[str, Any]] = []
        first = self._line(60.0)
        self.port = first["port"]
        assert self.port == str(link), first

    def _line(self, timeout_s: float) -> dict[str, Any]:
        out = self.proc.stdout
        assert out is not None
        if not select.select([out], [], [], timeout_s)[0]:
            raise TimeoutError(f"the {self.protocol} emulator said nothing for {timeout_s} s")
        line = out.readline()
        if not line:
            raise RuntimeError(f"the {self.protocol} emulator exited ({self.proc.poll()})")
        return json.loads(line)

    def request(self, line: str) -> dict[str, Any]:
        """Send one control line; its answer (events met meanwhile go to ``events``)."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        while True:
            msg = self._line(10.0)
            if "event" not in msg:
                if "error" in msg:
                    raise ValueError(msg["error"])
                return msg
            self.events.append(msg)

    def truth(self) -> dict[str, Any]:
        return self.request("truth")

    def wait_event(self, name: str, timeout_s: float) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for e in self.events:
                if e["event"] == name:
                    self.events.remove(e)
                    return e
            self.truth()  # reads (and files) the events printed meanwhile
            time.sleep(0.05)
        raise TimeoutError(f"no {name!r} event within {timeout_s} s")

    def device_us(self, host_ns: float, truth: dict[str, Any]) -> float:
        """The device clock's exact reading at a host ``monotonic_ns``."""
        rate = 1 + truth["drift_ppm"] * 1e-6
        return truth["offset_us"] + (host_ns - truth["boot_ns"]) * 1e-3 * rate

    def close(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(OSError, TimeoutError, RuntimeError, ValueError):
                self.request("quit")
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
