"""Synthetic ROI event trains: rotor positives and hard negatives, for training and evaluation.

A window is an inhomogeneous Poisson process with rate lambda(t) [events/s]. Positives are
the pulse trains of 1-4 rotors with close blade-pass frequencies (BPF 90-800 Hz), 1-3
blades, two edge pulses per blade pass (ON edge, then a weaker OFF edge a duty fraction
later, so the 2f line is often stronger than f), missing cycles, timing jitter, slow
frequency drift, background noise with a slow ramp and, sometimes, a swept-edge burst.
Negatives are pure noise, kites (5-25 Hz), bird wing beats (3-14 Hz, sharp, with
harmonics), a swept edge burst, slow rate swells and 100/120 Hz mains flicker (labelled
non-rotor). ``difficulty`` in {"easy", "medium", "hard"} picks a :class:`Level`: signal
and background counts, number of rotors, missing-cycle, jitter and drift ranges. The
levels were recalibrated so that every spectral method separates "easy" well (AP 0.8-0.9
with all negatives) while "hard" (60-200 target events in 800-3000 background events,
2-4 rotors) is close to chance for all of them. :func:`synth_special_counts` adds pure
tones and octave traps (labelled positives that pin the fundamental).

Design notes:
    Counts are drawn per fine sub-bin from the rate integrated by a midpoint rule, so the
    count path (training, :func:`synth_counts`) and the event path (:func:`synth_events`,
    timestamps uniform inside 10 us sub-bins) come from the same rate model. The label of
    a positive is the set of its rotors' BPFs; a frequency estimate is right when it lies
    within max(2 Hz, 3 %) of any of them (:func:`freq_correct`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("rotor", "noise", "kite", "bird", "edge", "swell", "mains")


@dataclass(frozen=True)
class Level:
    """One difficulty level of the synthetic split."""

    signal_events: tuple[float, float]  # target events per window (log-uniform)
    background_events: tuple[float, float]  # background events per window (uniform)
    rotor_probs: tuple[float, float, float, float]  # P(1, 2, 3, 4 rotors)
    max_missing: float  # missing-cycle probability drawn in [0, max]
    max_jitter: float  # timing jitter std drawn in [0, max] [cycles]
    max_chirp: float  # relative BPF drift over the window drawn in [-max, max]


# easy: clear trains (one or two rotors, few missing cycles) well above the background;
# hard: weak trains of 2-4 rotors, many missing cycles and jitter, in a dense background
DIFFICULTY = {
    "easy": Level((500.0, 1500.0), (0.0, 500.0), (0.6, 0.4, 0.0, 0.0), 0.1, 0.02, 0.003),
    "medium": Level((150.0, 500.0), (300.0, 1500.0), (0.3, 0.3, 0.2, 0.2), 0.25, 0.04, 0.006),
    "hard": Level((60.0, 200.0), (800.0, 3000.0), (0.1, 0.3, 0.3, 0.3), 0.4, 0.06, 0.01),
}
MAX_ROTORS = 4


@dataclass(frozen=True)
class SynthBatch:
    """A batch of synthetic windows."""

    counts: np.ndarray | None  # (B, N) float32 (count path) or None (event path)
    timestamps_us: list[np.ndarray] | None  # B int64 arrays (event path) or None
    is_rotor: np.ndarray  # (B,) bool
    freqs_hz: np.ndarray  # (B, 4) rotor BPFs [Hz], NaN-padded (all NaN for negatives)
    kind: np.ndarray  # (B,) int index into KINDS
    signed: np.ndarray | None = None  # (B, N) float32 ON - OFF counts (``polarity=True``)
    polarities: list[np.ndarray] | None = None  # B uint8 arrays, 1 = ON (event path)


def freq_correct(est_hz: np.ndarray, freqs_hz: np.ndarray) -> np.ndarray:
    """(B,) bool: estimate within max(2 Hz, 3 %) of any true BPF of the window."""
    tol = np.maximum(2.0, 0.03 * freqs_hz)
    with np.errstate(invalid="ignore"):
        hit = np.abs(est_hz[:, None] - freqs_hz) <= tol
    return np.any(hit & np.isfinite(freqs_hz), axis=1)


def _pulse_train(t_s, f_hz, chirp, phase0, width_cyc, jitter, keep, amp_blade, n_blades):
    """Rate shape (Nf,) of one train of unit-area-ish Gaussian pulses at cycle positions."""
    window_s = t_s[-1] + (t_s[1] - t_s[0])
    cyc = f_hz * (t_s + 0.5 * chirp * t_s**2 / window_s) + phase0  # (Nf,)
    k0 = np.floor(cyc).astype(np.int64)
    out = np.zeros_like(t_s)
    n = jitter.size
    for off in (-1, 0, 1):
        k = k0 + off
        kk = np.clip(k, 0, n - 1)
        d = cyc - k - jitter[kk]
        g = np.exp(-0.5 * (d / width_cyc) ** 2)
        out += g * keep[kk] * amp_blade[kk % n_blades]
    return out


def _rotor_rate(rng, t_s, f_bpf, level):
    """One rotor: rate shapes (total, ON part) (Nf,), ON and OFF edge pulses per blade pass."""
    n_cyc = int(f_bpf * t_s[-1] * 1.1) + 4
    n_blades = int(rng.integers(1, 4))
    amp_blade = 1.0 + rng.uniform(-0.08, 0.08, n_blades)
    jitter = rng.normal(0.0, rng.uniform(0.0, level.max_jitter), n_cyc)
    keep = (rng.random(n_cyc) > rng.uniform(0.0, level.max_missing)).astype(np.float64)
    chirp = rng.uniform(-level.max_chirp, level.max_chirp)
    width = rng.uniform(0.03, 0.10)
    duty = rng.uniform(0.2, 0.48)
    off_amp = rng.uniform(0.3, 0.95)
    phase0 = rng.uniform(0.0, 1.0)
    on = _pulse_train(t_s, f_bpf, chirp, phase0, width, jitter, keep, amp_blade, n_blades)
    off = _pulse_train(
        t_s,
        f_bpf,
        chirp,
        phase0 + duty,
        width * rng.uniform(0.8, 1.5),
        jitter,
        keep,
        amp_blade,
        n_blades,
    )
    return on + off_amp * off, on


def _normalize(shape: np.ndarray, n_events: float, dt_s: float) -> np.ndarray:
    total = shape.sum() * dt_s
    return shape * (n_events / max(total, 1e-12))


def _background(rng, t_s, n_events, dt_s):
    window_s = t_s[-1] + dt_s
    ramp = 1.0 + rng.uniform(-0.6, 0.6) * (t_s / window_s - 0.5)
    return _normalize(np.clip(ramp, 0.05, None), n_events, dt_s)


def _edge_burst(rng, t_s, n_events, dt_s):
    window_s = t_s[-1] + dt_s
    center = rng.uniform(0.1, 0.9) * window_s
    width = rng.uniform(0.001, 0.02)
    return _normalize(np.exp(-0.5 * ((t_s - center) / width) ** 2), n_events, dt_s)


def _negative_rate(rng, kind, t_s, n_sig, dt_s):
    window_s = t_s[-1] + dt_s
    if kind == "noise":
        return np.zeros_like(t_s), np.zeros_like(t_s)
    if kind == "kite":
        f = rng.uniform(5.0, 25.0)
        ph = rng.uniform(0, 2 * np.pi, 3)
        amps = rng.uniform(0.2, 1.0, 3) * np.array([1.0, 0.5, 0.3])
        s = (
            1.0
            + sum(
                a * np.cos(2 * np.pi * (h + 1) * f * t_s + p)
                for h, (a, p) in enumerate(zip(amps, ph, strict=True))
            )
            / 2.0
        )
        return _half(_normalize(np.clip(s, 0.0, None), n_sig, dt_s))
    if kind == "bird":
        f = rng.uniform(3.0, 14.0)
        n_cyc = int(f * window_s) + 4
        s = _pulse_train(
            t_s,
            f,
            rng.uniform(-0.05, 0.05),
            rng.uniform(),
            rng.uniform(0.03, 0.15),
            rng.normal(0, 0.02, n_cyc),
            np.ones(n_cyc),
            np.ones(1),
            1,
        )
        return _half(_normalize(s, n_sig, dt_s))
    if kind == "edge":
        return _half(_edge_burst(rng, t_s, n_sig, dt_s))
    if kind == "swell":
        f = rng.uniform(0.5, 5.0)
        s = 1.0 + rng.uniform(0.3, 0.9) * np.sin(2 * np.pi * f * t_s + rng.uniform(0, 2 * np.pi))
        return _half(_normalize(s, n_sig, dt_s))
    if kind == "mains":
        f = float(rng.choice([100.0, 120.0])) * (1.0 + rng.normal(0, 2e-4))
        n_cyc = int(f * window_s) + 4
        zeros, ones = np.zeros(n_cyc), np.ones(n_cyc)
        width = rng.uniform(0.06, 0.15)
        ph = rng.uniform()
        on = _pulse_train(t_s, f, 0.0, ph, width, zeros, ones, ones[:1], 1)
        off = _pulse_train(
            t_s,
            f,
            0.0,
            ph + 0.5 + rng.normal(0, 0.03),
            width * rng.uniform(0.9, 1.6),
            zeros,
            ones,
            ones[:1],
            1,
        )
        total = on + rng.uniform(0.5, 1.0) * off
        scale = n_sig / max(total.sum() * dt_s, 1e-12)
        return total * scale, on * scale
    raise ValueError(f"unknown negative kind {kind!r} (valid: {', '.join(KINDS[1:])})")


def _sample_rates(rng, n, t_s, dt_s, difficulty, negative_fraction, kinds, bpf_hz=None):
    level = DIFFICULTY[difficulty]
    (s_lo, s_hi), (b_lo, b_hi) = level.signal_events, level.background_events
    rates = np.empty((n, t_s.size))
    on_rates = np.empty((n, t_s.size))
    is_rotor = rng.random(n) >= negative_fraction
    freqs = np.full((n, MAX_ROTORS), np.nan)
    kind = np.zeros(n, dtype=np.int64)
    neg_kinds = [k for k in kinds if k != "rotor"]
    for i in range(n):
        n_sig = np.exp(rng.uniform(np.log(s_lo), np.log(s_hi)))
        n_bg = rng.uniform(b_lo, b_hi)
        rate = _background(rng, t_s, n_bg, dt_s)
        on_rate = 0.5 * rate
        if is_rotor[i]:
            n_rot = int(rng.choice([1, 2, 3, 4], p=level.rotor_probs))
            f_base = np.exp(rng.uniform(np.log(90.0), np.log(800.0)))
            f_rot = f_base * (1.0 + rng.uniform(-0.06, 0.06, n_rot))
            if bpf_hz is not None:  # every rotor at this blade-pass frequency (drawn anyway)
                f_rot = np.full(n_rot, float(bpf_hz))
            share = rng.dirichlet(np.full(n_rot, 2.0))
            for j in range(n_rot):
                total, on = _rotor_rate(rng, t_s, f_rot[j], level)
                scale = n_sig * share[j] / max(total.sum() * dt_s, 1e-12)
                rate += total * scale
                on_rate += on * scale
            freqs[i, :n_rot] = f_rot
            if rng.random() < 0.15:
                burst = _edge_burst(rng, t_s, n_sig * rng.uniform(0.5, 2.0), dt_s)
                rate += burst
                on_rate += 0.5 * burst
        else:
            name = neg_kinds[int(rng.integers(len(neg_kinds)))]
            kind[i] = KINDS.index(name)
            scale = 3.0 if name in ("edge", "swell", "kite") else 1.0
            total, on = _negative_rate(rng, name, t_s, n_sig * scale, dt_s)
            rate += total
            on_rate += on
        rates[i] = rate
        on_rates[i] = on_rate
    return rates, on_rates, is_rotor, freqs, kind


def _half(rate: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rate, its ON part) of a source with no polarity structure: half ON."""
    return rate, 0.5 * rate


