"""GNSS-outage study on drive-0708 (the navigation protocol: docs/navigation.md), printing its figures.

Protocol: GNSS withheld for D = 10, 30, 60 s windows every 90 s from 60 s after the start of
motion (one filter run per D, all its windows in that run); at each window's end the horizontal
and vertical error of the antenna position against the withheld RTK fix, and the filter's σ there.
"Inside 3σ" is horizontal error ≤ 3·σ_h with σ_h = √((σ_N² + σ_E²)/2) (the per-axis σ of a
circular error: P = 98.9 % for a consistent filter) and |vertical| ≤ 3σ_D.

    PYTHONPATH=. .venv/bin/python tools/drive_study.py [--data ../shared/data/drive-0708]
        [--imu drive-0708-imu] [--filter filter] [--mounting drive-0708] [--durations 10 30 60]
    PYTHONPATH=. .venv/bin/python tools/drive_study.py --gnss drive-0708-rtk --vehicle
        (the NHC's pitch gradient, vehicle frame and vertical σ, measured on the GNSS-on drive: no outage used)
    PYTHONPATH=. .venv/bin/python tools/drive_study.py --gnss drive-0708-rtk --time-offset
        (the IMU time offset: least innovation NIS of the GNSS-on drive, no outage used)
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from gnss.geodesy import geodetic_to_ned  # noqa: E402
from ins.calib.series import acf_sum_to_first_zero, lowpass_first_order  # noqa: E402
from ins.config import resolve_profile  # noqa: E402
from ins.pipeline import PipelineConfig, run  # noqa: E402
from ins.rotation import euler_to_dcm  # noqa: E402

DEFAULT_DATA = REPO.parent / "shared" / "data" / "drive-0708"


@dataclass
class OutageResult:
    duration_s: float
    t0_s: float
    t1_s: float
    err_h_m: float
    err_v_m: float
    sigma_h_m: float  # per-axis horizontal σ, √((σN²+σE²)/2)
    sigma_v_m: float

    @property
    def inside_3sigma(self) -> bool:
        return self.err_h_m <= 3 * self.sigma_h_m and abs(self.err_v_m) <= 3 * self.sigma_v_m


def motion_start(fixes, speed_mps: float = 1.0) -> float:
    for f in fixes:
        if f.has_velocity and math.hypot(f.v_ned_mps[0], f.v_ned_mps[1]) > speed_mps:
            return float(f.t_s)
    raise ValueError("the vehicle never moves")


def outage_windows(fixes, duration_s: float, first_after_s: float = 60.0, every_s: float = 90.0,
                   count: int | None = 5):
    t_m = motion_start(fixes)
    t_end = fixes[-1].t_s
    out = []
    t0 = t_m + first_after_s
    while t0 + duration_s < t_end - 1.0 and (count is None or len(out) < count):
        # withheld: t0 ≤ t ≤ t0 + D (the filter's interval is half-open, hence the 1 ms), so the
        # fix at the window's end is a withheld reference, as ins-outage does
        out.append((t0, t0 + duration_s + 1e-3))
        t0 += every_s
    return out


def _interp_solution(sol, t):
    i = int(np.searchsorted(sol.t_s, t))
    i = min(max(i, 1), len(sol.t_s) - 1)
    a = (t - sol.t_s[i - 1]) / (sol.t_s[i] - sol.t_s[i - 1])
    lerp = lambda x: x[i - 1] + a * (x[i] - x[i - 1])  # noqa: E731
    return lerp(sol.lat_rad), lerp(sol.lon_rad), lerp(sol.h_m), lerp(sol.rpy_rad), lerp(sol.sigma)


def evaluate(out, fixes, windows, lever_arm_b_m, duration_s):
    sol = out.solution
    by_t = {round(f.t_s, 3): f for f in fixes}
    res = []
    for t0, t1 in windows:
        # the reference: the last withheld fix, i.e. the one at the window's end t0 + D (the
        # error after D seconds, not after D − 0.25 s: it grows ~quadratically, 5 % at 10 s)
        cand = [f for f in fixes if t0 <= f.t_s < t1]
        ref = cand[-1] if cand else by_t.get(round(t1, 3))
        lat, lon, h, rpy, sig = _interp_solution(sol, ref.t_s)
        C = euler_to_dcm(*rpy)
        ned_ant = geodetic_to_ned(lat, lon, h, ref.lat_rad, ref.lon_rad, ref.h_m)[0] + C @ lever_arm_b_m
        res.append(OutageResult(duration_s, t0, t1, float(math.hypot(ned_ant[0], ned_ant[1])), float(ned_ant[2]),
                                float(math.sqrt((sig[0] ** 2 + sig[1] ** 2) / 2)), float(sig[2])))
    return res


def study(data_dir=DEFAULT_DATA, imu="drive-0708-imu", filt="filter", mount="drive-0708", durations=(10, 30, 60),
          gnss=None, count=5, verbose=True, cfg_overrides=None):
    from ins.config import mounting as mounting_view
    from ins.importers.rtklib import load_drive0708

    imu_b, fixes = load_drive0708(data_dir)
    ip = resolve_profile(imu, "imu")
    fp = resolve_profile(filt, "filter")
    mp = resolve_profile(mount, "mounting")
    gp = resolve_profile(gnss, "gnss") if gnss else None
    lever = mounting_view(mp).lever_arm_b_m
    allres = {}
    for D in durations:
        w = outage_windows(fixes, D, count=count)
        cfg = PipelineConfig(ip, fp, mp, gp, withheld=w, **(cfg_overrides or {}))
        t = time.process_time()
        out = run(cfg, imu_b, fixes)
        cpu = time.process_time() - t
        r = evaluate(out, fixes, w, lever, D)
        allres[D] = r
        if verbose:
            eh = np.array([x.err_h_m for x in r])
            ev = np.array([x.err_v_m for x in r])
            ins = sum(x.inside_3sigma for x in r)
            print(f"D={D:3.0f} s  horizontal error mean {eh.mean():6.2f} m  max {eh.max():6.2f} m   "
                  f"vertical |mean| {np.abs(ev).mean():5.2f} m   inside 3σ {ins}/{len(r)}   ({cpu:.1f} s CPU)")
            for x in r:
                print(f"    t0 {x.t0_s - r[0].t0_s:6.1f} s  e_h {x.err_h_m:6.2f} m (σ {x.sigma_h_m:5.2f})  "
                      f"e_v {x.err_v_m:6.2f} m (σ {x.sigma_v_m:5.2f})  {'ok' if x.inside_3sigma else 'OUTSIDE 3σ'}")
    if verbose:
        flat = [x for r in allres.values() for x in r]
        print(f"all: {sum(x.inside_3sigma for x in flat)}/{len(flat)} outage-end errors inside 3σ")
    return allres


def _white_equivalent(resid, dt_s, period_s):
    """(σ, τ_c, σ per update) of a constraint's violations ``resid`` (NaN where not used), sampled
    every ``dt_s``: σ their std, τ_c the integral correlation time (autocorrelation summed to
    its first zero crossing), and σ·√(2τ_c/period) the white-noise σ that carries the same
    information when the constraint is fused every ``period_s`` as if independent."""
    r = np.asarray(resid, dtype=float)
    sig = float(np.nanstd(r))
    tau_c = dt_s * (0.5 + acf_sum_to_first_zero(r, 200))
    return sig, float(tau_c), float(sig * math.sqrt(2 * tau_c / period_s))


def vehicle_study(data_dir=DEFAULT_DATA, imu="drive-0708-imu", filt="filter", mount="drive-0708", gnss=None,
                  min_speed_mps=3.0, skip_s=100.0, verbose=True):
    """The NHC's vehicle figures from GNSS-on data only (no withheld window, NHC off).

    The GNSS velocity (at its lagged time) is rotated into the body frame with the GNSS-aided
    attitude; on samples above ``min_speed_mps`` (after ``skip_s`` of convergence):
    - pitch gradient: regression of the velocity's body pitch angle v_z/v on the low-passed
      longitudinal acceleration a_x = f_x + g·C[2,0] (the suspension squats and dives);
    - vertical NHC σ per update: std σ_m of v_z after that model and its integral correlation
      time τ_c (autocorrelation summed to the first zero crossing) give the white-equivalent
      σ_m·√(2τ_c/Δt) at the NHC period Δt.
    """
    from dataclasses import replace
    from ins import eskf
    from ins.config import mounting as mounting_view
    from ins.importers.rtklib import load_drive0708

    imu_b, fixes = load_drive0708(data_dir)
    ip, fp, mp = resolve_profile(imu, "imu"), resolve_profile(filt, "filter"), resolve_profile(mount, "mounting")
    gp = resolve_profile(gnss, "gnss") if gnss else None
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in fp.data.items()}
    data.setdefault("nhc", {})["enabled"] = False
    fp_off = replace(fp, data=data)
    sol = run(PipelineConfig(ip, fp_off, mp, gp), imu_b, fixes).solution
    m = mounting_view(mp)
    lag = float(fp.si("gnss.velocity_lag_s", 0.0)) or (float(gp.si("timing.velocity_lag_s", 0.0)) if gp else 0.0)
    t_imu = imu_b.t_s + m.imu_time_offset_s
    f_b = imu_b.f_ib_b_mps2 @ m.C_b_imu.T
    t_v = np.array([f.t_s for f in fixes]) - lag
    v_n = np.array([f.v_ned_mps for f in fixes])
    ok = (t_v > sol.t_s[0] + skip_s) & (t_v < sol.t_s[-1]) & np.all(np.isfinite(v_n), axis=1)
    rpy = np.stack([np.interp(t_v, sol.t_s, np.unwrap(sol.rpy_rad[:, k])) for k in range(3)], 1)
    v_b = np.array([euler_to_dcm(*r).T @ v for r, v in zip(rpy, v_n)])
    speed = np.linalg.norm(v_n, axis=1)
    sel = ok & (speed > min_speed_mps)
    pitch = np.interp(t_imu, sol.t_s, sol.rpy_rad[:, 1])
    b_ax = np.interp(t_imu, sol.t_s, sol.b_a_mps2[:, 0])
    a_x = f_b[:, 0] - b_ax - 9.796 * np.sin(pitch)  # C[2,0] = −sin θ
    dt = float(np.median(np.diff(t_imu)))
    a_q = np.interp(t_v, t_imu, lowpass_first_order(a_x, dt, eskf.NHC_AX_TAU_S))
    y = v_b[sel, 2] / speed[sel]
    A = np.stack([a_q[sel], np.ones(sel.sum())], 1)
    grad, offset = np.linalg.lstsq(A, y, rcond=None)[0]
    half = np.median(t_v[sel])
    halves = []
    for h in (t_v[sel] < half, t_v[sel] >= half):
        halves.append(np.degrees(np.linalg.lstsq(A[h], y[h], rcond=None)[0][0]))
    dt_v = float(np.median(np.diff(t_v)))
    period = 1.0 / float(fp.si("nhc.rate_hz", 10.0))
    sig_m, tau_c, sig_upd = _white_equivalent(np.where(sel, v_b[:, 2] - speed * grad * a_q, np.nan), dt_v, period)
    # constant yaw of the velocity in body axes, on straights only (in turns the IMU's offset
    # from the rear axle adds ω_z × lever, which is not a mounting angle)
    course = np.unwrap(np.arctan2(v_n[:, 1], v_n[:, 0]))
    course_rate = np.gradient(course, t_v)
    straight = sel & (np.abs(course_rate) < np.radians(2.0))
    yaw_off = float(np.median(np.arctan2(v_b[straight, 1], v_b[straight, 0])))
    # The vehicle frame that makes the mean constraint zero: v_v = C_vb v_b with C_vb =
    # Rx(r)Ry(p)Rz(y) passive (ins.rotation.mounting_dcm) gives v_v,z = sin p v_x + cos p v_z and
    # v_v,y = −sin y v_x + cos y v_y, so p = −(body pitch offset), y = +(body yaw offset).
    res = dict(pitch_gradient_deg_per_mps2=float(np.degrees(grad)), halves_deg_per_mps2=halves,
               pitch_offset_deg=float(np.degrees(offset)), yaw_offset_deg=float(np.degrees(yaw_off)),
               n_straight=int(straight.sum()),
               body_to_vehicle_rpy_deg=[0.0, float(-np.degrees(offset)), float(np.degrees(yaw_off))],
               vertical_sigma_meas_mps=sig_m, tau_c_s=float(tau_c),
               vertical_sigma_per_update_mps=float(sig_upd), n=int(sel.sum()))
    if verbose:
        print(f"GNSS-aided, NHC off, {res['n']} GNSS velocities above {min_speed_mps} m/s:")
        print(f"  pitch gradient {res['pitch_gradient_deg_per_mps2']:.3f} °/(m/s²) "
              f"(halves {halves[0]:.3f}, {halves[1]:.3f}); constant body-to-velocity pitch {res['pitch_offset_deg']:+.3f}°")
        print(f"  constant body-to-velocity yaw on straights {res['yaw_offset_deg']:+.3f}° ({res['n_straight']} velocities)")
        r = res["body_to_vehicle_rpy_deg"]
        print(f"  -> [vehicle] body_to_vehicle_rpy_deg = [{r[0]:.3f}, {r[1]:.3f}, {r[2]:.3f}]")
        print(f"  vertical NHC: σ_meas {sig_m:.3f} m/s, τ_c {tau_c:.2f} s -> σ per update at "
              f"{1 / period:.0f} Hz {sig_upd:.3f} m/s")
    return res


def time_offset_study(data_dir=DEFAULT_DATA, imu="drive-0708-imu", filt="filter", mount="drive-0708", gnss=None,
                      offsets_s=None, skip_s=100.0, verbose=True):
    """The IMU-to-GNSS time offset from the GNSS-on drive (no outage): the mean NIS of the position
    and velocity updates as a function of ``imu.time_offset_s``, and the vertex of a parabola
    through the least three points, on the whole drive and on each half.

    A wrong offset shifts every acceleration by δt, which the velocity updates see as a·δt and
    the position updates as the integral of it; the NIS is least where the IMU and the GNSS agree.
    """
    from dataclasses import replace
    from ins.importers.rtklib import load_drive0708

    imu_b, fixes = load_drive0708(data_dir)
    ip, fp, mp = resolve_profile(imu, "imu"), resolve_profile(filt, "filter"), resolve_profile(mount, "mounting")
    gp = resolve_profile(gnss, "gnss") if gnss else None
    if offsets_s is None:
        c = float(mp.get("imu.time_offset_s", 0.0))
        offsets_s = c + np.arange(-0.04, 0.0401, 0.01)
    rows = []
    for off in offsets_s:
        data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in mp.data.items()}
        data.setdefault("imu", {})["time_offset_s"] = float(off)
        out = run(PipelineConfig(ip, fp, replace(mp, data=data), gp), imu_b, fixes)
        t_a = out.solution.t_s[0] + skip_s
        inn = [i for i in out.innovations if i.t_s > t_a and i.accepted]
        t_mid = 0.5 * (t_a + out.solution.t_s[-1])
        row = [float(off)]
        for sel in (lambda i: True, lambda i: i.t_s < t_mid, lambda i: i.t_s >= t_mid):
            for kind in ("gnss_pos", "gnss_vel"):
                row.append(float(np.mean([i.nis for i in inn if i.kind == kind and sel(i)])))
        rows.append(row)
    a = np.array(rows)

    def vertex(x, y):
        k = int(np.clip(np.argmin(y), 1, len(y) - 2))
        c2, c1, _ = np.polyfit(x[k - 1:k + 2], y[k - 1:k + 2], 2)
        return float(-c1 / (2 * c2)) if c2 > 0 else float(x[np.argmin(y)])

    names = ["pos", "vel", "pos_1st_half", "vel_1st_half", "pos_2nd_half", "vel_2nd_half"]
    res = dict(offsets_s=a[:, 0].tolist(), nis={n: a[:, 1 + j].tolist() for j, n in enumerate(names)},
               best_s={n: vertex(a[:, 0], a[:, 1 + j]) for j, n in enumerate(names)})
    if verbose:
        print(f"GNSS-on drive, mean NIS of the accepted updates after {skip_s:.0f} s (3 dof each):")
        print("  offset (s)   pos    vel   | 1st half pos  vel | 2nd half pos  vel")
        for r in a:
            print(f"  {r[0]:+.3f}     {r[1]:6.3f} {r[2]:6.3f} |      {r[3]:6.3f} {r[4]:6.3f} |      {r[5]:6.3f} {r[6]:6.3f}")
        print("  least NIS at: " + ", ".join(f"{n} {v:+.3f} s" for n, v in res["best_s"].items()))
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(DEFAULT_DATA))
    ap.add_argument("--imu", default="drive-0708-imu")
    ap.add_argument("--filter", default="filter")
    ap.add_argument("--mounting", default="drive-0708")
    ap.add_argument("--gnss", default=None)
    ap.add_argument("--durations", type=float, nargs="+", default=[10, 30, 60])
    ap.add_argument("--vehicle", action="store_true",
                    help="measure the NHC's pitch gradient, vehicle frame and vertical σ from the GNSS-on drive instead")
    ap.add_argument("--time-offset", action="store_true",
                    help="measure the IMU time offset (least innovation NIS) on the GNSS-on drive instead")
    a = ap.parse_args(argv)
    if a.vehicle:
        vehicle_study(a.data, a.imu, a.filter, a.mounting, a.gnss)
        return
    if a.time_offset:
        time_offset_study(a.data, a.imu, a.filter, a.mounting, a.gnss)
        return
    study(a.data, a.imu, a.filter, a.mounting, a.durations, a.gnss)


if __name__ == "__main__":
    main()
