"""``eventradar gimbal-emulator``: listed, its errors named; the MAVLink link's install hint;
an unknown protocol and an unreachable port refused with their names."""

from __future__ import annotations

import sys

import pytest

from er_core.gimbal import LinkError, open_link
from er_core.gimbal.mavlink import import_mavlink
from eventradar import cli


def test_the_command_is_listed(capsys):
    assert cli.main(["--help"]) == 0
    assert "gimbal-emulator" in capsys.readouterr().out


def test_bad_fault_values_are_named(capsys):
    assert cli.main(["gimbal-emulator", "--protocol", "gbl1", "--pty", "--crc-flip", "2"]) == 2
    assert "crc_flip=2.0 must be a probability in [0, 1]" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["gimbal-emulator", "--protocol", "gbl1", "--pty", "--stall", "soon"])
    assert "must be AT:FOR in seconds" in capsys.readouterr().err


def test_mavlink_without_pymavlink_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pymavlink.dialects.v20.common", None)
    monkeypatch.setitem(sys.modules, "pymavlink.dialects.v20", None)
    with pytest.raises(ImportError, match=r"pip install 'eventradar\[mavlink\]'"):
        import_mavlink()
    with pytest.raises(ImportError, match="needs pymavlink"):
        open_link("mavlink", "loop://")


def test_unknown_protocol_and_missing_port_are_refused(tmp_path):
    with pytest.raises(
        ValueError, match=r"protocol='simplebgc' is not one of \['gbl1', 'mavlink'\]"
    ):
        open_link("simplebgc", "loop://")
    link = open_link("gbl1", str(tmp_path / "no-such-tty"))
    with pytest.raises(LinkError, match="cannot open gimbal port"):
        link.connect()


def test_a_port_with_no_device_times_out_with_a_clear_error():
    """``loop://`` echoes the host's own frames: INFO requests come back, never an INFO."""
    from er_core.gimbal import LinkSettings

    link = open_link("gbl1", "loop://", settings=LinkSettings(connect_timeout_s=0.5))
    with pytest.raises(LinkError, match=r"no INFO from a gbl1 gimbal on 'loop://' within 0.5 s"):
        link.connect()
    assert link.health().reason == "closed"
