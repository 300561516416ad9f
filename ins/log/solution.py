"""Solution rows for the log: the /nav/state and /nav/fix encoders, the fast writer of a
:class:`ins.types.SolutionBatch`, and the output decimation every solution stream uses.

Live (:mod:`ins.live`) and replay (:mod:`ins.replay`) both write through here.
"""
from __future__ import annotations

import math

import numpy as np

from gnss.gpstime import gps_s_to_log_ns
from ins.log.cdr import fixed_layout, fixed_rows, navsat_layout, stamp_fields
from ins.nav.layout import S_POS, X_POS
from ins.types import SolutionBatch


def first_in_bins(t_s: np.ndarray, rate_hz: float, after_bin: float = -math.inf,
                  eps: float = 0.0) -> tuple[np.ndarray, float]:
    """Output decimation: which of the times ``t_s`` (s, increasing) are the first of their
    1/``rate_hz`` bin (bin k = floor(t·rate + eps)), bins up to ``after_bin`` (the newest bin an
    earlier call returned) excluded. Returns (mask, the newest bin seen, or ``after_bin``).

    ``eps`` = 1e-9 counts a time a rounding error below a bin edge in the next bin, as the
    pipeline picks its /nav/state rows; the replay's MCAP decimation uses the exact floor.
    """
    b = np.floor(np.asarray(t_s) * rate_hz + eps)
    first = np.r_[True, b[1:] != b[:-1]]
    if math.isfinite(after_bin):
        first &= b > after_bin
    if not first.any():
        return first, after_bin
    return first, max(after_bin, float(b[-1]))


def decimate(sol: SolutionBatch, rate_hz: float | None) -> SolutionBatch:
    """The first epoch of every 1/rate_hz bin of GPS time (all epochs for None or 0)."""
    if not rate_hz or len(sol) == 0:
        return sol
    keep, _ = first_in_bins(sol.t_s, rate_hz)
    return sol[keep]


# Vectorized CDR of /nav/state and /nav/fix, byte-identical to the generic encoder
# (tests/test_replay.py): their layouts are fixed, so numpy builds every row at once where the
# generic encoder costs more per message than a filter step (docs/log-format.md).
_NAV_STATE = fixed_layout([("sec", "<i4", 1), ("nsec", "<u4", 1), ("fid", "string", "ned"), ("f", "<f8", 31)])


def _log_ns(t_s: np.ndarray) -> np.ndarray:
    """The writer's stamp_of(): ROS time (Unix UTC) ns, the same function, non-finite → 0."""
    return np.atleast_1d(gps_s_to_log_ns(np.asarray(t_s, float)))


_NAV_FIX = navsat_layout("imu")


def encode_nav_state(sol: SolutionBatch) -> tuple[np.ndarray, list[bytes]]:
    """ins_msgs/NavState rows: header(stamp, "ned"), t, lat, lon, h, v[3], rpy[3], b_a[3], b_g[3],
    sigma[15] — 31 float64 that start 8-aligned right after the 16-byte header."""
    ns = _log_ns(sol.t_s)
    f = np.column_stack([sol.t_s, sol.lat_rad, sol.lon_rad, sol.h_m, sol.v_ned_mps, sol.rpy_rad,
                         sol.b_a_mps2, sol.b_g_rps, sol.sigma])
    return ns, fixed_rows(_NAV_STATE, len(sol), {**stamp_fields(ns), "f": f})


def encode_nav_fix(sol: SolutionBatch) -> tuple[np.ndarray, list[bytes]]:
    """sensor_msgs/NavSatFix of the solution as the writer makes it: frame "imu", status 0 /
    service 1, degrees, ENU diagonal covariance from σ (type 2 when σ is finite, non-finite → 0)."""
    n = len(sol)
    ns = _log_ns(sol.t_s)
    deg = np.array([math.degrees(x) for x in sol.lat_rad]), np.array([math.degrees(x) for x in sol.lon_rad])
    sig = sol.sigma
    cov = np.zeros((n, 9))
    e, n_, u = sig[:, X_POS + 1], sig[:, X_POS], sig[:, X_POS + 2]  # NED σ → ENU
    cov[:, 0], cov[:, 4], cov[:, 8] = e ** 2, n_ ** 2, u ** 2
    return ns, fixed_rows(_NAV_FIX, n, {**stamp_fields(ns), "service": 1,
                                        "llh": np.column_stack([deg[0], deg[1], sol.h_m]),
                                        "cov": np.where(np.isfinite(cov), cov, 0.0),
                                        "ctype": np.where(np.all(np.isfinite(sig[:, S_POS]), axis=1), 2, 0)})


def write_solution_fast(w, sol: SolutionBatch, state_topic: str = "/nav/state", fix_topic: str = "/nav/fix") -> None:
    """LogWriter.write_nav with the vectorized encoders (falls back to write_nav without
    LogWriter.write_encoded); the topics alternate in blocks of 50 epochs so the file stays
    close to time order."""
    if not hasattr(w, "write_encoded"):
        w.write_nav(sol)
        return
    ns, st = encode_nav_state(sol)
    _, fx = encode_nav_fix(sol)
    for i in range(0, len(sol), 50):
        w.write_encoded(state_topic, ns[i:i + 50], st[i:i + 50])
        w.write_encoded(fix_topic, ns[i:i + 50], fx[i:i + 50])
