"""``trajectory.csv``: one solution row per epoch, each value rounded to its column's decimals
and written as the shortest text of that rounded value (docs/replay.md lists the columns).

The one CSV writer of a solution: ``ins-replay``, the drills and the smoother write through it.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ins.states import ATT, BA, BG, POS, VEL
from ins.types import SolutionBatch

_R2D = 180.0 / math.pi
#: trajectory.csv columns: name, unit-conversion, source (docs/replay.md)
TRAJECTORY_COLUMNS = (
    ["t_gps_s", "lat_deg", "lon_deg", "h_m", "vn_mps", "ve_mps", "vd_mps", "roll_deg", "pitch_deg", "yaw_deg",
     "sigma_n_m", "sigma_e_m", "sigma_d_m", "sigma_vn_mps", "sigma_ve_mps", "sigma_vd_mps",
     "sigma_att_n_deg", "sigma_att_e_deg", "sigma_att_d_deg",
     "ba_x_mps2", "ba_y_mps2", "ba_z_mps2", "bg_x_deg_h", "bg_y_deg_h", "bg_z_deg_h",
     "sigma_ba_x_mps2", "sigma_ba_y_mps2", "sigma_ba_z_mps2",
     "sigma_bg_x_deg_h", "sigma_bg_y_deg_h", "sigma_bg_z_deg_h"])


#: decimals written per column group: 10 µs, 1e-10° (≈ 11 µm), 0.1 mm, 10 µm/s, 1e-5°, σ 1 µm /
#: 1 µm/s / 1e-6°, accel bias 1e-7 m/s² (0.01 µg), gyro bias 1e-4 °/h
_CSV_DECIMALS = [5, 10, 10, 4] + [5] * 3 + [5] * 3 + [6] * 9 + [7] * 3 + [4] * 3 + [7] * 3 + [4] * 3


#: |value| · 10^decimals must stay below this for the integer formatter (int64, with margin)
_CSV_INT_LIMIT = 9.0e17


@njit(nogil=True, cache=True)
def _csv_rows(M, decimals, out):
    """Rows of M as CSV text into ``out`` (uint8); returns the byte count.

    Each value is rounded to its column's decimals (round half to even on x·10^d, what
    ``np.round`` does) and written as an integer part, and a fraction without trailing zeros
    when it has one: the shortest text that reads back as that rounded value. Non-finite values
    are written ``nan``/``inf``/``-inf``. Compiled because formatting floats in Python (or
    pyarrow) cost more than a replay's decode (docs/log-format.md)."""
    n, k = M.shape
    o = 0
    digits = np.empty(24, np.uint8)
    for i in range(n):
        for j in range(k):
            if j:
                out[o] = 44  # ','
                o += 1
            x = M[i, j]
            if not math.isfinite(x):
                if x != x:
                    out[o], out[o + 1], out[o + 2] = 110, 97, 110  # nan
                    o += 3
                else:
                    if x < 0:
                        out[o] = 45
                        o += 1
                    out[o], out[o + 1], out[o + 2] = 105, 110, 102  # inf
                    o += 3
                continue
            d = decimals[j]
            p = 1
            for _ in range(d):
                p *= 10
            v = np.int64(np.rint(x * p))
            if v < 0:
                out[o] = 45  # '-'
                o += 1
                v = -v
            ip = v // p
            fp = v - ip * p
            nd = 0
            while True:
                digits[nd] = 48 + ip % 10
                nd += 1
                ip //= 10
                if ip == 0:
                    break
            for q in range(nd - 1, -1, -1):
                out[o] = digits[q]
                o += 1
            if fp:
                out[o] = 46  # '.'
                o += 1
                w = d
                while fp % 10 == 0:
                    fp //= 10
                    w -= 1
                for q in range(w - 1, -1, -1):
                    digits[q] = 48 + fp % 10
                    fp //= 10
                for q in range(w):
                    out[o] = digits[q]
                    o += 1
        out[o] = 10  # newline
        o += 1
    return o


def write_trajectory_csv(path, sol: SolutionBatch) -> None:
    """The solution as CSV (one row per epoch; header :data:`TRAJECTORY_COLUMNS`).

    σ of attitude are those of the error-state tilt about N, E, D (rad → °); for a level vehicle
    the D one is the yaw σ. Gyro biases and their σ in °/h, accelerometer in m/s². Values are
    rounded to :data:`_CSV_DECIMALS` and written as the shortest text of that rounded value
    (:func:`_csv_rows`, compiled; a value too large for its decimals' integer form sends the
    whole file through the plain formatter).
    """
    s = sol.sigma
    dph = _R2D * 3600.0
    M = np.column_stack([
        sol.t_s, sol.lat_rad * _R2D, sol.lon_rad * _R2D, sol.h_m, sol.v_ned_mps, sol.rpy_rad * _R2D,
        s[:, POS], s[:, VEL], s[:, ATT] * _R2D, sol.b_a_mps2, sol.b_g_rps * dph, s[:, BA], s[:, BG] * dph])
    M = np.ascontiguousarray(M, dtype=float)
    header = (",".join(TRAJECTORY_COLUMNS) + "\n").encode()
    dec = np.asarray(_CSV_DECIMALS, dtype=np.int64)
    with np.errstate(invalid="ignore"):
        fits = not np.any(np.abs(M) * 10.0 ** dec >= _CSV_INT_LIMIT)
    if fits:
        # per value at most: sign, 18 digits, point, and a comma or newline
        buf = np.empty(max(M.size, 1) * 24 + 16, dtype=np.uint8)
        nb = _csv_rows(M, dec, buf)
        with open(path, "wb") as f:
            f.write(header)
            f.write(buf[:nb].tobytes())
        return
    row = ",".join(f"%.{d}f" for d in _CSV_DECIMALS) + "\n"
    with open(path, "w") as f:
        f.write(header.decode())
        for i in range(0, len(M), 4096):
            blk = M[i:i + 4096]
            f.write((row * len(blk)) % tuple(blk.ravel().tolist()))
