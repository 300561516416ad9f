"""Installation calibration from a GNSS-on log: time offset, mounting, lever arm, NHC point.

Stages (docs/calibration.md says why each is done this way):

1. coarse, from raw streams (:mod:`ins.calib.coarse`): the IMU's down axis (rests), the time
   offset (course increments vs rate about the down axis) and the IMU's yaw in the vehicle
   (horizontal specific force vs GNSS acceleration) — enough to navigate without a prior;
2. time offset and lever arm by the prediction-error method over the filter's own innovations
   (:mod:`ins.calib.fit`);
3. the vehicle frame (pitch and yaw of the velocity in body axes), the suspension pitch gradient
   and the NHC point (IMU to the point that does not slip) from the solution at the fitted θ
   (:mod:`ins.calib.vehicle`), for wheeled platforms.

The result's mounting is one rotation IMU → vehicle (written as ``imu_to_body_rpy_deg``, with
``body_to_vehicle_rpy_deg`` zero: the body frame *is* the vehicle frame), its lever arm and NHC
point in those axes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ins.calib import coarse
from ins.calib.fit import TH_LEVER, TH_TAU, calibration_filter, fit
from ins.calib.signals import ImuIntegrals, gnss_kinematics
from ins.calib.vehicle import vehicle_fit
from ins.config import Profile, loads_profile, with_values
from ins.rotation import dcm_to_euler, mounting_dcm, rot_z

#: the fit leaves out the innovations of this long after the start of motion (the heading's
#: convergence), or of the first third of the moving log if that is shorter (s)
SETTLE_S = 60.0
#: σ above which a lever-arm axis is called not observable by the log (m)
LEVER_OBSERVABLE_SIGMA_M = 0.1


@dataclass
class Calibration:
    time_offset_s: float
    time_offset_s_sigma: float
    mounting_rpy_deg: np.ndarray  # IMU → vehicle (= body), passive Rx·Ry·Rz
    mounting_rpy_deg_sigma: np.ndarray
    lever_arm_b_m: np.ndarray
    lever_arm_b_m_sigma: np.ndarray
    nhc_point_b_m: np.ndarray | None
    nhc_point_b_m_sigma: np.ndarray | None
    pitch_gradient_deg_per_mps2: float | None
    pitch_gradient_deg_per_mps2_sigma: float | None
    platform: str
    observability: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)

    def mounting_profile(self, name: str = "calibrated", source: str = "ins-calibrate") -> Profile:
        from ins.config import dumps_toml

        veh = {"body_to_vehicle_rpy_deg": [0.0, 0.0, 0.0]}
        if self.pitch_gradient_deg_per_mps2 is not None:
            veh["pitch_gradient_deg_per_mps2"] = round(float(self.pitch_gradient_deg_per_mps2), 4)
        if self.nhc_point_b_m is not None:
            veh["nhc_point_b_m"] = [round(float(x), 4) for x in self.nhc_point_b_m]
        data = {"kind": "mounting", "name": name, "source": source, "platform": {"type": self.platform},
                "imu": {"imu_to_body_rpy_deg": [round(float(x), 4) for x in self.mounting_rpy_deg],
                        "time_offset_s": round(float(self.time_offset_s), 5)},
                "antenna": {"lever_arm_b_m": [round(float(x), 4) for x in self.lever_arm_b_m]},
                "vehicle": veh}
        return loads_profile(dumps_toml(data), f"<{name}>", "mounting")


def rpy_of(C_b_imu: np.ndarray) -> np.ndarray:
    """``imu_to_body_rpy_deg`` of a DCM (inverse of :func:`ins.rotation.mounting_dcm`)."""
    return np.degrees(dcm_to_euler(np.asarray(C_b_imu).T))


def velocity_lag_s(filter_profile: Profile, gnss_profile: Profile | None) -> float:
    """The receiver's velocity lag as the navigator reads it (filter profile, else receiver's)."""
    lag = float(filter_profile.si("gnss.velocity_lag_s", 0.0))
    if not lag and gnss_profile is not None:
        lag = float(gnss_profile.si("timing.velocity_lag_s", 0.0))
    return lag


def _lagged(fixes, lag: float):
    """Fixes whose velocities are moved to the time they refer to (t − lag); positions unchanged
    (the coarse stage uses either, never both from one fix)."""
    from dataclasses import replace

    if not lag:
        return fixes
    return [replace(f, t_s=f.t_s - lag) if f.has_velocity else f for f in fixes]


def _settled(spans, settle_s: float) -> float:
    """GPS time from which the fit uses innovations: ``settle_s`` after the first span in motion,
    at most a third of the way through the moving log."""
    if not len(spans):
        return -math.inf
    t0, t1 = float(spans.t0_s[0]), float(spans.t1_s[-1])
    return t0 + min(settle_s, (t1 - t0) / 3.0)


def _navigate(imu, fixes, imu_profile, filter_profile, gnss_profile, mounting_profile):
    from ins.nav.feed import run
    from ins.pipeline import PipelineConfig

    return run(PipelineConfig(imu_profile, filter_profile, mounting_profile, gnss_profile, hold_s=0.0), imu, fixes)


def calibrate(imu, fixes, *, imu_profile: Profile, filter_profile: Profile, gnss_profile: Profile | None = None,
              platform: str = "wheeled", max_offset_s: float = 1.0, log=None,
              settle_s: float = SETTLE_S, lever_z_m: float = 0.0, fit_lever_z: bool = False) -> Calibration:
    """Calibrate the installation from an IMU batch (IMU axes, IMU clock) and its GNSS fixes."""
    say = log or (lambda s: None)
    lag = velocity_lag_s(filter_profile, gnss_profile)
    spans = gnss_kinematics(_lagged(fixes, lag))
    ints = ImuIntegrals.of(imu)
    down = coarse.down_axis(imu, fixes)
    tau0 = coarse.time_offset_accel(ints, down.C_l_imu, spans, max_offset_s=max_offset_s)
    if not math.isfinite(tau0.sigma):
        say(f"coarse time offset {tau0.note}; starting the fit from 0")
        tau0 = coarse.Estimate(0.0, np.inf, tau0.note)
    yaw0 = coarse.yaw_about_down(ints, down.C_l_imu, spans, tau0.value)
    if not math.isfinite(yaw0.sigma):
        raise ValueError(f"the IMU's heading in the vehicle cannot be found: {yaw0.note}")
    C0 = rot_z(yaw0.value) @ down.C_l_imu
    say(f"coarse: down axis from {'rests' if down.at_rest else 'the whole log'} ({down.samples} samples), "
        f"time offset {tau0.value:+.3f} ± {tau0.sigma:.3f} s ({tau0.note}), "
        f"mounting rpy {np.array2string(rpy_of(C0), precision=2)}° (yaw ± {math.degrees(yaw0.sigma):.2f}°)")

    fp = calibration_filter(filter_profile)
    mount0 = loads_profile(f'kind = "mounting"\nname = "coarse"\n[platform]\ntype = "other"\n'
                           f'[imu]\nimu_to_body_rpy_deg = {list(map(float, rpy_of(C0)))}\n', "<coarse>", "mounting")

    def mount_at(theta):
        return with_values(mount0, {"imu.time_offset_s": float(theta[TH_TAU]),
                                    "antenna.lever_arm_b_m": [float(x) for x in theta[TH_LEVER]]})

    def run(theta):
        return _navigate(imu, fixes, imu_profile, fp, gnss_profile, mount_at(theta))

    say("time offset and lever arm (maximum likelihood over the GNSS position innovations):")
    # the vertical lever arm is fitted only on request: a car's roll and pitch barely move it, and
    # on simulated MEMS drives its fit was biased by 2–6σ (docs/calibration.md)
    res = fit(run, [tau0.value, 0.0, 0.0, float(lever_z_m)], log=say,
              t_min_s=_settled(spans, settle_s), tau_step_s=2.0 * float(np.median(imu.dt_s)),
              free=(True, True, True, bool(fit_lever_z)))
    tau, lever = float(res.theta[TH_TAU]), res.theta[TH_LEVER].copy()
    sig = res.sigma
    veh = None
    if platform == "wheeled":
        # the vehicle frame is as good as the solution's attitude: the smoothed one (RTS over the
        # whole log) has the heading of the drive's best-observed stretches everywhere
        from ins.pipeline import PipelineConfig
        from ins.smoother import smooth

        sol = smooth(PipelineConfig(imu_profile, fp, mount_at(res.theta), gnss_profile, hold_s=0.0), imu,
                     fixes).solution
        veh = vehicle_fit(sol, imu, C0, tau)
    C = C0
    rpy_sigma = np.degrees([down.sigma_rad, down.sigma_rad, yaw0.sigma])
    obs = {"time_offset_s": f"{res.n} whitened GNSS innovations; coarse estimate {tau0.value:+.3f} s from the "
                            f"turns ({tau0.note})",
           "roll": "not observable from the motion of a vehicle that does not slip sideways: the down axis "
                   f"at the {'rests' if down.at_rest else 'whole log (no rest)'} with the vehicle assumed "
                   "level; a cross-slope of the ground is an error of this size"}
    nhc_point = nhc_sigma = grad = grad_sigma = None
    if veh is not None:
        C_vb = mounting_dcm([0.0, math.degrees(veh.pitch_rad), math.degrees(veh.yaw_rad)])
        C = C_vb @ C0
        lever = C_vb @ lever
        rpy_sigma = np.degrees([down.sigma_rad, veh.pitch_sigma_rad, veh.yaw_sigma_rad])
        nhc_point = np.array([veh.nhc_point_x_m, 0.0, 0.0])
        nhc_sigma = np.array([veh.nhc_point_x_sigma_m, np.inf, np.inf])
        grad = math.degrees(veh.pitch_gradient_rad_per_mps2)
        grad_sigma = math.degrees(veh.pitch_gradient_sigma)
        obs.update(_vehicle_observability(veh))
    else:
        obs.update(pitch="the down axis at rest (no vehicle fit: platform is not wheeled or too few moving epochs)",
                   yaw=f"horizontal specific force vs GNSS acceleration ({yaw0.note})")
    sig_lever = sig[TH_LEVER].copy()
    if not fit_lever_z:
        sig_lever[2] = np.inf
        obs["lever_arm_z"] = (f"not fitted, held at {lever_z_m:+.3f} m (give it, or ask for its fit): only the "
                              "roll and pitch changes move a vertical lever arm, and a fit of it from a MEMS "
                              "IMU in a car is biased (docs/calibration.md)")
    for ax, s_ax in zip("xyz", sig_lever):
        if math.isfinite(s_ax) and s_ax > LEVER_OBSERVABLE_SIGMA_M:
            obs[f"lever_arm_{ax}"] = (f"weakly observable (σ {s_ax:.2f} m): the log's rotations did not "
                                      f"move the antenna enough along {ax} relative to the IMU")
    return Calibration(time_offset_s=tau, time_offset_s_sigma=float(sig[TH_TAU]), mounting_rpy_deg=rpy_of(C),
                       mounting_rpy_deg_sigma=rpy_sigma, lever_arm_b_m=lever, lever_arm_b_m_sigma=sig_lever.copy(),
                       nhc_point_b_m=nhc_point, nhc_point_b_m_sigma=nhc_sigma, pitch_gradient_deg_per_mps2=grad,
                       pitch_gradient_deg_per_mps2_sigma=grad_sigma, platform=platform, observability=obs,
                       diagnostics={"fit_iterations": res.iterations, "fit_runs": res.runs,
                                    "fit_converged": res.converged, "rms_whitened_innovation": res.rms,
                                    "coarse_time_offset_s": tau0.value,
                                    "coarse_mounting_rpy_deg": [float(x) for x in rpy_of(C0)],
                                    "velocity_lag_s": lag,
                                    "side_slip_deg_per_mps2": None if veh is None
                                    else _num(math.degrees(veh.slip_rad_per_mps2)),
                                    "side_slip_deg_per_mps2_sigma": None if veh is None
                                    else _num(math.degrees(veh.slip_sigma))})


def _vehicle_observability(veh) -> dict:
    """What the vehicle fit's log excited, per quantity (calibration.json ``observability``)."""
    return dict(pitch=f"the velocity's direction in body axes over {veh.n} epochs above 3 m/s "
                      "(the solution's pitch σ included)",
                yaw=f"the velocity's direction in body axes over {veh.n} epochs (the solution's heading σ "
                    "included)",
                nhc_point_b_m=f"x from the lateral velocity in turns (turn rate rms "
                              f"{math.degrees(veh.turn_rate_rms_rps):.1f} °/s), beside the tyres' side slip "
                              f"({math.degrees(veh.slip_rad_per_mps2):+.3f} ± "
                              f"{math.degrees(veh.slip_sigma):.3f} ° per m/s² of lateral acceleration, "
                              "not a point: the filter's NHC does not model it); y and z would need roll and "
                              "pitch rates a car does not have: not estimated (0)",
                pitch_gradient_deg_per_mps2=f"vertical velocity vs along-track acceleration (rms "
                                            f"{veh.accel_rms_mps2:.2f} m/s²)")


