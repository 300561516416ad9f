"""Sanity checks of a static IMU record before its noise analysis: units, shocks, turn-on bias.

A static record says a lot about itself before any Allan deviation: the mean specific force is
gravity (≈ 9.8 m/s²), the gyro white noise of any MEMS part is a few °/√h, and a knock on the
table is a burst far above that white noise. These checks turn those facts into one sentence
each, so a record in the wrong units or with bumps in it is refused (or its bumps cut out)
instead of being folded silently into the noise figures.

Everything is SI (rad/s, m/s²); degrees, g and mg only in the messages and the profile values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ins.earth import G0_MPS2

_R2D = 180.0 / math.pi

#: Gyro white noise above this (°/√h, i.e. 1 °/s/√Hz) is beyond any MEMS datasheet: read as
#: rad/s, a gyro recorded in °/s shows 57.3× its true noise (ADIS16405: 2 °/√h → 115 "°/√h").
GYRO_ARW_IMPLAUSIBLE_DEG_SQRT_H = 60.0

#: Shock threshold: RMS over a 0.1 s block of the residual about the local (1 s) level, in
#: units of the white-noise σ per sample. For Gaussian white noise the block mean square is
#: χ²₁₀/10, and P(χ²₁₀ > 10·4²) ≈ 1e-25: every block above 4σ is a disturbance, not noise.
SHOCK_SIGMA = 4.0
SHOCK_BLOCK_S = 0.1
SHOCK_LEVEL_S = 1.0
#: Each shock span is widened by this on both sides (ringing of the mount) and spans closer
#: than twice it are merged.
SHOCK_PAD_S = 0.5


def accel_looks_like_g(f_norm: float) -> bool:
    """True when a mean specific-force magnitude read as m/s² is ≈ 1: the record is in g.
    The criterion ``ins-align`` applies to its window mean (|‖f̄‖ − 1| < 0.1)."""
    return abs(float(f_norm) - 1.0) < 0.1


def accel_looks_like_mg(f_norm: float) -> bool:
    """True when a mean specific-force magnitude read as m/s² is ≈ 1000: the record is in mg."""
    return abs(float(f_norm) / 1000.0 - 1.0) < 0.1


def unit_problems(mean: np.ndarray, sigma_w: np.ndarray, tau0_s: float,
                  names=("gx", "gy", "gz", "ax", "ay", "az")) -> list[str]:
    """Sentences naming a column whose magnitude says the units are not SI, the likely unit
    and the ``ins-allan`` flag that converts it; [] when the record looks SI.

    ``mean``/``sigma_w``: (6,) channel means and white-noise σ per sample (gyro rad/s, accel
    m/s²) of a static record sampled every ``tau0_s`` s.
    """
    out = []
    f = np.asarray(mean[3:6], dtype=float)
    fn = float(np.linalg.norm(f))
    col = names[3 + int(np.argmax(np.abs(f)))]
    if accel_looks_like_g(fn):
        out.append(f"column {col}: the mean specific force is {fn:.3f} in the file's units, not ≈ 9.8 m/s²: "
                   f"the accelerometers look like g; rerun with --accel-unit g")
    elif accel_looks_like_mg(fn):
        out.append(f"column {col}: the mean specific force is {fn:.4g} in the file's units, not ≈ 9.8 m/s²: "
                   f"the accelerometers look like mg; rerun with --accel-unit mg")
    # white-noise density N = σ·√τ0 (rad/√s), in °/√h
    arw = np.asarray(sigma_w[0:3], dtype=float) * math.sqrt(tau0_s) * _R2D * 60.0
    bad = np.flatnonzero(arw > GYRO_ARW_IMPLAUSIBLE_DEG_SQRT_H)
    if bad.size:
        i = int(bad[0])
        out.append(f"column {names[i]}: gyro white noise {arw[i]:.4g} °/√h read as rad/s is beyond any MEMS "
                   f"gyro ({arw[i] / _R2D:.3g} °/√h if the column is °/s): the gyros look like °/s; "
                   f"rerun with --gyro-unit deg/s")
    return out


def turn_on_bias(mean: np.ndarray) -> tuple[list[float], list[float]]:
    """(gyro °/h, accel mg) per axis: the record's mean as the estimate of this turn-on's bias.

    Gyro: |ω̄_i|, which still holds the Earth-rate component (≤ 15.04 °/h; the heading that would
    separate it is unknown). Accelerometer: the excess of |f̄| over standard gravity, spread
    over the axes as f̄ points, |f̄_i|·|1 − g0/|f̄||: only the bias along gravity is observable
    (a horizontal bias is indistinguishable from tilt), and local gravity differs from g0 by up
    to 0.03 m/s² (3 mg) with latitude.
    """
    w = np.abs(np.asarray(mean[0:3], dtype=float)) * _R2D * 3600.0
    f = np.asarray(mean[3:6], dtype=float)
    fn = float(np.linalg.norm(f))
    a = np.abs(f) * abs(1.0 - G0_MPS2 / fn) / (1e-3 * G0_MPS2) if fn > 0 else np.zeros(3)
    return [float(f"{v:.4g}") for v in w], [float(f"{v:.4g}") for v in a]


@dataclass
class Shock:
    """A disturbance: samples [i0, i1) of the record, the channels that show it and its peak."""

    i0: int
    i1: int
    channels: list[str] = field(default_factory=list)
    peak_sigma: float = 0.0

    def describe(self, tau0_s: float) -> str:
        return (f"{self.i0 * tau0_s:.2f}–{self.i1 * tau0_s:.2f} s ({', '.join(self.channels)}, "
                f"{self.peak_sigma:.3g}σ)")


def white_sigma(y: np.ndarray, piece: int = 1 << 16, pieces: int = 16) -> float:
    """White-noise σ per sample from the first differences, robust to bumps: 1.4826·MAD/√2,
    the median over at most ``pieces`` pieces of ``piece`` samples spread over the record (1 M
    differences fix σ to ~0.1 %, plenty for a 4σ threshold; a 24 h axis is not read twice);
    the plain RMS of the differences/√2 when the MAD is 0 (a quantized signal quieter than its
    LSB)."""
    mads, rms = [], []
    starts = np.unique(np.linspace(0, max(len(y) - piece - 1, 0), pieces).astype(np.int64))
    for a in starts:
        d = np.diff(y[a:a + piece + 1])
        if d.size:
            mads.append(float(np.median(np.abs(d - np.median(d)))))
            rms.append(float(np.sqrt(np.mean(d * d))))
    if not mads:
        return 0.0
    s = 1.4826 * float(np.median(mads)) / math.sqrt(2.0)
    return s if s > 0 else float(np.median(rms)) / math.sqrt(2.0)


def shock_blocks(y: np.ndarray, tau0_s: float, sigma_w: float, k: float = SHOCK_SIGMA) -> tuple[np.ndarray, np.ndarray]:
    """(block start indices, block RMS in σ) of the 0.1 s blocks of ``y`` whose RMS about the
    local level (the mean of the surrounding 1 s of blocks) exceeds ``k``·``sigma_w``."""
    nb = max(int(round(SHOCK_BLOCK_S / tau0_s)), 5)
    nblk = len(y) // nb
    if nblk < 3 or sigma_w <= 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    z = y[:nblk * nb].reshape(nblk, nb)
    bm = z.mean(axis=1)
    # raw mean squares (no temporary of the record): 9.8² against a 0.03² variance costs five
    # of the sixteen digits, leaving ten for a 4σ threshold
    ms = np.einsum("ij,ij->i", z, z) / nb
    h = max(int(round(SHOCK_LEVEL_S / (nb * tau0_s))) // 2, 1)
    c0 = float(bm.mean())  # the running sum of the levels about their mean keeps its digits
    cs = np.concatenate([[0.0], np.cumsum(bm - c0)])
    j = np.arange(nblk)
    lo, hi = np.clip(j - h, 0, nblk), np.clip(j + h + 1, 0, nblk)
    level = c0 + (cs[hi] - cs[lo]) / (hi - lo)
    rms = np.sqrt(np.maximum(ms - 2.0 * level * bm + level * level, 0.0)) / sigma_w
    sel = np.flatnonzero(rms > k)
    return sel * nb, rms[sel]


def merge_shocks(hits: list[tuple[int, float, str]], block_n: int, pad_n: int, n: int) -> list[Shock]:
    """Shocks from (start index, σ, channel) block hits: each block [i, i + block_n) widened by
    ``pad_n`` samples on both sides, overlapping ones merged, clipped to [0, n)."""
    out: list[Shock] = []
    for i, s, c in sorted(hits):
        a, z = max(i - pad_n, 0), min(i + block_n + pad_n, n)
        if out and a <= out[-1].i1:
            sh = out[-1]
            sh.i1 = max(sh.i1, z)
            sh.peak_sigma = max(sh.peak_sigma, s)
            if c not in sh.channels:
                sh.channels.append(c)
        else:
            out.append(Shock(a, z, [c], s))
    return out


def cut_spans(segments: list[tuple[int, int]], spans: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The [a, z) segments with the [i0, i1) spans removed (each cut splits a segment in two)."""
    out = []
    for a, z in segments:
        pos = a
        for i0, i1 in sorted(spans):
            if i1 <= pos or i0 >= z:
                continue
            if i0 > pos:
                out.append((pos, i0))
            pos = max(pos, i1)
        if pos < z:
            out.append((pos, z))
    return out


