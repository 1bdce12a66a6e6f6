"""Train CHG-LISTA on synthetic windows plus weak labels; writes the shipped weights.

The shipped files' recipes (v1: about 60 s on one core, its file frozen; v2: a few
seconds, bit for bit from the shipped v1)::

    python -m er_core.chg.train --config er_core/configs/chg/v1.yaml --out runs/chg_lista_v1.npz
    python -m er_core.chg.train --layers-from er_core/chg/weights/chg_lista_v1.npz \
        --out runs/chg_lista_v2.npz

(or ``eventradar train-verifier --out ...``). v2, the default, is v1's learned layers
under the current read-out (the local ratio against the recovered spectrum's own
reference bins, ``reference: own``) with recalibrated thresholds: trained from scratch
under that read-out, checkpoint selection keeps the untrained comb (step 0), while v1's
layers score higher under it on the same validation split. Beside the weights a JSON sidecar
(``<out>.json``) records the command, seeds, resolved config, loss and validation curve,
the selected step, the untrained comb's validation score, weak-label statistics, the
calibrated thresholds of every scorer and the weights file's sha256. The shipped v1 file is
frozen (it no longer retrains bit for bit on these machines; ``chg_lista_v1.json``,
``reproduce``); v2 rebuilds from it bit for bit.

What is learned: the per-layer steps alpha_k and thresholds theta_k and the per-line
dictionary perturbation B (D = normalize(D0 + Phi^T B)). Each step draws a batch of the
synthetic positives and hard negatives (:mod:`er_core.chg.synth`, levels cycled
easy / medium / medium / hard), batch / 8 pure tones and batch / 8 octave traps (strong
2 f0, real f0 and 3 f0, label f0) and batch / 16 weak-labelled windows.

Loss (per batch): ``L_freq + lambda_det L_det + lambda_d ||y - A x||^2 / M + lambda_s mean(r)``
where L_freq is a soft margin (temperature tau) over the local-ratio vector c: the best
bin within ``label_tolerance_bins`` of any true blade-pass frequency must beat the best
rival bin by 0.5 in log(1 + c) (positives only; unlike a cross-entropy it is not lowered
by zeroing the whole spectrum), and L_det is a logistic loss on log(max_j c_j) -
log(threshold) with the rotor / non-rotor label.

Design notes:
    *Selection.* Our first version shipped the last step and was worse than the untrained
    comb. Every ``validate_every`` steps the full verifier path (recovery + read-out) is
    scored on a held-out split (all levels plus tones and octave traps): score = mean of
    AP and frequency accuracy. The best checkpoint is kept, and step 0 (the analytic
    comb) is a candidate, so the shipped model is never worse than the comb on it.
    *Thresholds.* Each scorer's threshold is set at ``false_positive_rate`` (1 %) on 2400
    held-out hard negatives of all levels: a false-alarm operating point, which is what a
    detector budget is stated in (F1 on low-SNR splits drifts into the noise).
    *Weak labels* come from labelled windows (a target ROI plus a background ROI of the
    same window, as a bbox annotation provides): :func:`weak_label` accepts a frequency
    only when it has harmonic support, beats the local background and is stable across
    the two half windows; every rejection keeps its reason. Here the labelled windows are
    rendered by the project's generator (their true frequency is withheld from the
    labeler and used only to report the weak-label error rate); on a real labelled
    recording the same function applies unchanged. Training is seeded end to end (numpy
    Generator children via ``spawn``, ``torch.manual_seed``, one thread), so the command
    reproduces the file bit for bit.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from er_core.chg.config import ChgConfig, load_config
from er_core.chg.lista import ChgLista
from er_core.chg.synth import (
    SPECIALS,
    freq_correct,
    synth_counts,
    synth_events,
    synth_special_counts,
)
from er_core.config import to_mapping
from er_core.runrecord import run_record

REASONS = ("weak_evidence", "harmonic_ambiguity", "background_dominated", "unstable")


@dataclass(frozen=True)
class WeakLabel:
    """Outcome of the weak labeler for one labelled window."""

    accepted: bool
    freq_hz: float  # NaN when rejected
    reason: str  # "accepted" or one of REASONS


def weak_label(
    verifier,
    target_us: np.ndarray,
    background_us: np.ndarray,
    t0_us: int,
    window_us: int,
    *,
    ambiguity_ratio: float = 0.9,
    background_ratio: float = 0.5,
    stability_frac: float = 0.06,
    stability_hz: float = 8.0,
) -> WeakLabel:
    """Weak frequency label of a target ROI window, with a rejection reason.

    Args:
        verifier: a :class:`~er_core.chg.HarmonicVerifier` (the analytic comb by default
            in training; any scorer works).
        target_us: int64 timestamps of the target ROI [us].
        background_us: int64 timestamps of a nearby background region [us].
        t0_us, window_us: the window [us].

    Checks, in order: confidence >= threshold (else ``weak_evidence``); no group at 2f or
    f/2 with >= ``ambiguity_ratio`` of the winner's spectrum (``harmonic_ambiguity``);
    the background's local ratio at f below ``background_ratio`` x the target's
    (``background_dominated``); both half windows agree within max(stability_hz,
    stability_frac f) (``unstable``).
    """
    res = verifier.verify_events([target_us, background_us], t0_us, window_us)
    f, conf = float(res.freq_hz[0]), float(res.confidence[0])
    if not conf >= verifier.threshold:
        return WeakLabel(False, float("nan"), "weak_evidence")
    spec = res.spectrum[0]
    freqs = res.freqs_hz
    j = int(np.argmin(np.abs(freqs - f)))
    for g in (2.0 * f, 0.5 * f):
        if freqs[0] <= g <= freqs[-1]:
            k = int(np.argmin(np.abs(freqs - g)))
            if spec[max(k - 1, 0) : k + 2].max() >= ambiguity_ratio * spec[j]:
                return WeakLabel(False, float("nan"), "harmonic_ambiguity")
    bg_spec = res.spectrum[1]
    if bg_spec[max(j - 1, 0) : j + 2].max() >= background_ratio * spec[j]:
        return WeakLabel(False, float("nan"), "background_dominated")
    half = window_us // 2
    halves = verifier.verify_events([target_us, target_us], np.array([t0_us, t0_us + half]), half)
    tol = max(stability_hz, stability_frac * f)
    if not (np.all(np.isfinite(halves.freq_hz)) and np.all(np.abs(halves.freq_hz - f) <= tol)):
        return WeakLabel(False, float("nan"), "unstable")
    return WeakLabel(True, f, "accepted")


def make_weak_labels(cfg: ChgConfig, rng: np.random.Generator, n: int):
    """Labelled synthetic windows -> (counts (n_acc, N), freqs (n_acc, 4), stats dict)."""
    from er_core.chg.signal import bin_events
    from er_core.chg.verifier import HarmonicVerifier

    verifier = HarmonicVerifier("comb", config=cfg)
    tgt = synth_events(rng, n, cfg.window_us, difficulty="easy", negative_fraction=0.0)
    bg = synth_events(
        rng,
        n,
        cfg.window_us,
        difficulty="easy",
        negative_fraction=1.0,
        kinds=("rotor", "noise", "swell"),
    )
    reasons: Counter[str] = Counter()
    keep, labels = [], []
    wrong = 0
    for i in range(n):
        lab = weak_label(verifier, tgt.timestamps_us[i], bg.timestamps_us[i], 0, cfg.window_us)
        reasons[lab.reason] += 1
        if lab.accepted:
            keep.append(i)
            labels.append(lab.freq_hz)
            wrong += int(not freq_correct(np.array([lab.freq_hz]), tgt.freqs_hz[i : i + 1])[0])
    counts = bin_events([tgt.timestamps_us[i] for i in keep], 0, cfg.window_us, cfg.n_bins)
    freqs = np.full((len(keep), 4), np.nan)
    freqs[:, 0] = labels
    stats = {"windows": n, "reasons": dict(reasons), "accepted_wrong_vs_truth": wrong}
    return counts, freqs, stats


def target_mask(freqs_hz: np.ndarray, grid_hz: np.ndarray, tol_bins: int) -> np.ndarray:
    """(B, F) bool: grid bins within ``tol_bins`` of any label frequency."""
    step = grid_hz[1] - grid_hz[0]
    d = np.abs(grid_hz[None, None, :] - freqs_hz[:, :, None])  # (B, 4, F)
    hit = np.nan_to_num(d, nan=np.inf) <= (tol_bins + 0.5) * step
    return hit.any(axis=1)


def neutral_mask(freqs_hz: np.ndarray, grid_hz: np.ndarray, tol_bins: int) -> np.ndarray:
    """(B, F) bool: bins at 2f, 3f, f/2, f/3 of a label, left out of L_freq's rivals.

    The read-out resolves those (the strongest group of an octave trap is 2 f0), so the
    ratio vector is not pushed to suppress them.
    """
    rel = [target_mask(freqs_hz * m, grid_hz, tol_bins) for m in (2.0, 3.0, 0.5, 1.0 / 3.0)]
    return np.any(rel, axis=0)


def loss_terms(
    model: ChgLista,
    counts: torch.Tensor,
    is_rotor: torch.Tensor,
    mask: torch.Tensor,
    neutral: torch.Tensor | None = None,
) -> dict[str, torch.Tensor]:
    """The training loss terms for one batch."""
    cfg, tc = model.cfg, model.cfg.train
    out = model(counts)
    ratio, r = out["ratio"], out["r"]
    # L_freq: the best target bin must beat the best rival bin of the local-ratio vector
    # (a soft margin on log(1 + c)); collapsing the spectrum does not lower it
    logc = torch.log1p(ratio)
    rivals = ~mask if neutral is None else ~(mask | neutral)
    best_t = logc.masked_fill(~mask, -1e4).max(dim=1).values
    best_o = logc.masked_fill(~rivals, -1e4).max(dim=1).values
    pos = is_rotor & mask.any(dim=1)
    margin = torch.nn.functional.softplus((best_o - best_t + 0.5) / tc.softmax_temperature)
    l_freq = (margin[pos].mean() * tc.softmax_temperature) if pos.any() else logc.sum() * 0.0
    cmax = ratio.max(dim=1).values
    det_logit = (torch.log(cmax + 1e-6) - np.log(cfg.threshold)) / 0.25
    l_det = torch.nn.functional.binary_cross_entropy_with_logits(det_logit, is_rotor.float())
    resid = out["y"] - model.pool_lines(out["x"]) @ out["a"].T
    l_data = resid.square().sum(dim=1).mean() / cfg.m_sketch
    l_sparse = r.mean()
    total = l_freq + tc.lambda_det * l_det + tc.lambda_data * l_data + tc.lambda_sparse * l_sparse
    return {"total": total, "freq": l_freq, "det": l_det, "data": l_data, "sparse": l_sparse}


def fp_rate_threshold(conf: np.ndarray, label: np.ndarray, fp_rate: float) -> float:
    """Smallest threshold whose false-positive rate on the negatives is <= fp_rate.

    The detector cares about false alarms per window, so the operating point is set on
    the hard negatives (not F1, which on low-SNR splits drifts down into the noise).
    """
    neg = np.sort(conf[~label])
    if neg.size == 0:
        return float("inf")
    k = int(np.floor(fp_rate * neg.size))
    return float(np.nextafter(neg[neg.size - 1 - k], np.inf)) if k < neg.size else 0.0


def _polarity(cfg: ChgConfig) -> bool:
    """Whether cfg's read-out reads the signed channel (the harmonic one): its validation
    and calibration windows carry it (a "ratios" config draws the streams it always did)."""
    return cfg.readout == "harmonic"


def _signed_of(parts) -> np.ndarray | None:
    return None if parts[0].signed is None else np.concatenate([p.signed for p in parts])


def validation_split(cfg: ChgConfig, rng: np.random.Generator):
    """Held-out windows: (counts (V, N), is_rotor (V,), freqs (V, 4), signed (V, N) or
    None), all levels + traps."""
    pol = _polarity(cfg)
    parts = [
        synth_counts(rng, n, cfg.n_bins, cfg.window_us, difficulty=level, polarity=pol)
        for level, n in (("easy", 200), ("medium", 300), ("hard", 100))
    ]
    parts += [
        synth_special_counts(rng, 60, cfg.n_bins, cfg.window_us, k, polarity=pol) for k in SPECIALS
    ]
    counts = np.concatenate([p.counts for p in parts])
    is_rotor = np.concatenate([p.is_rotor for p in parts])
    freqs = np.concatenate([p.freqs_hz for p in parts])
    return counts, is_rotor, freqs, _signed_of(parts)


def validation_score(model: ChgLista, val) -> dict[str, float]:
    """AP (rotor vs hard negatives) and frequency accuracy of the full verifier path."""
    from er_core.chg.evaluate import average_precision
    from er_core.chg.verifier import HarmonicVerifier

    counts, is_rotor, freqs, signed = val
    res = HarmonicVerifier("chg", config=model.cfg, model=model).verify_counts(
        counts, signed=signed
    )
    ap = average_precision(res.confidence, is_rotor)
    acc = float(freq_correct(res.freq_hz[is_rotor], freqs[is_rotor]).mean())
    return {"ap": round(ap, 4), "freq_acc": round(acc, 4), "score": round(0.5 * (ap + acc), 4)}


def calibration_negatives(cfg: ChgConfig, rng: np.random.Generator, n: int = 2400):
    """Hard negatives of every level (n windows) for the false-positive operating point:
    (counts (n, N), signed (n, N) or None)."""
    parts = [
        synth_counts(
            rng,
            n // 3,
            cfg.n_bins,
            cfg.window_us,
            difficulty=lv,
            negative_fraction=1.0,
            polarity=_polarity(cfg),
        )
        for lv in ("easy", "medium", "hard")
    ]
    return np.concatenate([p.counts for p in parts]), _signed_of(parts)


# the scorers whose thresholds weights v1 / v2 carry (their files rebuild byte for byte)
RATIOS_SCORERS = ("chg", "comb", "cs", "fft", "count")


def calibrate_thresholds(model: ChgLista, cfg: ChgConfig, negatives, fp_rate: float) -> dict:
    """Per-scorer thresholds at ``fp_rate`` false positives on held-out hard negatives."""
    from er_core.chg.verifier import SCORERS, HarmonicVerifier

    counts, signed = negatives
    label = np.zeros(counts.shape[0], dtype=bool)
    out = {}
    for name in SCORERS if _polarity(cfg) else RATIOS_SCORERS:
        verifier = HarmonicVerifier(name, config=cfg, model=model)
        conf = verifier.verify_counts(counts, signed=signed).confidence
        out[name] = round(fp_rate_threshold(conf, label, fp_rate), 4)
    return out


def _training_batch(cfg: ChgConfig, rng: np.random.Generator, step: int):
    tc = cfg.train
    level = ("easy", "medium", "medium", "hard")[step % 4]
    main = synth_counts(
        rng,
        tc.batch,
        cfg.n_bins,
        cfg.window_us,
        difficulty=level,
        negative_fraction=tc.negative_fraction,
    )
    extra = [
        synth_special_counts(rng, tc.batch // 8, cfg.n_bins, cfg.window_us, k) for k in SPECIALS
    ]
    counts = np.concatenate([main.counts] + [e.counts for e in extra])
    freqs = np.concatenate([main.freqs_hz] + [e.freqs_hz for e in extra])
    is_rotor = np.concatenate([main.is_rotor] + [e.is_rotor for e in extra])
    return counts, freqs, is_rotor


def train(cfg: ChgConfig, log=print) -> tuple[ChgLista, dict]:
    """Run the seeded training with validation-based checkpoint selection.

    Returns (best model, record for the sidecar). The analytic comb (step 0) is a
    candidate checkpoint, so the shipped model is never worse than the untrained comb
    on the validation score.
    """
    tc = cfg.train
    torch.manual_seed(tc.seed)
    root = np.random.default_rng(tc.seed)
    rng_data, rng_weak, rng_val, rng_cal = root.spawn(4)
    model = ChgLista(cfg)
    val = validation_split(cfg, rng_val)
    weak_counts, weak_freqs, weak_stats = make_weak_labels(cfg, rng_weak, 96)
    log(f"weak labels: {weak_stats}")
    opt = torch.optim.Adam(
        [
            {"params": [model.alpha_raw, model.theta_raw], "lr": tc.lr},
            {"params": [model.dict_delta], "lr": tc.lr_dict},
        ]
    )
    grid = cfg.freqs_hz
    history = []
    best = comb = validation_score(model, val)
    best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    best_step = 0
    log(f"step    0 validation {best}")
    t_start = time.perf_counter()
    for step in range(1, tc.steps + 1):
        counts, freqs, is_rotor = _training_batch(cfg, rng_data, step)
        if weak_counts.shape[0]:
            pick = rng_data.integers(0, weak_counts.shape[0], max(tc.batch // 16, 1))
            counts = np.concatenate([counts, weak_counts[pick]])
            freqs = np.concatenate([freqs, weak_freqs[pick]])
            is_rotor = np.concatenate([is_rotor, np.ones(pick.size, dtype=bool)])
        mask = target_mask(freqs, grid, tc.label_tolerance_bins)
        neutral = (
            neutral_mask(freqs, grid, tc.label_tolerance_bins)
            if tc.neutral_harmonics
            else np.zeros_like(mask)
        )
        terms = loss_terms(
            model,
            torch.from_numpy(counts),
            torch.from_numpy(is_rotor),
            torch.from_numpy(mask),
            torch.from_numpy(neutral),
        )
        opt.zero_grad()
        terms["total"].backward()
        opt.step()
        if step % tc.validate_every == 0 or step == tc.steps:
            rec = {k: round(float(torch.as_tensor(v).detach()), 5) for k, v in terms.items()}
            rec.update(
                step=step, **{f"val_{k}": v for k, v in validation_score(model, val).items()}
            )
            history.append(rec)
            if rec["val_score"] > best["score"]:
                best = {k[4:]: v for k, v in rec.items() if k.startswith("val_")}
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
                best_step = step
            log(f"step {step:4d} " + " ".join(f"{k}={v}" for k, v in rec.items() if k != "step"))
    model.load_state_dict(best_state)
    record = _calibrated_record(
        model,
        cfg,
        rng_cal,
        seed=tc.seed,
        train_seconds=round(time.perf_counter() - t_start, 1),
        best_step=best_step,
        best_validation=best,
        comb_validation=comb,
        history=history,
        weak_labels=weak_stats,
    )
    return model, record


def _calibrated_record(model: ChgLista, cfg: ChgConfig, rng_cal, **fields) -> dict:
    """Sidecar record: ``fields``, then every scorer's threshold at the false-positive rate
    on the seeded held-out negatives, and the resolved layer schedule."""
    negatives = calibration_negatives(cfg, rng_cal)
    thresholds = calibrate_thresholds(model, cfg, negatives, cfg.train.false_positive_rate)
    with torch.no_grad():
        alphas, thetas = model.alphas(), model.thetas()
    return {
        **fields,
        "thresholds": thresholds,
        "alphas": [round(float(v), 6) for v in alphas],
        "thetas": [round(float(v), 6) for v in thetas],
    }


def recalibrate(weights: str | Path, cfg: ChgConfig, log=print) -> tuple[ChgLista, dict]:
    """The learned layers of ``weights`` under ``cfg``'s read-out, thresholds recalibrated.

    For a read-out change that leaves the recovery alone (weights v2 = v1's layers with
    the local ratio against the recovered spectrum's own reference bins): alpha_k,
    theta_k and B are copied, the validation score is recorded, and every scorer's
    threshold is set again at ``false_positive_rate`` on the same seeded held-out
    negatives :func:`train` uses. Geometry keys (grid, sketch, layers) must match.
    """
    src, meta = ChgLista.load(weights)
    model = ChgLista(cfg)
    if src.dict_delta.shape != model.dict_delta.shape or src.cfg.n_layers != cfg.n_layers:
        raise ValueError(f"{weights}: layers do not fit {cfg.n_layers=} and the grid of cfg")
    with torch.no_grad():
        for name in ("dict_delta", "alpha_raw", "theta_raw"):
            getattr(model, name).copy_(getattr(src, name))
    root = np.random.default_rng(cfg.train.seed)
    rng_val, rng_cal = root.spawn(4)[2:]
    val = validation_split(cfg, rng_val)
    score, comb = validation_score(model, val), validation_score(ChgLista(cfg), val)
    log(f"validation {score} (untrained comb {comb})")
    record = _calibrated_record(
        model,
        cfg,
        rng_cal,
        seed=cfg.train.seed,
        layers_from=Path(weights).name,
        layers_from_seed=meta.get("seed"),
        best_validation=score,
        comb_validation=comb,
    )
    return model, record


def main(argv: list[str] | None = None, prog: str = "python -m er_core.chg.train") -> int:
    """CLI: ``python -m er_core.chg.train --out PATH [--config YAML] [--steps N]`` (``prog``:
    the name it is called by, e.g. ``eventradar train-verifier``)."""
    from er_core.outputs import prepare_output_file

    parser = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n")[0])
    parser.add_argument(
        "--out", required=True, help="output weights (.npz); a .json sidecar goes beside it"
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing --out (the shipped weights included)",
    )
    parser.add_argument(
        "--config", default=None, help="YAML with a chg: section (default: packaged)"
    )
    parser.add_argument("--steps", type=int, default=None, help="override train.steps")
    parser.add_argument(
        "--layers-from",
        default=None,
        help="weights whose learned layers are kept: only recalibrate thresholds (no training)",
    )
    args = parser.parse_args(argv)
    try:
        out = prepare_output_file(args.out, overwrite=args.overwrite)
    except (FileExistsError, ValueError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    cfg = load_config(args.config) if args.config else ChgConfig.default()
    if args.steps is not None:
        cfg = cfg.replace(
            train=cfg.train.__class__(**{**to_mapping(cfg.train), "steps": args.steps})
        )
    t0 = time.perf_counter()
    model, record = recalibrate(args.layers_from, cfg) if args.layers_from else train(cfg)
    out.parent.mkdir(parents=True, exist_ok=True)
    record["total_seconds"] = round(time.perf_counter() - t0, 1)
    model.save(out, extra={"thresholds": record["thresholds"], "seed": cfg.train.seed})
    command = [*prog.split(), *(argv if argv is not None else sys.argv[1:])]
    sidecar = run_record(command, config=to_mapping(cfg), weights=out.name, **record)
    sidecar["sha256"] = hashlib.sha256(out.read_bytes()).hexdigest()  # of the weights file
    out.with_suffix(".json").write_text(json.dumps(sidecar, indent=1))
    print(
        f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB) and {out.with_suffix('.json').name} "
        f"in {record['total_seconds']} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
