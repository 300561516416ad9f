"""Smooth scalar profiles of time for the simulator's trajectories, and the default start.

A profile is a scipy ``PPoly`` on [0, T] (relative seconds) built from septic smoothstep ramps
S(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷: S′, S″ and S‴ vanish at both ends, so a sum of ramps is C³
and its values and time derivatives are analytic (see :mod:`ins.sim.trajectory`).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import PPoly

from gnss.gpstime import week_tow_to_gps_s

#: Default start: GPS week 2374 (2025-07-06), Wednesday 10:00:00 GPST.
DEFAULT_T0_S = week_tow_to_gps_s(2374, 3 * 86400 + 10 * 3600)
#: A default site: Warsaw (the paper's authors' region), ellipsoidal height 130 m.
DEFAULT_LAT_DEG, DEFAULT_LON_DEG, DEFAULT_H_M = 52.2297, 21.0122, 130.0

# Septic smoothstep, ascending coefficients: S(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷.
_SMOOTHSTEP = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])
# S_j·C(j, m) for the expansion of S(c + a·s) in powers of s (zero for j < m)
_SMOOTHSTEP_BINOM = _SMOOTHSTEP[:, None] * np.array([[float(math.comb(j, m)) for m in range(8)] for j in range(8)])
#: Peak of S'(u) = 140u³(1−u)³ (at u = ½): a ramp's peak rate is 35/16 × its mean rate.
SMOOTHSTEP_PEAK = 35.0 / 16.0


def ramp_profile(duration_s: float, x0: float, ramps) -> PPoly:
    """PPoly on [0, duration_s]: x0 plus a sum of smoothstep ramps.

    ``ramps`` is a sequence of (start_s, length_s, delta): the profile changes by ``delta``
    between ``start_s`` and ``start_s + length_s`` (relative times; ramps may overlap).
    """
    ramps = [(float(a), float(d), float(dx)) for a, d, dx in ramps if d > 0 and dx != 0.0]
    bps = {0.0, float(duration_s)}
    for a, d, _ in ramps:
        bps.update(x for x in (a, a + d) if 0.0 < x < duration_s)
    b = np.array(sorted(bps))
    m = len(b) - 1
    coef = np.zeros((m, 8))  # ascending powers of s = τ − b_i
    coef[:, 0] = x0
    if ramps:
        A, Dur, DX = (np.array(x) for x in zip(*ramps))
        E = A + Dur  # computed as when the breakpoints were made: exact matches
        # ramps already complete at an interval's start: a step of dx from there on
        done0 = np.searchsorted(b[:-1], E, side="left")
        steps = np.zeros(m + 1)
        np.add.at(steps, done0, DX)
        coef[:, 0] += np.cumsum(steps)[:m]
        # intervals a ramp covers (b_i ≥ a and b_{i+1} ≤ a + d): Δx·S(u), u = (s + b_i − a)/d
        i0 = np.searchsorted(b[:-1], A, side="left")
        i1 = np.searchsorted(b[1:], E, side="right")
        cnt = np.maximum(i1 - i0, 0)
        r = np.repeat(np.arange(len(A)), cnt)
        i = np.repeat(i0, cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        c = (b[i] - A[r]) / Dur[r]
        inv = 1.0 / Dur[r]
        # S(c + inv·s) = Σ_m s^m inv^m Σ_{j≥m} S_j·C(j, m)·c^(j−m)
        j = np.arange(8)
        cp = c[:, None, None] ** np.clip(j[:, None] - j[None, :], 0, None)[None, :, :]  # [p, j, m]
        pair = np.einsum("jm,pjm->pm", _SMOOTHSTEP_BINOM, cp) * (inv[:, None] ** j[None, :]) * DX[r][:, None]
        np.add.at(coef, i, pair)
    coef = coef.T
    return PPoly(coef[::-1].copy(), b, extrapolate=True)


def const_profile(duration_s: float, x0: float) -> PPoly:
    """The constant profile x0 on [0, duration_s]."""
    return PPoly(np.array([[float(x0)]]), np.array([0.0, float(duration_s)]))


def with_offset(p: PPoly, x0: float) -> PPoly:
    """p + x0 (an antiderivative started at x0)."""
    c = p.c.copy()
    c[-1] += x0
    return PPoly(c, p.x, extrapolate=True)


def is_zero(p: PPoly) -> bool:
    """True if p is identically zero."""
    return bool(np.all(p.c == 0.0))