def _signed(rng, counts, lam, lam_on) -> np.ndarray:
    """ON - OFF (B, N) float32: each count ON with probability lam_on / lam (drawn after
    the counts, so the count stream is the one without polarity)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        p_on = np.clip(np.where(lam > 0, lam_on / lam, 0.5), 0.0, 1.0)
    on = rng.binomial(counts.astype(np.int64), p_on)
    return (2.0 * on - counts).astype(np.float32)


def synth_counts(
    rng: np.random.Generator,
    n: int,
    n_bins: int,
    window_us: int,
    *,
    difficulty: str = "medium",
    negative_fraction: float = 0.5,
    kinds: tuple[str, ...] = KINDS,
    substeps: int = 8,
    polarity: bool = False,
    bpf_hz: float | None = None,
) -> SynthBatch:
    """Count series (n, N) drawn from the rate model (midpoint rule, ``substeps`` per bin);
    ``polarity``: also the signed ON - OFF series (drawn after, the counts unchanged);
    ``bpf_hz``: every rotor of a positive at exactly this blade-pass frequency [Hz]."""
    if difficulty not in DIFFICULTY:
        raise ValueError(f"{difficulty=} is not one of {list(DIFFICULTY)}")
    window_s = window_us * 1e-6
    dt_s = window_s / (n_bins * substeps)
    t_s = (np.arange(n_bins * substeps) + 0.5) * dt_s
    rates, on_rates, is_rotor, freqs, kind = _sample_rates(
        rng, n, t_s, dt_s, difficulty, negative_fraction, kinds, bpf_hz
    )
    lam = rates.reshape(n, n_bins, substeps).sum(axis=2) * dt_s
    counts = rng.poisson(np.clip(lam, 0.0, None)).astype(np.float32)
    signed = None
    if polarity:
        signed = _signed(rng, counts, lam, on_rates.reshape(n, n_bins, substeps).sum(axis=2) * dt_s)
    return SynthBatch(counts, None, is_rotor, freqs, kind, signed)


def synth_events(
    rng: np.random.Generator,
    n: int,
    window_us: int,
    *,
    t0_us: int = 0,
    difficulty: str = "medium",
    negative_fraction: float = 0.5,
    kinds: tuple[str, ...] = KINDS,
    sub_us: int = 10,
    polarity: bool = False,
) -> SynthBatch:
    """Event timestamps [us] in ``[t0, t0 + window)``: Poisson counts per ``sub_us`` bin;
    ``polarity``: also each event's polarity (drawn after, the timestamps unchanged)."""
    if difficulty not in DIFFICULTY:
        raise ValueError(f"{difficulty=} is not one of {list(DIFFICULTY)}")
    n_fine = window_us // sub_us
    dt_s = sub_us * 1e-6
    t_s = (np.arange(n_fine) + 0.5) * dt_s
    rates, on_rates, is_rotor, freqs, kind = _sample_rates(
        rng, n, t_s, dt_s, difficulty, negative_fraction, kinds
    )
    counts = rng.poisson(np.clip(rates * dt_s, 0.0, None))
    stamps, fine = [], []
    for i in range(n):
        idx = np.repeat(np.arange(n_fine, dtype=np.int64), counts[i])
        t = t0_us + idx * sub_us + rng.integers(0, sub_us, idx.size)
        order = np.argsort(t, kind="stable")
        stamps.append(t[order])
        fine.append(idx[order])
    pols = None
    if polarity:
        with np.errstate(divide="ignore", invalid="ignore"):
            p_on = np.clip(np.where(rates > 0, on_rates / rates, 0.5), 0.0, 1.0)
        pols = [(rng.random(ix.size) < p_on[i, ix]).astype(np.uint8) for i, ix in enumerate(fine)]
    return SynthBatch(None, stamps, is_rotor, freqs, kind, polarities=pols)


