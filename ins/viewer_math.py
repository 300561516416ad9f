"""Array helpers of the rerun viewer: attitude to rerun's quaternion, track splitting and
decimation, and the χ² gate drawn on the NIS plots. No rerun import: pure numpy."""
from __future__ import annotations

import math

import numpy as np

#: Static tracks are decimated to this spacing in time: at 16 m/s that is 1.6 m between
#: vertices, finer than a car's width at any map zoom where the whole drive is on screen.
TRACK_DT_S = 0.1


def rpy_to_quat_xyzw(rpy_rad: np.ndarray) -> np.ndarray:
    """(N,3) ZYX roll, pitch, yaw → (N,4) q_nb as [x, y, z, w] (rerun's order), the rotation that
    takes body (FRD) vectors into NED, i.e. the quaternion of C_bn (Groves eq. 2.38 with ψ, θ, φ)."""
    a = 0.5 * np.atleast_2d(np.asarray(rpy_rad, dtype=float))
    cr, sr = np.cos(a[:, 0]), np.sin(a[:, 0])
    cp, sp = np.cos(a[:, 1]), np.sin(a[:, 1])
    cy, sy = np.cos(a[:, 2]), np.sin(a[:, 2])
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return np.stack([x, y, z, w], axis=-1)


def in_windows(t_s: np.ndarray, windows) -> np.ndarray:
    """Boolean mask: t_s inside any of the closed windows [(t0, t1), ...]."""
    t_s = np.asarray(t_s, dtype=float)
    m = np.zeros(len(t_s), dtype=bool)
    for t0, t1 in windows:
        m |= (t_s >= t0) & (t_s <= t1)
    return m


def split_by_windows(t_s: np.ndarray, windows) -> list[tuple[int, int, bool]]:
    """Split a time-ordered polyline into runs inside/outside the windows [(t0, t1), ...].

    Returns (first, last, inside) index ranges, last inclusive; consecutive runs share their
    boundary vertex so the drawn track has no gaps.
    """
    t_s = np.asarray(t_s, dtype=float)
    n = len(t_s)
    if n == 0:
        return []
    inside = in_windows(t_s, windows)
    edges = np.flatnonzero(np.diff(inside.astype(np.int8))) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [n - 1]])
    return [(int(s), int(e), bool(inside[s])) for s, e in zip(starts, ends)]


def near_any(t_s: np.ndarray, ref_s: np.ndarray, tol_s: float) -> np.ndarray:
    """Boolean mask: t_s within tol_s of any of ref_s."""
    if len(ref_s) == 0:
        return np.zeros(len(t_s), dtype=bool)
    ref = np.sort(ref_s)
    i = np.clip(np.searchsorted(ref, t_s), 1, len(ref) - 1) if len(ref) > 1 else np.zeros(len(t_s), dtype=int)
    d = np.abs(ref[i] - t_s)
    if len(ref) > 1:
        d = np.minimum(d, np.abs(ref[i - 1] - t_s))
    return d <= tol_s


def decimate_mask(t_s: np.ndarray, last_bin: float) -> tuple[np.ndarray, float]:
    """Keep the first epoch of every TRACK_DT_S bin (bins continue across batches)."""
    bins = np.floor(np.asarray(t_s) / TRACK_DT_S)
    prev = np.concatenate([[last_bin], bins[:-1]])
    keep = bins != prev
    return keep, (float(bins[-1]) if len(bins) else last_bin)


