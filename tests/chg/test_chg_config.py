"""ChgConfig: validation messages and the default geometry."""

from pathlib import Path

import pytest

from er_core.chg.config import ChgConfig
from er_core.config import ConfigError, from_mapping, to_mapping

YAML = Path(__file__).resolve().parents[2] / "er_core" / "configs" / "pipeline" / "default.yaml"


def test_unknown_key_names_dotted_path():
    data = to_mapping(ChgConfig.default())
    data["train"]["stepz"] = 3
    with pytest.raises(ConfigError, match=r"chg\.train\.stepz: unknown key"):
        from_mapping(ChgConfig, data, "chg")


def test_nyquist_guard():
    with pytest.raises(ValueError, match=r"highest harmonic 2400 Hz must stay below 0.9 x Nyquist"):
        ChgConfig.default().replace(n_bins=480)


def test_default_geometry_and_flops():
    cfg = ChgConfig.default()
    assert (cfg.n_bins, cfg.m_sketch, cfg.n_layers, cfg.f_step_hz) == (640, 400, 6, 4.0)
    assert cfg.freqs_hz[0] == 40.0 and cfg.freqs_hz[-1] == 800.0
    assert cfg.n_freqs == 191 and cfg.n_atoms == cfg.n_freqs * 6
    assert cfg.n_lines == 392  # 573 atom pairs share 392 distinct lines h f_j
    assert 3 * cfg.f_max_hz < 0.8 * cfg.fs_hz / 2  # 3 f_max well under Nyquist
    # sketch 2NM + first layer 2M(2L) + 5 layers 4M(2L) = 7.4 MFLOP, plus the read-out
    core = 2 * 640 * 400 + 2 * 400 * 784 + 5 * 4 * 400 * 784
    assert core <= cfg.flops_per_window < 1.05 * core


def test_score_eps_must_be_positive():
    with pytest.raises(ValueError, match=r"self.score_eps=0.0 must be > 0"):
        ChgConfig.default().replace(score_eps=0.0)
