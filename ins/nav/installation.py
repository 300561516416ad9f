"""Installation states of the augmented filter: the antenna lever arm and the residual IMU–GNSS
time offset estimated as filter states, for a vehicle whose installation nobody calibrated.

The error state grows from N_X to N_X_AUG (:mod:`ins.nav.layout`): δl (3, body FRD, m) and δΔ
(1, s), their nominal values in ``aug`` (``G_*``). The lever arm is a random constant, the time
offset a slow random walk (:func:`ins.nav.kernels.error_model`); the GNSS models carry their
columns (:func:`ins.nav.aids.pos_model`, :func:`ins.nav.aids.vel_model`). A state the profile
does not ask for stays in the vector with variance exactly 0: held at the profile's value, the
same kernels run either way. Observability is the drive's: the lever arm's horizontal axes show
in turns (ω × l in the velocity, Ĉ l in the position as the heading changes), its vertical axis
only through roll and pitch changes, which a car barely makes; the time offset in every
acceleration and, through v̂Δ, at any speed once the position is better known than v·σ_Δ.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ins.config import Profile
from ins.nav import layout as L

#: the installation states `--estimate` names (and the filter profile's ``[estimate]`` switches)
ESTIMABLE = ("lever_arm", "time_offset")


@dataclass
class InstallationPrior:
    """Which installation states are estimated, where they start and how sure that start is."""
    lever_arm: bool
    time_offset: bool
    lever_b_m: np.ndarray  # (3,): the mounting profile's lever arm, the estimate's start (m)
    lever_sigma_m: float  # prior 1σ per axis (m)
    lever_z: bool  # the vertical axis estimated too (else held at the profile's)
    dtau_sigma_s: float  # prior 1σ of the residual time offset (s)
    dtau_walk_s2ps: float  # the offset's random-walk PSD (s²/s)
    open_yaw_sigma_rad: float  # the states open once the heading's 1σ is this small (rad)

    @property
    def on(self) -> bool:
        return self.lever_arm or self.time_offset

    def lever_for_rate_noise(self) -> np.ndarray:
        """The lever arm the GNSS velocity's rate-noise term is sized for: the profile's, or,
        estimated, one σ further out on every axis (the estimate may end up anywhere in its prior)."""
        l0 = self.lever_b_m
        return l0 + np.sign(l0 + 1e-12) * self.lever_sigma_m if self.lever_arm else l0

    def names(self) -> str:
        """What is estimated, in words: "lever arm and time offset"."""
        return " and ".join(n.replace("_", " ") for n in ESTIMABLE if getattr(self, n))

    def aug0(self) -> np.ndarray:
        """The nominal installation states at the start (``G_*``): the profile's lever arm, Δ = 0."""
        a = np.zeros(L.N_AUG)
        a[L.G_LEVER:L.G_LEVER + 3] = self.lever_b_m
        return a

    def P0(self) -> np.ndarray:
        """The installation block of P at the start (N_AUG × N_AUG): σ² where estimated, else 0."""
        d = np.zeros(L.N_AUG)
        if self.lever_arm:
            d[L.G_LEVER:L.G_LEVER + (3 if self.lever_z else 2)] = self.lever_sigma_m ** 2
        if self.time_offset:
            d[L.G_DTAU] = self.dtau_sigma_s ** 2
        return np.diag(d)


def parse_estimate(spec: str) -> tuple[str, ...]:
    """``lever_arm,time_offset`` (or ``all``, or ``none``) → the installation states named; a
    ValueError names what is not one."""
    names = [x.strip().replace("-", "_") for x in spec.split(",") if x.strip()]
    if names == ["all"]:
        return ESTIMABLE
    if names == ["none"]:
        return ()
    bad = [n for n in names if n not in ESTIMABLE]
    if bad or not names:
        raise ValueError(f"{spec!r} is not a comma-separated list of {', '.join(ESTIMABLE)} (or all, none)")
    return tuple(n for n in ESTIMABLE if n in names)