SPECIALS = ("tone", "octave")


def synth_special_counts(
    rng: np.random.Generator,
    n: int,
    n_bins: int,
    window_us: int,
    kind: str,
    *,
    signal_events: tuple[float, float] = (300.0, 3000.0),
    background_events: tuple[float, float] = (0.0, 1500.0),
    substeps: int = 8,
    polarity: bool = False,
) -> SynthBatch:
    """Labelled positives that pin the fundamental: pure tones and octave traps.

    ``tone``: a sinusoidally modulated rate (depth 0.3-1) at f in 45-790 Hz, whose
    sub-harmonic groups f/2, f/3 must not win. ``octave``: one rotor with its ON and OFF
    edge pulses nearly half a period apart (duty 0.42-0.5, OFF amplitude 0.8-1), so the
    2 f0 line is stronger than f0, f0 in 45-395 Hz; the label stays f0. ``polarity``:
    also the signed series (a trap's ON pulses are ON events; a tone has no polarity
    structure, half ON).

    Raises:
        ValueError: an unknown kind.
    """
    if kind not in SPECIALS:
        raise ValueError(f"{kind=} is not one of {list(SPECIALS)}")
    window_s = window_us * 1e-6
    dt_s = window_s / (n_bins * substeps)
    t_s = (np.arange(n_bins * substeps) + 0.5) * dt_s
    rates = np.empty((n, t_s.size))
    on_rates = np.empty((n, t_s.size))
    freqs = np.full((n, MAX_ROTORS), np.nan)
    for i in range(n):
        n_sig = np.exp(rng.uniform(*np.log(signal_events)))
        rate = _background(rng, t_s, rng.uniform(*background_events), dt_s)
        if kind == "tone":
            f = rng.uniform(45.0, 790.0)
            shape = 1.0 + rng.uniform(0.3, 1.0) * np.cos(2 * np.pi * f * t_s + rng.uniform(0, 6.3))
            on_shape = 0.5 * shape
        else:
            f = rng.uniform(45.0, 395.0)
            n_cyc = int(f * window_s * 1.1) + 4
            keep = (rng.random(n_cyc) > rng.uniform(0.0, 0.15)).astype(np.float64)
            jitter = rng.normal(0.0, rng.uniform(0.0, 0.02), n_cyc)
            width = rng.uniform(0.03, 0.08)
            ph = rng.uniform()
            on = _pulse_train(t_s, f, 0.0, ph, width, jitter, keep, np.ones(1), 1)
            off = _pulse_train(
                t_s, f, 0.0, ph + rng.uniform(0.42, 0.5), width, jitter, keep, np.ones(1), 1
            )
            shape = on + rng.uniform(0.8, 1.0) * off
            on_shape = on
        scale = n_sig / max(shape.sum() * dt_s, 1e-12)
        rates[i] = rate + shape * scale
        on_rates[i] = 0.5 * rate + on_shape * scale
        freqs[i, 0] = f
    lam = rates.reshape(n, n_bins, substeps).sum(axis=2) * dt_s
    counts = rng.poisson(np.clip(lam, 0.0, None)).astype(np.float32)
    signed = None
    if polarity:
        signed = _signed(rng, counts, lam, on_rates.reshape(n, n_bins, substeps).sum(axis=2) * dt_s)
    pos, kinds = np.ones(n, dtype=bool), np.zeros(n, dtype=np.int64)
    return SynthBatch(counts, None, pos, freqs, kinds, signed)
