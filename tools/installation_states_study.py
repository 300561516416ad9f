"""The augmented filter's installation states on simulated installations with known truth.

    PYTHONPATH=. .venv/bin/python tools/installation_states_study.py [--seeds 0 1 2 3] [--duration 400]
        [--gnss rtk|standalone] [--rate 5] [--estimate lever_arm,time_offset]
        [--truth-offset S] [--profile-offset S] [--filter-profile F]

Each seed: a car drive (ins.sim Trajectory.drive), ADIS16354 errors, the IMU's clock 0.10 s
behind GPS (τ = +0.10 s) and the antenna at (1.0, −0.3, −0.8) m from the IMU. The mounting
profile knows the IMU's axes and, of the installation, what is not estimated: with
``--estimate lever_arm`` the true offset and vertical lever arm (the horizontal lever arm starts
at 0), with ``time_offset`` the true lever arm and an offset 50 ms short, with both nothing (0 s,
(0, 0, 0) m: a new vehicle's first drive). ``--truth-offset`` changes the simulated offset and
``--profile-offset`` the one the profile starts from (a large residual offset: docs/navigation.md
"Installation states"); ``--filter-profile`` runs another filter profile. The filter navigates once, forward, estimating as it
goes, and the estimate at the end is compared with the truth, in σ's; the same drive navigated
without the states shows what not estimating them costs (horizontal error against the truth in
the drive's second half, fixes gated).
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from ins.config import loads_profile, resolve_profile  # noqa: E402
from ins.sim.installation import Installation, simulate_installed  # noqa: E402

TRUTH = Installation(imu_at_b_m=(0.0, 0.0, 0.0), time_offset_s=0.10, lever_arm_b_m=(1.0, -0.3, -0.8))
GNSS = {"rtk": dict(gnss_sigma_h_m=0.02, gnss_sigma_v_m=0.03, gnss_sigma_vel_mps=0.05),
        "standalone": dict(gnss_sigma_h_m=1.5, gnss_sigma_v_m=2.5, gnss_sigma_vel_mps=0.1)}
NEW_VEHICLE = loads_profile('kind = "mounting"\nname = "new-vehicle"\n[platform]\ntype = "wheeled"\n',
                            "<new vehicle>", "mounting")


def start_profile(estimate: tuple[str, ...], inst: Installation = TRUTH, profile_offset_s: float | None = None):
    """The mounting profile a run starts from: the truth where not estimated (module docstring);
    ``profile_offset_s`` the offset it starts from when the offset is estimated."""
    text = NEW_VEHICLE.text()
    if "time_offset" not in estimate:
        text += f"[imu]\ntime_offset_s = {inst.time_offset_s}\n"
    elif profile_offset_s is not None:
        text += f"[imu]\ntime_offset_s = {profile_offset_s}\n"
    elif "lever_arm" not in estimate:
        text += f"[imu]\ntime_offset_s = {inst.time_offset_s - 0.05}\n"
    lx, ly, lz = inst.lever_arm_b_m
    if "lever_arm" not in estimate:
        text += f"[antenna]\nlever_arm_b_m = [{lx}, {ly}, {lz}]\n"
    elif "time_offset" not in estimate:
        text += f"[antenna]\nlever_arm_b_m = [0.0, 0.0, {lz}]\n"
    return loads_profile(text, "<start>", "mounting")


def horizontal_error_m(sol, truth, t_from_s: float) -> np.ndarray:
    """Horizontal distance (m) of the solution from the truth at the solution's epochs from
    ``t_from_s`` on (GPS s; the truth is interpolated)."""
    from ins.earth import radii

    k = sol.t_s >= t_from_s
    t = sol.t_s[k]
    lat = np.interp(t, truth.t_s, truth.lat_rad)
    lon = np.interp(t, truth.t_s, truth.lon_rad)
    RN, RE = radii(lat)
    dn = (sol.lat_rad[k] - lat) * RN
    de = (sol.lon_rad[k] - lon) * RE * np.cos(lat)
    return np.hypot(dn, de)


def one(seed: int, duration_s: float = 400.0, gnss: str = "rtk", rate_hz: float = 5.0,
        estimate: tuple[str, ...] = ("lever_arm", "time_offset"), inst: Installation = TRUTH,
        profile_offset_s: float | None = None, filter_profile: str = "filter"):
    """(installation estimate dict or None, PipelineOutput, the simulation, the Navigator) for one
    seeded drive."""
    from ins.nav.feed import run
    from ins.pipeline import Navigator, PipelineConfig
    from ins.sim.trajectory import Trajectory

    traj = Trajectory.drive(duration_s, seed)
    sim = simulate_installed(traj, inst, imu_rate_hz=100.0, gnss_rate_hz=rate_hz, seed=seed, noise="adis16354",
                             **GNSS[gnss])
    cfg = PipelineConfig(resolve_profile("adis16354", "imu"), resolve_profile(filter_profile, "filter"),
                         start_profile(tuple(estimate), inst, profile_offset_s), estimate=tuple(estimate))
    nav = Navigator(cfg)
    out = run(cfg, sim.imu, sim.fixes, _navigator=nav)
    return out.installation, out, sim, nav


def errors(est: dict, inst: Installation = TRUTH) -> tuple[np.ndarray, np.ndarray]:
    """(errors, σ) of lever x, y, z (m) and the time offset (s)."""
    e = np.r_[np.asarray(est["lever_arm_b_m"]) - np.asarray(inst.lever_arm_b_m), est["time_offset_s"] - inst.time_offset_s]
    s = np.r_[est["lever_arm_b_m_sigma"], est["time_offset_s_sigma"]]
    return e, s


def main(argv=None) -> int:
    from ins.nav.installation import parse_estimate

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    p.add_argument("--duration", type=float, default=400.0)
    p.add_argument("--gnss", choices=sorted(GNSS), default="rtk")
    p.add_argument("--rate", type=float, default=5.0, help="GNSS rate, Hz")
    p.add_argument("--estimate", type=parse_estimate, default=("lever_arm", "time_offset"))
    p.add_argument("--truth-offset", type=float, default=TRUTH.time_offset_s, help="simulated offset τ (s)")
    p.add_argument("--profile-offset", type=float, default=None,
                   help="the offset the profile starts from (s; default: 50 ms short of the truth, or 0 with the lever arm)")
    p.add_argument("--filter-profile", default="filter", help="filter profile (bundled name or path)")
    a = p.parse_args(argv)
    inst = replace(TRUTH, time_offset_s=a.truth_offset)
    names = ("lever_x_m", "lever_y_m", "lever_z_m", "time_offset_s")
    worst = np.zeros(4)
    for s in a.seeds:
        est, out, sim, _ = one(s, a.duration, a.gnss, a.rate, a.estimate, inst, a.profile_offset, a.filter_profile)
        _, base, _, _ = one(s, a.duration, a.gnss, a.rate, (), inst, None, a.filter_profile)  # the truth held: the best a profile can do
        t_from = sim.truth.t_s[0] + a.duration / 2.0  # the second half: the states have converged
        h_est = horizontal_error_m(out.solution, sim.truth, t_from)
        h_base = horizontal_error_m(base.solution, sim.truth, t_from)
        gated = lambda o: sum(1 for i in o.innovations if i.kind == "gnss_pos" and not i.accepted)  # noqa: E731
        e, sig = errors(est, inst)
        r = np.where(sig > 0, np.abs(e) / np.where(sig > 0, sig, 1.0), 0.0)
        worst = np.maximum(worst, r)
        print(f"seed {s}: " + "  ".join(f"{n} {x:+.4f}±{q:.4f}" for n, x, q in zip(names, e, sig))
              + f" | horizontal error 2nd half rms {np.sqrt(np.mean(h_est ** 2)):.3f} m (the true installation "
                f"held: {np.sqrt(np.mean(h_base ** 2)):.3f} m), fixes gated {gated(out)} (held: {gated(base)})")
    print("worst |err|/σ: " + "  ".join(f"{n} {x:.2f}" for n, x in zip(names, worst)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