def installation_prior(fp: Profile, lever_b_m, estimate: tuple[str, ...] | None = None) -> InstallationPrior:
    """The prior from the filter profile's ``[estimate]`` section; ``estimate`` (the command
    line's) replaces its switches when given."""
    if estimate is None:
        estimate = tuple(n for n in ESTIMABLE if bool(fp.get(f"estimate.{n}", False)))
    walk = float(fp.si("estimate.time_offset_walk_ms_sqrt_h", 2.0 * 1e-3 / 60.0))
    return InstallationPrior(lever_arm="lever_arm" in estimate, time_offset="time_offset" in estimate,
                             lever_b_m=np.asarray(lever_b_m, dtype=float).copy(),
                             lever_sigma_m=float(fp.si("estimate.lever_arm_sigma_m", 1.0)),
                             lever_z=bool(fp.get("estimate.lever_arm_z", False)),
                             dtau_sigma_s=float(fp.si("estimate.time_offset_sigma_s", 0.2)),
                             dtau_walk_s2ps=walk * walk,
                             open_yaw_sigma_rad=float(fp.si("estimate.open_after_yaw_sigma_deg", math.radians(2.0))))


def augmented_cov(P: np.ndarray, P_inst: np.ndarray, C_bn: np.ndarray, v_n_mps=np.zeros(3),
                  a_n_mps2=np.zeros(3)) -> np.ndarray:
    """The augmented covariance of navigation states P (its first N_X rows) and the installation
    block ``P_inst`` whose errors the navigation states carry (:func:`opened_cov`)."""
    Pa = np.zeros((L.N_X_AUG, L.N_X_AUG))
    Pa[:L.N_X, :L.N_X] = np.asarray(P, dtype=float)[:L.N_X, :L.N_X]
    return opened_cov(Pa, P_inst, C_bn, v_n_mps, a_n_mps2)


def opened_cov(Pa: np.ndarray, P_inst: np.ndarray, C_bn: np.ndarray, v_n_mps=np.zeros(3),
               a_n_mps2=np.zeros(3)) -> np.ndarray:
    """``Pa`` (augmented, its installation block held at 0 so far) with the installation states
    opened to ``P_inst``, in place (rows and columns N_X…N_X_AUG; a receiver-error block beyond
    them is left as it is).

    Until now the filter took its installation states as exact: its position followed the fixes
    through the antenna at Ĉ_bn l̂ and its velocity the fixes' velocities at the fix times, while
    the filter's time is Δ off GPS time. So its errors carry the installation's: δr = ε_r − C δl +
    v δΔ and δv = ε_v + a δΔ (v, a the vehicle's velocity and kinematic acceleration NED): P_rr +=
    C P_ll Cᵀ + v vᵀσ_Δ², P_rl = −C P_ll, P_rΔ = v σ_Δ², P_vv += a aᵀσ_Δ², P_vΔ = a σ_Δ². Opened
    without those correlations the filter is as sure of the IMU's position as of the antenna's:
    the next fixes pin the installation to its prior (on a simulated drive the lever arm's σ fell
    from 1 m to 3 cm within 40 s at rest, the estimate staying at 0)."""
    blk = slice(L.N_X, L.N_X_AUG)
    Pa[blk, :] = 0.0
    Pa[:, blk] = 0.0
    Pa[blk, blk] = P_inst
    C = np.asarray(C_bn, dtype=float)
    # the installation block's part of the start error, as a linear map of (δl, δΔ): J (6 × 4)
    J = np.zeros((6, L.N_AUG))
    J[0:3, L.G_LEVER:L.G_LEVER + 3] = -C
    J[0:3, L.G_DTAU] = np.asarray(v_n_mps, dtype=float)
    J[3:6, L.G_DTAU] = np.asarray(a_n_mps2, dtype=float)
    rv = slice(L.X_POS, L.X_VEL + 3)
    Pa[rv, rv] += J @ P_inst @ J.T
    cross = J @ P_inst
    Pa[rv, blk] = cross
    Pa[blk, rv] = cross.T
    return Pa


