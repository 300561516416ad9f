"""The vehicle-frame fit of ins-calibrate, term by term, on a log and its calibration.json.

    PYTHONPATH=. .venv/bin/python tools/calibration_vehicle_terms.py LOG.mcap CAL_DIR

Re-navigates the log as ins-calibrate's stage 3 does (the calibration filter, RTS smoother, the
coarse mounting, the fitted τ and lever arm from CAL_DIR/calibration.json), then fits the lateral
velocity in body axes v_y several ways, to see what the yaw ψ and the NHC point l_x depend on:

- all moving epochs, v_y = ψ·v_x − ω_z·l_x (ins.calib.vehicle);
- straights only (|ω_z| < 2 °/s): ψ alone;
- with a tyre-slip term: v_y = ψ·v_x − ω_z·l_x + c·ω_z·v_x² (a slip angle proportional to the
  lateral acceleration ω_z·v_x, as the linear tyre model has it);
- speed bands: l_x per band (a fixed point would give one l_x at every speed);
- each half of the log.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log")
    p.add_argument("cal_dir")
    a = p.parse_args(argv)
    from ins.calib.fit import calibration_filter
    from ins.config import with_values
    from ins.calib.signals import ImuIntegrals
    from ins.calib.vehicle import _lstsq
    from ins.config import loads_profile
    from ins.pipeline import PipelineConfig
    from ins.replay import load_log, pipeline_config
    from ins.rotation import euler_to_dcm, mounting_dcm
    from ins.smoother import smooth

    cal = json.loads((Path(a.cal_dir) / "calibration.json").read_text())
    loaded = load_log(a.log)
    cfg = pipeline_config(loaded.profiles, source=a.log)
    rpy0 = cal["diagnostics"]["coarse_mounting_rpy_deg"]
    C0 = mounting_dcm(rpy0)
    tau = cal["time_offset_s"]
    # the lever arm in calibration.json is in vehicle axes; stage 3 navigated with it in coarse axes
    C_vb = mounting_dcm(cal["mounting_rpy_deg"]) @ C0.T
    lever = C_vb.T @ np.array([x or 0.0 for x in cal["lever_arm_b_m"]])
    mount = loads_profile(f'kind = "mounting"\nname = "coarse"\n[platform]\ntype = "other"\n'
                          f'[imu]\nimu_to_body_rpy_deg = {list(map(float, rpy0))}\n', "<coarse>", "mounting")
    mount = with_values(mount, {"imu.time_offset_s": float(tau), "antenna.lever_arm_b_m": [float(x) for x in lever]})
    fp = calibration_filter(cfg.filter_profile)
    sol = smooth(PipelineConfig(cfg.imu_profile, fp, mount, cfg.gnss_profile, hold_s=0.0), loaded.imu,
                 loaded.fixes).solution
    rate, skip = 10.0, 30.0
    t = np.arange(sol.t_s[0] + skip, sol.t_s[-1], 1.0 / rate)
    k = np.clip(np.searchsorted(sol.t_s, t), 0, len(sol.t_s) - 1)
    C = np.stack([euler_to_dcm(*r) for r in sol.rpy_rad[k]])
    v_b = np.einsum("nji,nj->ni", C, sol.v_ned_mps[k])
    ints = ImuIntegrals.of(loaded.imu)
    h = 0.5 / rate
    w = ints.mean_over("omega", t - h, t + h, tau) @ C0.T - sol.b_g_rps[k]
    speed = np.linalg.norm(sol.v_ned_mps[k, :2], axis=1)
    m = (speed > 3.0) & np.isfinite(w).all(1) & np.isfinite(v_b).all(1)
    vx, vy, wz = v_b[m, 0], v_b[m, 1], w[m, 2]
    tm = t[m]

    def show(name, A, y, labels, scale):
        x, s = _lstsq(A, y)
        print(f"{name:<44}" + "  ".join(f"{lab} {xi * sc:+.3f} ± {si * sc:.3f}" for lab, xi, si, sc in
                                        zip(labels, x, s, scale)) + f"   (n {len(y)})")
        return x

    d = np.degrees(1.0)
    print(f"{m.sum()} epochs above 3 m/s; turn rate rms {np.degrees(np.sqrt(np.mean(wz ** 2))):.1f} °/s; "
          f"mean ω_z·v_x² {np.mean(wz * vx ** 2):+.3f} m²/s³ (0 for a drive with as many left as right turns)")
    print("(yaw ψ in the coarse body frame: the calibration writes it into the mounting)")
    show("all epochs: ψ, l_x", np.stack([vx, -wz], 1), vy, ["ψ°", "l_x m"], [d, 1])
    st = np.abs(wz) < np.radians(2.0)
    show("straights (|ω_z| < 2°/s): ψ", vx[st, None], vy[st], ["ψ°"], [d])
    show("all epochs + slip c·ω_z·v_x²", np.stack([vx, -wz, wz * vx ** 2], 1), vy, ["ψ°", "l_x m", "c s²/m"],
         [d, 1, 1])
    for lo, hi in ((3, 6), (6, 10), (10, 20)):
        b = (vx >= lo) & (vx < hi)
        show(f"speed {lo}-{hi} m/s: ψ, l_x", np.stack([vx[b], -wz[b]], 1), vy[b], ["ψ°", "l_x m"], [d, 1])
    half = np.median(tm)
    for nm, hm in (("first half", tm < half), ("second half", tm >= half)):
        show(f"{nm}: ψ, l_x", np.stack([vx[hm], -wz[hm]], 1), vy[hm], ["ψ°", "l_x m"], [d, 1])
        sh = hm & st
        show(f"{nm}, straights: ψ", vx[sh, None], vy[sh], ["ψ°"], [d])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
