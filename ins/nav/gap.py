"""IMU gaps: what the filter assumes about the motion over lost samples, and what it adds to P.

When samples are lost (a serial dropout, the IMU bridge unplugged for seconds) the first sample
after the gap carries the whole gap as its interval. Over the gap the motion is not measured:

* the state is propagated on the straight line between the rates measured just before the gap
  (a) and just after it (b), each a mean over ``GAP_END_TAU_S``: specific force and body rate
  r(s) = a + (b − a)·s/T, 0 ≤ s ≤ T, in sub-steps of ``GAP_SUBSTEP_S``
  (:func:`ins.nav.kernels._gap_ends`, run by `filter_loop_rates`);
* the true rates deviate from that line by a Brownian bridge B(s) (zero at both ends, where the
  rates are measured) driven by white noise of PSD q: platform jerk q_a (m²/s⁵) for the specific
  force, angular acceleration q_w (rad²/s³) for the rate, per axis.

With B(s) = W(s) − (s/T)·W(T) for a Wiener process W of diffusion q, the errors at the gap's
end are Itô integrals ∫₀ᵀ g(s) dW(s) (with x = T − s):

    velocity  e_v = ∫₀ᵀ B ds              = ∫ (x − T/2) dW          Var = q T³/12
    position  e_p = ∫₀ᵀ ∫₀ˢ B du ds = ∫₀ᵀ (T − u) B(u) du
                                          = ∫ (x²/2 − T²/6) dW      Var = q T⁵/45
    cross     E[e_p e_v] = q ∫₀ᵀ (x²/2 − T²/6)(x − T/2) dx                = q T⁴/24

(the velocity row: ∫₀ᵀ W ds = ∫ (T − s) dW, and −(T/2)·W(T) = ∫ −T/2 dW; the position row the
same with the weight (T − s)²/2 and ∫₀ᵀ (T − u)u du = T³/6; the 2×2 block is positive definite:
T⁸(1/540 − 1/576) > 0). The attitude error is the velocity row of q_w: q_w T³/12. These are
added to P at the gap's end, per NED axis (isotropic: the model does not know the body axes'
headings over the gap); the attitude inflation reaches velocity and position through the
propagation after the gap (Φ's [f^n×] coupling). The attitude error's own effect on velocity
*inside* the gap, f·φ integrated over T, is second order in the bridge and left out.

Defaults (``config/filter.toml`` ``[imu_gap]``) bound a road vehicle and a walker, from
vehicle dynamics (not from any recorded drive): Bar-Shalom, Li & Kirubarajan (2001) §6.3.3 size
a white-jerk model's PSD by √(q·T) ≈ the largest change of acceleration over the interval T.
With Δa = 5 m/s² (0.5 g: a driver going from cruise to a firm stop, or releasing the brake at
its end; a walker's step is 2–3 m/s²) and Δω = 10 °/s (a car's turn rate at town speed) over
T = 3 s: q_a = Δa²/T ≈ 8 m²/s⁵, q_w = Δω²/T ≈ 0.01 rad²/s³. A 3 s gap then adds σ 6.6 m,
4.2 m/s and 8.6° per axis.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from ins.nav.layout import X_ATT, X_POS, X_VEL

#: sub-step of the propagation across a gap (s): the IMU's own scale, where the strapdown's
#: coning/sculling terms and the second-order Φ are accurate
GAP_SUBSTEP_S = 0.01
#: the rates at each end of a gap are means over about this long (s): road vibration (10–30 Hz,
#: metres per second squared per sample) averages out of it, a car's jerk (≤ a few m/s³) moves
#: the mean by a fraction of a m/s² only
GAP_END_TAU_S = 0.1
#: no interval shorter than this is a gap (s), whatever the nominal rate: timing jitter of a
#: logged stream reaches a few ms
GAP_FLOOR_S = 0.05


@dataclass(frozen=True)
class GapModel:
    """The filter profile's ``[imu_gap]`` settings, SI."""
    min_intervals: float = 5.0  # a gap is an interval longer than this many nominal intervals
    q_a_m2ps5: float = 8.0  # platform jerk PSD, per axis
    q_w_rad2ps3: float = 0.01  # angular-acceleration PSD, per axis

    def threshold_s(self, nominal_dt_s: float) -> float:
        """The shortest interval that is a gap, at this nominal sample interval (s)."""
        return max(self.min_intervals * nominal_dt_s, GAP_FLOOR_S)


def gap_model(fp) -> GapModel:
    """The gap model of a filter profile (defaults where it says nothing)."""
    d = GapModel()
    return GapModel(float(fp.si("imu_gap.min_intervals_count", d.min_intervals)),
                    float(fp.si("imu_gap.jerk_psd_m2ps5", d.q_a_m2ps5)),
                    float(fp.si("imu_gap.angular_accel_psd_rad2ps3", d.q_w_rad2ps3)))


@njit(nogil=True, cache=True, inline="always")
def is_gap(dt_s, min_s):
    """The interval dt_s is an IMU gap at the threshold min_s (0: gaps not handled)."""
    return dt_s > min_s and min_s > 0.0


@njit(nogil=True, cache=True)
def bridge_cov(q, T):
    """(Var e_p, Cov(e_p, e_v), Var e_v) at the end of a gap of T seconds for a Brownian-bridge
    rate error of PSD q (module docstring): q T⁵/45, q T⁴/24, q T³/12."""
    T3 = T * T * T
    return q * T3 * T * T / 45.0, q * T3 * T / 24.0, q * T3 / 12.0


@njit(nogil=True, cache=True)
def inflate_gap(P, q_a, q_w, T):
    """P (error state, layout ``X_*``) grows by the end-of-gap covariance of a gap of T seconds:
    per NED axis the (position, velocity) block of :func:`bridge_cov` with q_a and the attitude
    variance with q_w."""
    pp, pv, vv = bridge_cov(q_a, T)
    aa = bridge_cov(q_w, T)[2]
    for i in range(3):
        P[X_POS + i, X_POS + i] += pp
        P[X_POS + i, X_VEL + i] += pv
        P[X_VEL + i, X_POS + i] += pv
        P[X_VEL + i, X_VEL + i] += vv
        P[X_ATT + i, X_ATT + i] += aa


def gap_sigmas(m: GapModel, T: float) -> tuple[float, float, float]:
    """(position m, velocity m/s, attitude rad) σ added per axis by a gap of T seconds."""
    pp, _, vv = bridge_cov(m.q_a_m2ps5, T)
    return math.sqrt(pp), math.sqrt(vv), math.sqrt(bridge_cov(m.q_w_rad2ps3, T)[2])