def _num(x):
    """JSON number, or null for a σ that is not finite (not observable)."""
    x = float(x)
    return x if math.isfinite(x) else None


def to_json(cal: Calibration, log_path: str = "") -> dict:
    """calibration.json: each quantity and its ``_sigma`` (null: not observable), the observability
    notes and the fit's diagnostics."""
    def vec(v):
        return None if v is None else [_num(x) for x in v]

    return {"log": str(log_path), "platform": cal.platform,
            "time_offset_s": _num(cal.time_offset_s), "time_offset_s_sigma": _num(cal.time_offset_s_sigma),
            "mounting_rpy_deg": vec(cal.mounting_rpy_deg), "mounting_rpy_deg_sigma": vec(cal.mounting_rpy_deg_sigma),
            "lever_arm_b_m": vec(cal.lever_arm_b_m), "lever_arm_b_m_sigma": vec(cal.lever_arm_b_m_sigma),
            "nhc_point_b_m": vec(cal.nhc_point_b_m), "nhc_point_b_m_sigma": vec(cal.nhc_point_b_m_sigma),
            "pitch_gradient_deg_per_mps2": None if cal.pitch_gradient_deg_per_mps2 is None
            else _num(cal.pitch_gradient_deg_per_mps2),
            "pitch_gradient_deg_per_mps2_sigma": None if cal.pitch_gradient_deg_per_mps2_sigma is None
            else _num(cal.pitch_gradient_deg_per_mps2_sigma),
            "conventions": {"time_offset_s": "t_gps = t_imu + time_offset_s",
                            "mounting_rpy_deg": "IMU axes to vehicle (= body) FRD axes, C = Rx(r)·Ry(p)·Rz(y) "
                                                "passive, f_b = C·f_imu (the mounting profile's imu_to_body_rpy_deg)",
                            "lever_arm_b_m": "antenna phase centre from the IMU, body FRD",
                            "nhc_point_b_m": "the point that does not slip (rear-axle centre) from the IMU, body FRD"},
            "observability": dict(cal.observability), "diagnostics": dict(cal.diagnostics)}


