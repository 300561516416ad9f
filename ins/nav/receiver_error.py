"""A standalone receiver's slow position error: how the filter accounts for it.

A standalone fix's error is mostly slow (ionosphere, orbit and clock, slow multipath: correlated
over minutes) on top of receiver noise. The GNSS profile states the correlation time τ and the
white part (``accuracy.error_correlation_time_s``, ``accuracy.white_sigma_m``). Two ways to fuse
such fixes, chosen by the filter profile's ``gnss.receiver_error_states``:

- **inflated** (the default): each fix's correlated variance is inflated by (1+ρ)/(1−ρ)
  (:func:`ins.nav.timing.correlated_position_error`), the variance of a mean of AR(1) samples.
  Conservative: it assumes the filter averages over at least 2τ, which an INS does not.
- **states**: the error is three filter states b (NED, m), a first-order Gauss–Markov process
  with the receiver's correlated variance as its stationary σ² (the state-augmentation answer to
  coloured measurement noise, Groves 2013 §3.4.3 and §14.3.1; Brown & Hwang ch. 8). The fix's R
  is then its white part alone, and the fix is the antenna plus b.

RTK profiles state no correlation time: their fixes are fused as white either way.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ins.config import Profile
from ins.nav import layout as L
from ins.nav.timing import correlated_position_error, reweighted_position_cov
from ins.types import GnssFix


@dataclass
class ReceiverErrorModel:
    tau_s: float  # correlation time of the slow part (s; 0: none stated, fixes are white)
    white_sigma_m: float  # the white part, per horizontal axis (m)
    states: bool  # estimated as filter states (else each fix's correlated part is inflated)

    @property
    def as_states(self) -> bool:
        return self.states and self.tau_s > 0.0


def receiver_error_model(filter_profile: Profile, gnss_profile: Profile | None) -> ReceiverErrorModel:
    g = (lambda k: float(gnss_profile.si(k, 0.0))) if gnss_profile is not None else (lambda k: 0.0)
    return ReceiverErrorModel(tau_s=g("accuracy.error_correlation_time_s"), white_sigma_m=g("accuracy.white_sigma_m"),
                              states=bool(filter_profile.get("gnss.receiver_error_states", False)))


def split_position_error(fix: GnssFix, white_sigma_m: float) -> tuple[GnssFix, np.ndarray]:
    """(the fix with its white part as its covariance, the correlated part's variance per NED
    axis, m²). The white part is ``white_sigma_m``² per horizontal axis and in proportion to the
    axis' variance for the vertical, never more than the fix's own; the rest is correlated
    (:func:`ins.nav.timing.reweighted_position_cov` with the correlated part's factor 0)."""
    r = reweighted_position_cov(fix, white_sigma_m, 0.0)
    if r is None:
        return fix, np.zeros(3)
    R, _, corr = r
    return dataclasses.replace(fix, pos_cov_ned_m2=R), corr


def fix_for_filter(model: ReceiverErrorModel, fix: GnssFix, dt_s: float) -> tuple[GnssFix, np.ndarray | None]:
    """The fix as the filter fuses it, and (receiver-error states only) the correlated variance
    per NED axis its error states take as their stationary σ²; ``dt_s`` the time since the
    previous fix (the inflation's ρ = exp(−Δt/τ))."""
    if model.tau_s <= 0.0:
        return fix, None
    if model.as_states:
        return split_position_error(fix, model.white_sigma_m)
    return correlated_position_error(fix, dt_s, model.tau_s, model.white_sigma_m), None


def start_block(P: np.ndarray, corr_var_m2: np.ndarray, from_gnss: bool) -> np.ndarray:
    """P (N_X_GNSS square, its receiver-error block to be set) with that block started at the
    receiver's correlated variance. A position placed from a fix carries the fix's error b + w:
    δr = b + w and δb = b̂ − b = −b (b̂ = 0), so P_rr gains σ_b² (the fix's R held only w) and
    P_rb = −σ_b²."""
    g = slice(L.X_GNSS, L.X_GNSS + 3)
    Pb = np.diag(np.asarray(corr_var_m2, dtype=float))
    P[g, :] = 0.0
    P[:, g] = 0.0
    P[g, g] = Pb
    if from_gnss:
        r = slice(L.X_POS, L.X_POS + 3)
        P[r, r] += Pb
        P[r, g] = -Pb
        P[g, r] = -Pb
    return P


def driving_psd(corr_var_m2: np.ndarray, tau_s: float) -> np.ndarray:
    """PSD 2σ²/τ per axis of the Gauss–Markov process whose stationary variance is σ²."""
    return 2.0 * np.asarray(corr_var_m2, dtype=float) / max(tau_s, 1e-9)

