"""Training pieces: the weak labeler on hand-built cases, label masks, loss, reproducibility."""

import json

import numpy as np
import pytest
import torch
from chg_signals import N_BINS, SUB, WINDOW_US, events_from_rate, pulse_rate, tone_rate

from er_core.chg import ChgConfig, HarmonicVerifier
from er_core.chg.lista import ChgLista
from er_core.chg.train import loss_terms, neutral_mask, target_mask, weak_label
from er_core.chg.verifier import default_weights_path


@pytest.fixture(scope="module")
def comb():
    return HarmonicVerifier("comb")


def _noise(rng, rate_hz=20_000.0):
    return events_from_rate(rng, np.full(N_BINS * SUB, rate_hz))


def test_weak_label_accepts_a_clean_rotor_window(comb):
    rng = np.random.default_rng(21)
    target = events_from_rate(rng, pulse_rate(250.0, duty=0.3, off_amp=0.5, peak_hz=30_000.0))
    lab = weak_label(comb, target, _noise(rng), 0, WINDOW_US)
    assert lab.accepted and lab.reason == "accepted"
    assert abs(lab.freq_hz - 250.0) <= 0.03 * 250.0


def test_weak_label_rejects_noise_as_weak_evidence(comb):
    rng = np.random.default_rng(22)
    lab = weak_label(comb, _noise(rng), _noise(rng), 0, WINDOW_US)
    assert not lab.accepted and lab.reason == "weak_evidence" and np.isnan(lab.freq_hz)


def test_weak_label_rejects_background_dominated(comb):
    rng = np.random.default_rng(23)
    rate = pulse_rate(250.0, duty=0.3, off_amp=0.5, peak_hz=30_000.0)
    # the background region carries the same periodicity (a scene-wide flicker, say)
    lab = weak_label(comb, events_from_rate(rng, rate), events_from_rate(rng, rate), 0, WINDOW_US)
    assert not lab.accepted and lab.reason == "background_dominated"


def test_weak_label_rejects_unstable_frequency(comb):
    rng = np.random.default_rng(24)
    first = events_from_rate(rng, tone_rate(200.0, mean_hz=40_000.0))
    second = events_from_rate(rng, tone_rate(320.0, mean_hz=40_000.0))
    # first half at 200 Hz, second half at 320 Hz: no single stable fundamental
    target = np.concatenate([first[first < WINDOW_US // 2], second[second >= WINDOW_US // 2]])
    lab = weak_label(comb, target, _noise(rng), 0, WINDOW_US)
    assert not lab.accepted
    assert lab.reason in ("unstable", "harmonic_ambiguity")


def test_target_mask_marks_label_bins():
    grid = 40.0 + 3.0 * np.arange(10)
    mask = target_mask(np.array([[49.0, np.nan, np.nan, np.nan]]), grid, 1)
    assert np.flatnonzero(mask[0]).tolist() == [2, 3, 4]


def test_loss_is_finite_and_backpropagates():
    cfg = ChgConfig.default()
    model = ChgLista(cfg)
    rng = np.random.default_rng(1)
    counts = rng.poisson(2.0, size=(4, cfg.n_bins)).astype(np.float32)
    counts[0] = 0.0  # an empty window must not produce NaN gradients
    freqs = np.full((4, 4), np.nan)
    freqs[1:3, 0] = [150.0, 400.0]
    is_rotor = np.array([False, True, True, False])
    mask = target_mask(freqs, cfg.freqs_hz, 1)
    terms = loss_terms(
        model, torch.from_numpy(counts), torch.from_numpy(is_rotor), torch.from_numpy(mask)
    )
    terms["total"].backward()
    for p in (model.alpha_raw, model.theta_raw, model.dict_delta):
        assert p.grad is not None and torch.isfinite(p.grad).all()


def test_shipped_weights_are_small_and_documented():
    path = default_weights_path()
    assert path.stat().st_size < 2_000_000
    side = json.loads(path.with_suffix(".json").read_text())
    assert " ".join(side["command"]) == (
        "python -m er_core.chg.train --layers-from er_core/chg/weights/chg_lista_v1.npz "
        "--out er_core/chg/weights/chg_lista_v3.npz"
    )
    v1 = json.loads((path.parent / "chg_lista_v1.json").read_text())
    assert v1["command"] == "python -m er_core.chg.train --out er_core/chg/weights/chg_lista_v1.npz"
    assert v1["config"]["threshold"] == 1.0 and "reference" not in v1["config"]  # dense read-out
    assert side["seed"] == 0
    assert side["weights"] == path.name
    # selection on the validation split: never worse than the untrained comb (step 0)
    assert side["best_validation"]["score"] >= side["comb_validation"]["score"]


def test_neutral_mask_marks_octave_and_subharmonics():
    grid = 40.0 + 4.0 * np.arange(191)
    mask = neutral_mask(np.array([[100.0, np.nan, np.nan, np.nan]]), grid, 0)
    # 2f, 3f on the grid; f/2 = 50 Hz is 2 Hz from 48 and 52; f/3 lies below the grid
    assert set(grid[mask[0]].tolist()) == {200.0, 300.0, 48.0, 52.0}


def test_save_load_roundtrip(tmp_path):
    cfg = ChgConfig.default()
    model = ChgLista(cfg)
    with torch.no_grad():
        model.theta_raw += 0.3
        model.dict_delta.normal_(generator=torch.Generator().manual_seed(0))
    model.save(tmp_path / "m.npz")
    again, _ = ChgLista.load(tmp_path / "m.npz")
    for a, b in zip(model.parameters(), again.parameters(), strict=True):
        torch.testing.assert_close(a, b)
    torch.testing.assert_close(model.phi, again.phi)