def format_report(cal: Calibration) -> str:
    def pm(v, s, unit, fmt="{:+.3f}"):
        return f"{fmt.format(v)} ± {s:.3f} {unit}" if math.isfinite(s) else f"{fmt.format(v)} {unit} (not observable)"

    r, rs = cal.mounting_rpy_deg, cal.mounting_rpy_deg_sigma
    lines = [f"time offset     {pm(cal.time_offset_s, cal.time_offset_s_sigma, 's', '{:+.4f}')}  (t_gps = t_imu + τ)",
             "mounting rpy    " + ", ".join(pm(r[i], rs[i], "°", "{:+.2f}") for i in range(3)),
             "lever arm       " + ", ".join(pm(cal.lever_arm_b_m[i], cal.lever_arm_b_m_sigma[i], "m")
                                         for i in range(3))]
    if cal.nhc_point_b_m is not None:
        lines.append(f"NHC point x     {pm(cal.nhc_point_b_m[0], cal.nhc_point_b_m_sigma[0], 'm')}")
    if cal.pitch_gradient_deg_per_mps2 is not None:
        lines.append(f"pitch gradient  {pm(cal.pitch_gradient_deg_per_mps2, cal.pitch_gradient_deg_per_mps2_sigma, '°/(m/s²)')}")
    lines += [f"  {k}: {v}" for k, v in cal.observability.items()]
    return "\n".join(lines)
