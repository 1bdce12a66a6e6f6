"""The numpy float64 references and the torch inference path agree on small inputs."""

import numpy as np
import pytest
import torch
from chg_signals import N_BINS, pulse_rate, to_counts, tone_rate

from er_core.chg import HarmonicVerifier
from er_core.chg.config import ChgConfig
from er_core.chg.lista import ChgLista, lista_reference_np, prepare_torch
from er_core.chg.scoring import (
    Readout,
    dense_channels,
    line_energies_np,
    line_group_scores_np,
    readout_np,
    reference_matrix,
    reference_spectrum_np,
)
from er_core.chg.signal import prepare
from er_core.chg.sketch import sparse_binary_sketch
from er_core.chg.verifier import default_weights_path


def _counts():
    rng = np.random.default_rng(11)
    rows = [to_counts(tone_rate(173.0)), to_counts(pulse_rate(402.0, duty=0.4))]
    rows.append(rng.poisson(3.0, size=N_BINS).astype(float))
    rows.append(rng.poisson(to_counts(pulse_rate(95.0, peak_hz=9000.0, floor_hz=9000.0))))
    rows.append(to_counts(pulse_rate(150.0, duty=0.45, off_amp=0.9)))  # octave trap
    rows.append(to_counts(pulse_rate(120.0, duty=0.45, off_amp=0.9)))  # mains-locked
    return np.stack(rows).astype(np.float32)


def test_prepare_numpy_equals_torch():
    model = ChgLista(HarmonicVerifier.pretrained().config)
    c = _counts()
    z_np = prepare(c, model.basis.double().numpy(), model.cfg.mad_eps)
    z_t = prepare_torch(torch.from_numpy(c), model.basis, model.cfg.mad_eps).numpy()
    np.testing.assert_allclose(z_t, z_np, rtol=1e-4, atol=1e-4)


def test_lista_numpy_reference_equals_torch_module():
    # the reference runs the atom form (duplicated columns), torch the line form
    model, _ = ChgLista.load(default_weights_path())
    c = _counts()
    r_ref, d_ref, _, f_ref, c_ref = lista_reference_np(
        c.astype(np.float64), model.resolved(), model.cfg
    )
    fast = model.fast_path()
    r, d, _lines = fast.spectra(torch.from_numpy(c))
    scale = r_ref.max(axis=1, keepdims=True)
    np.testing.assert_allclose(r.numpy() / scale, r_ref / scale, atol=2e-3)
    np.testing.assert_allclose(d.numpy(), d_ref, rtol=1e-3, atol=1e-3)
    _, freq, conf = fast(torch.from_numpy(c))
    np.testing.assert_allclose(freq.numpy(), f_ref, rtol=1e-4, equal_nan=True)
    np.testing.assert_allclose(conf.numpy(), c_ref, rtol=2e-3, atol=1e-3)
    # and the differentiable training forward gives the same spectrum
    with torch.no_grad():
        slow = model(torch.from_numpy(c))["r"].numpy()
    np.testing.assert_allclose(slow / scale, r_ref / scale, atol=2e-3)


def test_readout_numpy_equals_torch():
    model = ChgLista(ChgConfig.default())
    tab = model.tables
    rng = np.random.default_rng(5)
    b = 6
    x = rng.normal(size=(b, ChgConfig.default().n_atoms)) * (
        rng.random((b, ChgConfig.default().n_atoms)) > 0.97
    )
    x[0] = 0.0  # a row without evidence
    z = rng.normal(size=(b, N_BINS))
    lines = line_energies_np(x, tab)
    r = line_group_scores_np(lines, tab)
    dense = dense_channels(z, None, tab)
    d = dense.d
    np.testing.assert_allclose(d, reference_spectrum_np(z, tab), rtol=1e-5)  # float32 rfft
    ratio_np, f_np, c_np = readout_np(r, d, lines, tab, dense)
    ro = Readout(tab).double()
    ro.freqs_hz = ro.freqs_hz.double()
    lines_t = ro.line_energies(torch.tensor(x))
    r_t = ro.line_group_scores(lines_t)
    # the torch tables are float32 buffers: agreement to float32 precision
    np.testing.assert_allclose(r_t.numpy(), r, rtol=1e-6, atol=2e-6)
    np.testing.assert_allclose(ro.reference_spectrum(torch.tensor(z)).numpy(), d, rtol=1e-5)
    ratio_t, f_t, c_t = ro(torch.tensor(r), torch.tensor(d), lines_t, dense)
    np.testing.assert_allclose(ratio_t.numpy(), ratio_np, rtol=1e-6)
    np.testing.assert_allclose(f_t.numpy(), f_np, equal_nan=True, rtol=1e-6)
    np.testing.assert_allclose(c_t.numpy(), c_np, rtol=1e-6)
    assert np.isnan(f_np[0]) and c_np[0] == 0.0