@dataclass
class RecordStats:
    """What the checks need of one spooled record: per-channel mean and white σ per sample
    (gyro rad/s, accel m/s²) and its shocks (sample indices of the spool)."""

    mean: np.ndarray
    sigma_w: np.ndarray
    shocks: list[Shock]


def record_stats(spool, names, k: float = SHOCK_SIGMA) -> RecordStats:
    """Mean, white σ and shocks of every channel of an :class:`ins.allan.Spool`, one channel of
    one uniform segment in memory at a time; ``k`` ≤ 0 skips the shock search."""
    tau0 = spool.tau0_s
    nb = max(int(round(SHOCK_BLOCK_S / tau0)), 5)
    pad = int(round(SHOCK_PAD_S / tau0))
    mean, sig = np.zeros(len(names)), np.zeros(len(names))
    hits: list[tuple[int, float, str]] = []
    n_used = sum(z - a for a, z in spool.segments)
    for c, name in enumerate(names):
        total, s2 = 0.0, 0.0
        for a, z in spool.segments:
            y = spool.read_channel(c, a, z, np.empty(z - a))
            total += float(y.sum())
            s = white_sigma(y)
            s2 += s * s * (z - a)
            if k > 0:
                starts, rms = shock_blocks(y, tau0, s, k)
                hits += [(a + int(i), float(r), name) for i, r in zip(starts, rms)]
        mean[c] = total / max(n_used, 1)
        sig[c] = math.sqrt(s2 / max(n_used, 1))
    return RecordStats(mean, sig, merge_shocks(hits, nb, pad, spool.n))