def chi2_sf(x: float, dof: int) -> float:
    """Upper tail P(χ²_dof > x) for integer dof, closed form (Abramowitz & Stegun 26.4.4-5).

    Written out instead of calling :func:`ins.stats.chi2_ppf` (scipy.special.gammaincinv, what
    the filter gates with) because importing scipy.special costs more than the viewer's import
    budget for a write that may run without the filter (``tools/bench_viewer.py``, a saved
    solution); the measurement is in docs/viewer.md. tests/test_viewer.py checks that
    :func:`chi2_gate` draws the filter's gate (ins.stats.chi2_ppf) to 1e-9."""
    if x <= 0.0:
        return 1.0
    h = 0.5 * x
    if dof % 2 == 0:
        term, acc = 1.0, 1.0
        for j in range(1, dof // 2):
            term *= h / j
            acc += term
        return math.exp(-h) * acc
    acc, term = 0.0, 1.0
    for j in range(1, (dof - 1) // 2 + 1):
        acc += term
        term *= x / (2 * j + 1)
    return math.erfc(math.sqrt(h)) + math.sqrt(2.0 * x / math.pi) * math.exp(-h) * acc


def chi2_gate(dof: np.ndarray, prob: float) -> np.ndarray:
    """NIS gate: the χ² quantile ``prob`` for ``dof`` degrees of freedom (as the filter gates),
    by bisection on :func:`chi2_sf` (once per distinct dof)."""
    dof = np.asarray(dof)
    out = np.full(dof.shape, np.nan)
    for k in np.unique(dof[dof > 0]):
        lo, hi = 0.0, 10.0 * k + 100.0  # P(χ²_k > 10k + 100) < 1e-20 for any k
        for _ in range(100):  # interval shrinks 2^-100: to float round-off
            mid = 0.5 * (lo + hi)
            if chi2_sf(mid, int(k)) > 1.0 - prob:
                lo = mid
            else:
                hi = mid
        out[dof == k] = 0.5 * (lo + hi)
    return out


def innovation_table(rows) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Innovations of one kind as columns: (t_s (N,), z (N,m) NaN-padded to the longest,
    dof (N,) finite components, nis (N,), accepted (N,) bool)."""
    t = np.array([r.t_s for r in rows], dtype=float)
    m = max(len(np.atleast_1d(r.z)) for r in rows)
    z = np.full((len(rows), m), np.nan)
    for i, r in enumerate(rows):
        zi = np.atleast_1d(np.asarray(r.z, dtype=float))
        z[i, :len(zi)] = zi
    dof = np.sum(np.isfinite(z), axis=1)
    nis = np.array([r.nis for r in rows], dtype=float)
    acc = np.array([bool(r.accepted) for r in rows])
    return t, z, dof, nis, acc


def roll_pitch_yaw_deg(rpy_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N,3) roll, pitch, yaw (rad) → ((N,2) roll, pitch in °, (N,) yaw in ° wrapped to [0, 360)).

    Yaw goes to its own plot as a compass heading (docs/viewer.md says why [0, 360) and not
    unwrapped); NaN stays NaN."""
    deg = np.degrees(np.atleast_2d(np.asarray(rpy_rad, dtype=float)))
    return deg[:, :2], np.mod(deg[:, 2], 360.0)


def horizontal_sigma_m(sigma_n_m: np.ndarray, sigma_e_m: np.ndarray) -> np.ndarray:
    """Per-axis horizontal 1σ √((σN² + σE²)/2), as :func:`ins.outage.evaluate_window` uses: a
    consistent filter's horizontal error exceeds 3 of it with probability exp(−4.5) = 1.1 %
    (Rayleigh, σN = σE); √(σN² + σE²) would make that 0.01 % and flatter the filter."""
    return np.sqrt(0.5 * (np.square(sigma_n_m) + np.square(sigma_e_m)))


def lever_arm_ned(rpy_rad: np.ndarray, lever_arm_b_m) -> np.ndarray:
    """(N,3) C_bn · l_b (m, NED): the IMU-to-antenna lever arm rotated by the ZYX attitude of
    each row, vectorised :func:`ins.rotation.euler_to_dcm` (Groves eq. 2.22)."""
    a = np.atleast_2d(np.asarray(rpy_rad, dtype=float))
    cr, sr = np.cos(a[:, 0]), np.sin(a[:, 0])
    cp, sp = np.cos(a[:, 1]), np.sin(a[:, 1])
    cy, sy = np.cos(a[:, 2]), np.sin(a[:, 2])
    lx, ly, lz = np.asarray(lever_arm_b_m, dtype=float)
    n = cp * cy * lx + (sr * sp * cy - cr * sy) * ly + (cr * sp * cy + sr * sy) * lz
    e = cp * sy * lx + (sr * sp * sy + cr * cy) * ly + (cr * sp * sy - sr * cy) * lz
    d = -sp * lx + sr * cp * ly + cr * cp * lz
    return np.stack([n, e, d], axis=-1)


def nearest_index(t_ref_s: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Index into the sorted t_ref_s of the epoch nearest to each of t_s (ties: the earlier)."""
    k = np.clip(np.searchsorted(t_ref_s, t_s), 1, len(t_ref_s) - 1)
    return np.where(np.abs(t_ref_s[k - 1] - t_s) <= np.abs(t_ref_s[k] - t_s), k - 1, k)


def event_time_labels(t_s: np.ndarray, t0_s: float) -> list[str]:
    """"   123.456 s  10:23:45.678 UTC" per GPS time: seconds since t0_s with fixed decimals, wide
    enough for 27 h, and UTC (GPST − (GPS − UTC) of the dated leap-second table: 18 s since
    2017, 15 s in 2010), for the event rows."""
    from gnss.gpstime import gps_minus_utc_s

    out = []
    for t in np.asarray(t_s, dtype=float):
        if not np.isfinite(t):
            out.append(f"{'?':>9} s  {'?':>12} UTC")
            continue
        # whole milliseconds of the UTC day (the GPS epoch, 1980-01-06, is a UTC midnight), so
        # 59.9996 s reads 00.000 of the next minute and not 60.000
        ms = int(round((t - int(gps_minus_utc_s(t))) * 1000.0)) % 86_400_000
        hh, mm, ss = ms // 3_600_000, ms // 60_000 % 60, ms % 60_000 / 1000.0
        out.append(f"{t - t0_s:9.3f} s  {hh:02d}:{mm:02d}:{ss:06.3f} UTC")
    return out
