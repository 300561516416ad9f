"""A simulated installation: an IMU away from the trajectory's reference point, rotated in the
vehicle, on a clock offset from GPS time; the antenna elsewhere again.

A :class:`~ins.sim.trajectory.Trajectory` moves its reference point P along body x (no side
slip): for a car that point is the rear-axle centre, the point a non-holonomic constraint holds.
An IMU at r (body FRD from P, m) on the same rigid body senses the same rate and the specific
force of its own point,

    f_r = f_P + ω̇ × r + ω × (ω × r)

(Earth-rate cross terms, ω_ie·ω·r ≈ 1e−5 m/s², are left out), resolved in its own axes
(x_imu = C_b_imuᵀ x_b) and stamped by a clock that reads t_imu = t_gps − τ, so a filter must
apply t_gps = t_imu + τ (the mounting profile's ``imu.time_offset_s``). The fixes are of the
antenna at r + L, L the IMU-to-antenna lever arm a calibration estimates.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ins.rotation import mounting_dcm
from ins.types import ImuBatch


@dataclass(frozen=True)
class Installation:
    imu_at_b_m: tuple = (0.0, 0.0, 0.0)  # IMU from the reference point P, body FRD
    imu_to_body_rpy_deg: tuple = (0.0, 0.0, 0.0)  # the mounting the calibration should find
    time_offset_s: float = 0.0  # t_gps = t_imu + τ
    lever_arm_b_m: tuple = (0.0, 0.0, 0.0)  # antenna from the IMU, body FRD

    @property
    def nhc_point_b_m(self) -> np.ndarray:
        """P seen from the IMU (body FRD)."""
        return -np.asarray(self.imu_at_b_m, dtype=float)


def simulate_installed(traj, inst: Installation, **simulate_kw):
    """:func:`ins.sim.trajectory.simulate` of ``traj`` with the IMU and antenna of ``inst``:
    the result's ``imu`` is in IMU axes on the IMU's clock; ``truth`` stays at P on GPS time."""
    from ins.sim.trajectory import simulate

    r = np.asarray(inst.imu_at_b_m, dtype=float)
    sim = simulate(traj, lever_arm_b_m=tuple(r + np.asarray(inst.lever_arm_b_m, dtype=float)), **simulate_kw)
    w = sim.imu_ideal.omega_ib_b_rps
    w_dot = np.gradient(w, sim.imu_ideal.t_s, axis=0)
    df = np.cross(w_dot, r) + np.cross(w, np.cross(w, r))
    C = mounting_dcm(inst.imu_to_body_rpy_deg)

    def moved(b: ImuBatch) -> ImuBatch:
        return ImuBatch(t_s=b.t_s - inst.time_offset_s, dt_s=b.dt_s, omega_ib_b_rps=b.omega_ib_b_rps @ C,
                        f_ib_b_mps2=(b.f_ib_b_mps2 + df) @ C, device_time_s=b.device_time_s, seq=b.seq,
                        temp_c=b.temp_c, flags=b.flags)

    meta = dict(sim.meta, installation=repr(inst))
    return replace(sim, imu=moved(sim.imu), imu_ideal=moved(sim.imu_ideal), meta=meta)