def test_reference_matrix_excludes_guard_and_averages():
    w = reference_matrix(30, 2, 3)
    np.testing.assert_allclose(w.sum(axis=0), 1.0)
    col = w[:, 15]
    assert np.all(col[13:18] == 0)  # j and its guard band
    assert np.count_nonzero(col) == 6


def test_sketch_is_balanced_binary_with_orthogonal_rows():
    phi = sparse_binary_sketch(400, 640, 1, seed=0)
    assert set(np.unique(phi)) == {0.0, 1.0}
    np.testing.assert_array_equal(phi.sum(axis=0), 1.0)  # one 1 per column
    assert set(np.unique(phi.sum(axis=1))) == {1.0, 2.0}  # 640 / 400 samples per row
    gram = phi @ phi.T
    np.testing.assert_array_equal(gram, np.diag(np.diag(gram)))  # no noise folding overlap
    phi4 = sparse_binary_sketch(200, 640, 4, seed=1)
    np.testing.assert_array_equal(phi4.sum(axis=0), 4.0)  # 4 distinct rows per column


def test_local_ratio_reference_is_the_recovered_spectrum_or_the_dense_one():
    """c_j = r_j / (mean of r over j's reference bins + floor) with ``reference: own``;
    the dense DFT spectrum d takes r's place in the denominator with ``dense`` (v1)."""
    import dataclasses

    from er_core.chg.scoring import Readout, local_ratio_np

    model = ChgLista(ChgConfig.default())
    tab = model.tables
    assert tab.own_reference
    f = tab.freqs_hz.size
    r = np.full((1, f), 0.2)
    r[0, 50] = 3.0  # a line on a flat recovered floor
    d = np.full((1, f), 1.0)  # a dense spectrum 5x higher around it
    own = 3.0 / (0.2 + tab.floor)
    dense = 3.0 / (1.0 + tab.floor)
    assert local_ratio_np(r, r, tab.ref_w, tab.floor)[0, 50] == pytest.approx(own)
    got = Readout(tab).ratio(
        torch.tensor(r, dtype=torch.float32), torch.tensor(d, dtype=torch.float32)
    )
    assert float(got[0, 50]) == pytest.approx(own, rel=1e-5)
    v1 = Readout(dataclasses.replace(tab, own_reference=False))
    got = v1.ratio(torch.tensor(r, dtype=torch.float32), torch.tensor(d, dtype=torch.float32))
    assert float(got[0, 50]) == pytest.approx(dense, rel=1e-5)


def test_weights_v1_keep_their_dense_read_out_and_v2_recalibrates_the_same_layers():
    from er_core.chg.config import config_from_mapping
    from er_core.config import to_mapping

    legacy = {k: v for k, v in to_mapping(ChgConfig.default()).items() if k != "reference"}
    assert config_from_mapping(legacy).reference == "dense"
    weights = default_weights_path()
    v1, _ = ChgLista.load(weights.parent / "chg_lista_v1.npz")
    v2, meta = ChgLista.load(weights.parent / "chg_lista_v2.npz")
    v3, meta3 = ChgLista.load(weights)
    assert weights.name == "chg_lista_v3.npz"
    assert (v1.cfg.reference, v2.cfg.reference, v3.cfg.reference) == ("dense", "own", "own")
    # the read-out is chosen by the weights' config: v1 / v2 keep the ratios
    assert (v1.cfg.readout, v2.cfg.readout, v3.cfg.readout) == ("ratios", "ratios", "harmonic")
    for name in ("dict_delta", "alpha_raw", "theta_raw"):
        assert torch.equal(getattr(v1, name), getattr(v2, name))
        assert torch.equal(getattr(v1, name), getattr(v3, name))
    assert meta["thresholds"]["chg"] != 3.6155  # recalibrated for the new read-out
    assert meta3["thresholds"]["chg"] != meta["thresholds"]["chg"]
