"""ins-calibrate on simulated installations with known truth, over seeds: errors and σ's.

    PYTHONPATH=. .venv/bin/python tools/calibration_study.py [--seeds 0 1 2 3 4 5] [--duration 600]
        [--gnss rtk|standalone] [--rate 5]

Each seed: a car drive (ins.sim Trajectory.drive), the IMU 1.5 m ahead of the rear axle, mounted
yaw 3°, pitch 2°, clock 0.10 s behind GPS (τ = +0.10 s), antenna at (1.0, −0.3, −0.8) m from the
IMU; ADIS16354 errors. ins.calib.calibrate starts from nothing (identity mounting, zero offset)
and its estimates are compared with the truth, in σ's. Prints one row per seed and the
largest |error|/σ per quantity.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from ins.config import resolve_profile  # noqa: E402
from ins.sim.installation import Installation, simulate_installed  # noqa: E402

TRUTH = Installation(imu_at_b_m=(1.5, 0.0, 0.0), imu_to_body_rpy_deg=(0.0, 2.0, 3.0), time_offset_s=0.10,
                     lever_arm_b_m=(1.0, -0.3, -0.8))
#: receivers: an RTK-fixed u-blox (what a calibration drive uses) and a standalone one
GNSS = {"rtk": dict(gnss_sigma_h_m=0.02, gnss_sigma_v_m=0.03, gnss_sigma_vel_mps=0.05),
        "standalone": dict(gnss_sigma_h_m=1.5, gnss_sigma_v_m=2.5, gnss_sigma_vel_mps=0.1)}


def one(seed: int, duration_s: float = 600.0, gnss: str = "rtk", rate_hz: float = 5.0, inst: Installation = TRUTH,
        log=None, noise: str | None = "adis16354", no_velocity: bool = False):
    """(Calibration, errors dict, σ dict) for one seeded installation."""
    from ins.calib.calibrate import calibrate
    from ins.sim.trajectory import Trajectory

    traj = Trajectory.drive(duration_s, seed)
    sim = simulate_installed(traj, inst, imu_rate_hz=100.0, gnss_rate_hz=rate_hz, seed=seed, noise=noise,
                             **GNSS[gnss])
    fixes = sim.fixes
    if no_velocity:  # a receiver (or a format) that gives positions only
        from dataclasses import replace

        fixes = [replace(f, v_ned_mps=np.full(3, np.nan)) for f in fixes]
    cal = calibrate(sim.imu, fixes, imu_profile=resolve_profile(noise or "adis16354", "imu"),
                    filter_profile=resolve_profile("filter", "filter"), log=log)
    err = {"time_offset_s": cal.time_offset_s - inst.time_offset_s,
           "pitch_deg": cal.mounting_rpy_deg[1] - inst.imu_to_body_rpy_deg[1],
           "yaw_deg": cal.mounting_rpy_deg[2] - inst.imu_to_body_rpy_deg[2],
           "lever_x_m": cal.lever_arm_b_m[0] - inst.lever_arm_b_m[0],
           "lever_y_m": cal.lever_arm_b_m[1] - inst.lever_arm_b_m[1],
           "lever_z_m": cal.lever_arm_b_m[2] - inst.lever_arm_b_m[2],
           "nhc_x_m": cal.nhc_point_b_m[0] - inst.nhc_point_b_m[0]}
    sig = {"time_offset_s": cal.time_offset_s_sigma, "pitch_deg": cal.mounting_rpy_deg_sigma[1],
           "yaw_deg": cal.mounting_rpy_deg_sigma[2], "lever_x_m": cal.lever_arm_b_m_sigma[0],
           "lever_y_m": cal.lever_arm_b_m_sigma[1], "lever_z_m": cal.lever_arm_b_m_sigma[2],
           "nhc_x_m": cal.nhc_point_b_m_sigma[0]}
    return cal, err, sig


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5])
    p.add_argument("--duration", type=float, default=600.0)
    p.add_argument("--gnss", choices=sorted(GNSS), default="rtk")
    p.add_argument("--rate", type=float, default=5.0, help="GNSS rate, Hz")
    p.add_argument("-v", action="store_true", help="print each fit's iterations")
    p.add_argument("--ideal-imu", action="store_true", help="an error-free IMU (the filter's model exact)")
    p.add_argument("--no-velocity", action="store_true", help="fixes without velocity (positions only)")
    a = p.parse_args(argv)
    worst: dict[str, float] = {}
    for s in a.seeds:
        t0 = time.process_time()
        cal, err, sig = one(s, a.duration, a.gnss, a.rate, log=print if a.v else None,
                            noise=None if a.ideal_imu else "adis16354", no_velocity=a.no_velocity)
        row = "  ".join(f"{k} {err[k]:+.4f}±{sig[k]:.4f}" for k in err)
        print(f"seed {s} ({time.process_time() - t0:.0f} CPU-s): {row}")
        for k in err:
            worst[k] = max(worst.get(k, 0.0), abs(err[k]) / sig[k] if sig[k] > 0 else np.inf)
    print("largest |error|/σ: " + ", ".join(f"{k} {v:.2f}" for k, v in worst.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
