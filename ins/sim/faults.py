"""Fault injection for robustness tests: what real IMU streams do to a filter.

Logged IMU streams repeat rows (same time, same values) and have jittering sample intervals
(figures of the bundled example in docs/simulator.md); serial links drop samples; a failing sensor reads NaN or full scale. Each
function returns a new :class:`ImuBatch` (the input is not modified) so a test can feed the
corrupted stream to the pipeline and compare with the clean truth. Indices are sample indices
of the input batch. Nothing here sets ``flags``: detecting the fault is the consumer's job
(pass ``flag=True`` to mark the samples as a well-behaved driver would).
"""
from __future__ import annotations

import numpy as np

from ins.types import FLAG_GAP_BEFORE, FLAG_INVALID, FLAG_REPEATED, FLAG_SATURATED, ImuBatch


def _copy(b: ImuBatch) -> ImuBatch:
    return ImuBatch(t_s=b.t_s.copy(), dt_s=b.dt_s.copy(), omega_ib_b_rps=b.omega_ib_b_rps.copy(),
                    f_ib_b_mps2=b.f_ib_b_mps2.copy(), device_time_s=b.device_time_s.copy(), seq=b.seq.copy(),
                    temp_c=b.temp_c.copy(), flags=b.flags.copy())


def _idx(idx, n: int) -> np.ndarray:
    i = np.unique(np.asarray(idx, dtype=np.int64).ravel())
    if i.size and (i.min() < 0 or i.max() >= n):
        raise IndexError(f"fault index out of range 0..{n - 1}: {i.min()}..{i.max()}")
    return i


def with_nan(batch: ImuBatch, idx, *, flag: bool = False) -> ImuBatch:
    """Samples ``idx`` read NaN on every axis."""
    out = _copy(batch)
    i = _idx(idx, len(out))
    out.omega_ib_b_rps[i] = np.nan
    out.f_ib_b_mps2[i] = np.nan
    if flag:
        out.flags[i] |= FLAG_INVALID
    return out


def with_saturation(batch: ImuBatch, idx, *, gyro_range_rps: float, accel_range_mps2: float,
                    flag: bool = False) -> ImuBatch:
    """Samples ``idx`` stuck at full scale (sign of the true value) on every axis."""
    out = _copy(batch)
    i = _idx(idx, len(out))
    out.omega_ib_b_rps[i] = np.where(out.omega_ib_b_rps[i] < 0, -gyro_range_rps, gyro_range_rps)
    out.f_ib_b_mps2[i] = np.where(out.f_ib_b_mps2[i] < 0, -accel_range_mps2, accel_range_mps2)
    if flag:
        out.flags[i] |= FLAG_SATURATED
    return out


def with_repeats(batch: ImuBatch, idx, *, flag: bool = False) -> ImuBatch:
    """After each sample in ``idx`` insert an exact copy (same t_s, values, seq): a stale
    re-read, as logged recorders produce. The output is longer by len(idx)."""
    i = _idx(idx, len(batch))
    order = np.sort(np.concatenate([np.arange(len(batch)), i]))
    out = _copy(batch[order])
    if flag:
        dup = np.concatenate([[False], order[1:] == order[:-1]])
        out.flags[dup] |= FLAG_REPEATED
    return out


def with_backward_time(batch: ImuBatch, idx, step_back_s: float | None = None) -> ImuBatch:
    """Sample ``idx`` stamped ``step_back_s`` (default: one period) before its predecessor: a
    clock glitch. Values are unchanged; dt_s is recomputed from the stamps (negative there)."""
    out = _copy(batch)
    i = _idx(idx, len(out))
    if i.size and i.min() < 1:
        raise IndexError("with_backward_time(): sample 0 has no predecessor")
    for k in i:
        back = float(np.median(batch.dt_s)) if step_back_s is None else float(step_back_s)
        out.t_s[k] = out.t_s[k - 1] - back
    out.dt_s[1:] = np.diff(out.t_s)
    return out


def with_gap(batch: ImuBatch, start: int, count: int, *, flag: bool = False) -> ImuBatch:
    """``count`` samples from ``start`` lost (a serial dropout). The next sample keeps its own
    dt_s (the device's interval), as a stream reader sees it; its time jumps."""
    n = len(batch)
    if not (0 <= start and count > 0 and start + count < n):
        raise IndexError(f"with_gap(): samples {start}..{start + count - 1} not inside 0..{n - 2}")
    keep = np.ones(n, dtype=bool)
    keep[start:start + count] = False
    out = _copy(batch[keep])
    if flag:
        out.flags[start] |= FLAG_GAP_BEFORE
    return out