@dataclass
class InstallationEstimate:
    """The augmented filter's installation states now, in the mounting profile's terms."""
    lever_arm_b_m: np.ndarray
    lever_arm_b_m_sigma: np.ndarray  # 0 where held
    time_offset_s: float  # total: the profile's time_offset_s + Δ (t_gps = t_imu + τ)
    time_offset_s_sigma: float
    #: Δ, the offset learnt on top of the profile's (s), and the prior 1σ it was learnt against
    time_offset_moved_s: float = 0.0
    time_offset_prior_sigma_s: float = math.inf

    #: a learnt offset beyond this many prior σ from where it started is reported as unreliable
    MOVED_PRIOR_SIGMAS = 3.0

    def moved_too_far(self) -> bool:
        """The offset moved further from the profile's than one run learns it: on simulated cars
        a residual of 0.25 s (5 prior σ) ended 19–22 ms short at ~4σ, one of 0.10–0.15 s within
        1σ (docs/navigation.md "Installation states")."""
        return (self.time_offset_s_sigma > 0
                and abs(self.time_offset_moved_s) > self.MOVED_PRIOR_SIGMAS * self.time_offset_prior_sigma_s)

    def level(self) -> str:
        return "warning" if self.moved_too_far() else "info"

    def as_dict(self) -> dict:
        prior = self.time_offset_prior_sigma_s
        return {"lever_arm_b_m": [float(x) for x in self.lever_arm_b_m],
                "lever_arm_b_m_sigma": [float(x) for x in self.lever_arm_b_m_sigma],
                "time_offset_s": float(self.time_offset_s), "time_offset_s_sigma": float(self.time_offset_s_sigma),
                "time_offset_moved_s": float(self.time_offset_moved_s),
                "time_offset_prior_sigma_s": float(prior) if math.isfinite(prior) else None}

    @classmethod
    def from_dict(cls, d: dict) -> "InstallationEstimate":
        """Inverse of :meth:`as_dict` (a summary.json written before the moved/prior keys reads
        as nothing moved)."""
        prior = d.get("time_offset_prior_sigma_s")
        return cls(np.asarray(d["lever_arm_b_m"], float), np.asarray(d["lever_arm_b_m_sigma"], float),
                   float(d["time_offset_s"]), float(d["time_offset_s_sigma"]), float(d.get("time_offset_moved_s", 0.0)),
                   math.inf if prior is None else float(prior))

    def text(self) -> str:
        lv = ", ".join(f"{v:+.3f} ± {s:.3f}" if s > 0 else f"{v:+.3f} (held)"
                       for v, s in zip(self.lever_arm_b_m, self.lever_arm_b_m_sigma))
        tau = (f"{self.time_offset_s:+.4f} ± {self.time_offset_s_sigma:.4f} s" if self.time_offset_s_sigma > 0
               else f"{self.time_offset_s:+.4f} s (held)")
        out = f"installation estimate: lever arm ({lv}) m, time offset {tau}"
        if self.moved_too_far():
            out += (f"; the offset moved {self.time_offset_moved_s:+.3f} s from the profile's, beyond "
                    f"{self.MOVED_PRIOR_SIGMAS:g}× its prior σ ({self.time_offset_prior_sigma_s:.3f} s), and an offset "
                    f"learnt this far from its start lands short of the truth: run again from "
                    f"imu.time_offset_s = {self.time_offset_s:+.4f} in the mounting profile, or from ins-calibrate's")
        return out


def installation_estimate(aug: np.ndarray, P: np.ndarray, time_offset0_s: float,
                          time_offset_prior_sigma_s: float = math.inf) -> InstallationEstimate:
    """The estimate in ``aug`` with its σ from P's installation block (``time_offset_prior_sigma_s``
    the prior σ of the learnt offset, for :meth:`InstallationEstimate.moved_too_far`)."""
    d = np.diag(P)[L.N_X:L.N_X_AUG]
    sig = np.sqrt(np.clip(d, 0.0, None))
    return InstallationEstimate(lever_arm_b_m=aug[L.G_LEVER:L.G_LEVER + 3].copy(),
                                lever_arm_b_m_sigma=sig[L.G_LEVER:L.G_LEVER + 3].copy(),
                                time_offset_s=float(time_offset0_s + aug[L.G_DTAU]),
                                time_offset_s_sigma=float(sig[L.G_DTAU]) if math.isfinite(sig[L.G_DTAU]) else 0.0,
                                time_offset_moved_s=float(aug[L.G_DTAU]),
                                time_offset_prior_sigma_s=float(time_offset_prior_sigma_s))
