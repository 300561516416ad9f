"""The GNSS velocity's lever-arm term ω × l must not carry one sample's gyro noise.

A MEMS gyro's per-sample rate noise (ARW/√dt ≈ 1°/s at 100 Hz for the ADIS16354) times a 1.3 m
lever arm is ~2 cm/s per axis, which the velocity update's R does not hold: with the single
last sample's rate the velocity innovations of a filter that knows the true lever arm were too
large (mean squared whitened innovation 1.15 over the three axes, 1.17/1.06/1.21, on this seeded
drive) — larger than with no lever arm at all, so anything fitting the lever arm to the
innovations was pulled towards zero. With the 50 ms mean rate they are 1.00 (1.01/0.94/1.05),
and with that mean's remaining noise in R (ins.nav.aids.lever_rate_variance) 0.97
(0.98/0.91/1.02). The bound 1.08 lies between; a consistent filter's expected value is 1 (±0.03 for ~2000 fixes).
"""
from __future__ import annotations

import numpy as np

from ins.calib.calibrate import _navigate
from ins.config import with_values
from ins.config import loads_profile, resolve_profile
from ins.sim.installation import Installation, simulate_installed
from ins.sim.trajectory import Trajectory

LEVER = (1.0, -0.3, -0.8)


def test_velocity_innovations_are_consistent_with_a_long_lever_arm():
    traj = Trajectory.drive(400, 0)
    sim = simulate_installed(traj, Installation(lever_arm_b_m=LEVER), imu_rate_hz=100.0, gnss_rate_hz=5.0, seed=0,
                             noise="adis16354", gnss_sigma_h_m=0.02, gnss_sigma_v_m=0.03, gnss_sigma_vel_mps=0.05)
    ip = resolve_profile("adis16354", "imu")
    # GNSS position and velocity, no NHC (a walker-like platform "other" anyway), no gate
    fp = with_values(resolve_profile("filter", "filter"), {"gnss.use_velocity": True, "gnss.gate_prob": 0.0})
    base = loads_profile('kind = "mounting"\nname = "t"\n[platform]\ntype = "other"\n', "<t>", "mounting")
    out = _navigate(sim.imu, sim.fixes, ip, fp, None, with_values(base, {"antenna.lever_arm_b_m": list(LEVER)}))
    z = np.array([i.z / np.sqrt(i.S_diag) for i in out.innovations if i.kind == "gnss_vel"])
    assert len(z) > 1500
    ms = float(np.mean(z ** 2))
    print(f"mean squared whitened velocity innovation {ms:.3f}", np.mean(z ** 2, axis=0).round(3))
    assert ms < 1.08, (ms, np.mean(z ** 2, axis=0))
