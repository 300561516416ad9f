"""The named argument groups of the compiled kernels (:mod:`ins.nav.kernels`), one per concern.

Each is a ``typing.NamedTuple`` of arrays: numba takes it as one heterogeneous tuple argument
(typed by its fields' dtypes, dimensions and layouts, part of the cached signature) and reads
``st.P`` as it would a plain argument, with no Python object in the compiled code. The kernels
write into the arrays in place; the tuples themselves are immutable and cheap, so
:class:`ins.nav.filter.ErrorStateFilter` builds them per call from the arrays it holds. What each
array's elements mean is :mod:`ins.nav.layout`'s.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class FilterState(NamedTuple):
    """What the sample loop carries and updates in place between calls."""
    nom: np.ndarray  # (N_NOM,): nominal state (N_*)
    mem: np.ndarray  # (N_MEM,): strapdown memory (M_*)
    P: np.ndarray  # (n, n), n = N_X or N_X_AUG: error-state covariance (X_*)
    acc: np.ndarray  # (N_ACC,): the accumulator between covariance steps (A_*)
    aug: np.ndarray  # (n − N_X,): nominal installation states (G_*); empty when not augmented


class Samples(NamedTuple):
    """Body-frame IMU samples in navigator time: end times, intervals, mean rates, rest flags.
    ``dt_s`` is shortened in place where a kernel splits a sample at a measurement time."""
    t_s: np.ndarray  # (N,)
    dt_s: np.ndarray  # (N,)
    omega_b_rps: np.ndarray  # (N, 3)
    f_b_mps2: np.ndarray  # (N, 3)
    rest: np.ndarray  # (N,) bool: stationary (ZUPT/ZARU, else NHC)


class Outputs(NamedTuple):
    """The solution rows a run writes: one per sample that ``mask`` selects, in order."""
    mask: np.ndarray  # (N,) bool, per sample
    nom: np.ndarray  # (M, N_NOM), per row
    sig: np.ndarray  # (M, N_X): σ of the error states


class Recorder(NamedTuple):
    """The smoother's record rows (R_*, :mod:`ins.smoother`) and how many are used; ``n[0]`` = 0:
    recording off."""
    rows: np.ndarray  # (capacity, R_LEN)
    n: np.ndarray  # (1,) int64


class Scratch(NamedTuple):
    """Work arrays a kernel allocates once per call and its sample loop reuses."""
    C: np.ndarray  # (3, 3): C_bn at the current sample
    S: np.ndarray  # (5, n, n): the covariance step's matrices (F, Q_c, Φ and two products)


class GnssEvents(NamedTuple):
    """Queued GNSS events (kinds ``EV_POS``/``EV_VEL``)."""
    t_s: np.ndarray
    kind: np.ndarray  # (M,) int64
    z: np.ndarray  # (M, 3): lat, lon, h (rad, rad, m) or v NED (m/s)
    R: np.ndarray  # (M, 3, 3): the receiver's covariance (position already scaled)
    force: np.ndarray  # (M,) int8: re-anchor on this position event
    gate_scale: np.ndarray  # (M,): the gate judges gate_scale·R (< 1 where R is inflated)

    @classmethod
    def empty(cls, m: int) -> "GnssEvents":
        return cls(np.empty(m), np.empty(m, dtype=np.int64), np.empty((m, 3)), np.empty((m, 3, 3)),
                   np.zeros(m, dtype=np.int8), np.ones(m))


class GnssModel(NamedTuple):
    """What the GNSS measurement models need beyond the state: the antenna and the σ floors."""
    lever_b_m: np.ndarray  # (3,): antenna lever arm, body FRD (m)
    floors: np.ndarray  # (2, 3): per-axis σ floors (NED) of position (row EV_POS, m), velocity (EV_VEL, m/s)
