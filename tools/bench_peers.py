"""Benchmark against a peer: this project beside KF-GINS on the same drive, both as users run them.

    PYTHONPATH=. .venv/bin/python tools/bench_peers.py [LOG.mcap] [--out DIR] [--kfgins PATH]
                                                       [--repeat 3] [--convert-only]

KF-GINS (i2Nav-WHU, C++, github.com/i2Nav-WHU/KF-GINS) is a loosely coupled GNSS/INS EKF of 21
states fusing GNSS positions. This tool:

1. converts LOG (default ``examples/drive-0708.mcap``) into KF-GINS's inputs in DIR (default
   ``build/bench-peers``): ``imu.txt`` (seconds of week, Δθ rad, Δv m/s, body FRD: the log's IMU
   axes rotated by the mounting profile's C_b_imu, time moved onto GPS time by its
   ``imu.time_offset_s``), ``gnss.txt`` (seconds of week, lat °, lon °, h m, σN σE σD m: the
   usable fixes, antenna point) and ``kf-gins.yaml`` (paths, start time, initial state and σ,
   the IMU profile's noise in KF-GINS's units, the antenna lever arm);
2. with ``--kfgins PATH`` (a KF-GINS binary you built), times, alternately and ``--repeat``
   rounds each (≥ 3; each figure the least CPU of its rounds, CPU of the child process: user +
   system from ``getrusage(RUSAGE_CHILDREN)`` deltas), the whole processes
   ``python -m ins.cli.replay LOG --out DIR --no-progress`` and ``KF-GINS kf-gins.yaml``,
   and prints both, their ratio, the load average and the command lines;
3. times this project's filter alone in this process (``ins.replay.load_log`` →
   ``pipeline_config`` → ``feed``; the least of ``--repeat``). KF-GINS's filter share cannot be
   split out of its process without instrumenting it: the "Cost … s in total" it prints is the
   wall time of its whole ``main`` (configuration, reading, filter, writing three result files
   per IMU epoch), quoted as it prints it.

Without ``--kfgins``, or when that path does not exist, the KF-GINS side is skipped, said loudly
on stderr and in the report; the inputs are still written, this project's side timed, exit 0.
Exit 2 with one sentence on a bad argument (no such log, ``--kfgins`` not an executable file).
The report is printed and written to DIR/report.txt.

Building KF-GINS (Linux; it bundles Eigen 3, abseil-cpp and yaml-cpp in ThirdParty/)
-----------------------------------------------------------------------------------
From its README ("1.3 Compile under Linux"):

    sudo apt-get install cmake build-essential
    git clone https://github.com/i2Nav-WHU/KF-GINS.git && cd KF-GINS
    mkdir build && cd build && cmake ../ -DCMAKE_BUILD_TYPE=Release && make -j2
    cd .. && ./bin/KF-GINS ./dataset/kf-gins.yaml        # its demo, to check the build
    PYTHONPATH=. .venv/bin/python tools/bench_peers.py --kfgins /path/to/KF-GINS/bin/KF-GINS

What is not the same between the two runs (a speed comparison, not an accuracy one): this
project also fuses GNSS velocity, ZUPT/ZARU and the non-holonomic constraint, aligns itself from
the log's static start and writes trajectory.csv and nav.mcap at its output rate; KF-GINS fuses
positions only, starts from the state written in kf-gins.yaml (levelled from the static start,
yaw from the first GNSS course ≥ 3 m/s carried back to the start by the gyro, or the log's
/truth when it has one), takes the fixes' σ as the log gives them (this project floors them at
the filter profile's ``gnss.pos_sigma_floor_m``) and writes a row to each of three text files
at every IMU epoch. KF-GINS estimates scale factors too; with an IMU profile that has none,
their σ are 0 and those six states stay at zero (its checkCov only rejects negative variances).
"""
from __future__ import annotations

import argparse
import math
import os
import re
import resource
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba-cache"))
os.environ.setdefault("RERUN_ANALYTICS", "0")
os.environ.setdefault("MPLBACKEND", "Agg")

from ins.errors import InputError  # noqa: E402

LOG = REPO / "examples" / "drive-0708.mcap"
OUT = REPO / "build" / "bench-peers"
MIN_REPEAT = 3
#: horizontal GNSS speed (m/s) below which the vehicle counts as at rest for the levelled start
REST_SPEED_MPS = 0.3
#: the initial yaw is the course of the first fix at least this fast (σ_v⊥/speed ≈ 1° here)
COURSE_SPEED_MPS = 3.0
MG_TO_MGAL = 9.80665e-3 / 1e-5  # 1 mg = 980.665 mGal (KF-GINS's accelerometer-bias unit, 1e-5 m/s²)

# The keys KF-GINS reads and their units, from i2Nav-WHU/KF-GINS src/kf_gins.cpp (main() and
# loadConfig(): every key below is read with .as<...>() and a missing one ends the run, except
# the init*std σ of the IMU errors, which default to the imunoise σ) and its sample
# dataset/kf-gins.yaml (the unit comments). Found with the `search` tool (corpus code, query
# "KF-GINS kf-gins.yaml imunoise arw vrw gbstd corrtime antlever"). Conversions KF-GINS applies:
# arw deg/√h (× D2R/60 → rad/√s), vrw m/s/√h (/60), gbstd deg/h, abstd mGal (1e-5 m/s²),
# gsstd/asstd ppm, corrtime hours (× 3600; one correlation time for all IMU error states, Q =
# 2σ²/T like this project's Gauss–Markov bias), initgyrbias deg/h, initaccbias mGal, initatt
# deg (ZYX roll, pitch, yaw of C_bn, body FRD, NED), initpos deg, deg, m, initposstd m NED,
# antlever m (antenna phase centre in the IMU's forward-right-down frame). imudatarate is read
# as an int; endtime −1 means the end of the IMU file; starttime must not precede its first row.
REQUIRED_KEYS = ("imupath", "gnsspath", "outputpath", "imudatalen", "imudatarate", "starttime",
                 "endtime", "initpos", "initvel", "initatt", "initgyrbias", "initaccbias",
                 "initgyrscale", "initaccscale", "initposstd", "initvelstd", "initattstd",
                 "imunoise", "antlever")
IMUNOISE_KEYS = ("arw", "vrw", "gbstd", "abstd", "gsstd", "asstd", "corrtime")


@dataclass
class Converted:
    dir: Path
    imu_path: Path
    gnss_path: Path
    config_path: Path
    output_dir: Path
    n_imu: int
    n_fix: int
    config: dict
    notes: list[str] = field(default_factory=list)


# --- conversion ----------------------------------------------------------------------------------
def _imu_on_gps_time(imu, t_offset_s: float, notes: list[str]):
    """The log's IMU (still its own axes: write_imu rotates) on GPS time, with what
    ins.nav.intake does to samples it must not fuse: flagged or non-finite samples hold the last
    good rate over their interval (none yet: zero), samples whose time does not advance are
    dropped. On drive-0708 the 1138 flagged samples are repeats whose content equals the
    previous sample's, so holding the last good rate changes no number."""
    from ins.types import ImuBatch

    w, f = imu.omega_ib_b_rps.copy(), imu.f_ib_b_mps2.copy()
    good = imu.usable & np.all(np.isfinite(w), 1) & np.all(np.isfinite(f), 1)
    last = np.maximum.accumulate(np.where(good, np.arange(len(imu)), -1))
    bad = np.nonzero(~good)[0]
    w[bad] = np.where((last[bad] >= 0)[:, None], w[np.maximum(last[bad], 0)], 0.0)
    f[bad] = np.where((last[bad] >= 0)[:, None], f[np.maximum(last[bad], 0)], 0.0)
    if len(bad):
        notes.append(f"{len(bad)} IMU sample(s) flagged or non-finite: the last good rate held (as ins.nav.intake)")
    t = imu.t_s + t_offset_s
    keep = np.r_[True, t[1:] > np.maximum.accumulate(t)[:-1]] & np.isfinite(t)
    if not keep.all():
        notes.append(f"{int((~keep).sum())} IMU sample(s) with repeated or backward time dropped")
    return ImuBatch(t_s=t[keep], dt_s=imu.dt_s[keep], omega_ib_b_rps=w[keep], f_ib_b_mps2=f[keep])


def _axis_sigma(sig_imu, C_b_imu) -> np.ndarray:
    """Per-axis σ of the IMU's own axes seen on the body axes (diagonal of C·diag(σ²)·Cᵀ, as
    the alignment rotates the noise model)."""
    from ins.nav.alignment import axis_cov

    return np.sqrt(np.diag(axis_cov(np.asarray(sig_imu, float) ** 2, C_b_imu)))


def _rest_window(t, fixes, t0: float, window_s: float) -> np.ndarray:
    """Mask of IMU samples from ``t0`` for at most ``window_s`` and before the first fix faster
    than REST_SPEED_MPS (1 s margin)."""
    moving = [f.t_s for f in fixes if f.has_velocity and math.hypot(*f.v_ned_mps[:2]) > REST_SPEED_MPS]
    t_end = min(t0 + window_s, (moving[0] - 1.0) if moving else math.inf)
    return (t >= t0) & (t <= t_end)


def _yaw_from_course(imu_b, fixes, C_bn0, C_v_b, b_g, b_g_sigma, lat, t0):
    """(yaw at t0, σ, note): the first course ≥ COURSE_SPEED_MPS, less the turn since t0
    (∫ of the gyro's rate about down, bias and the vertical Earth rate removed, tilt held)."""
    from ins.earth import OMEGA_IE_RPS
    from ins.init import COG_SLIP_SIGMA_RAD
    from ins.rotation import wrap_pi

    fx = next((f for f in fixes if f.usable and f.has_velocity and f.t_s > t0
               and math.hypot(*f.v_ned_mps[:2]) >= COURSE_SPEED_MPS), None)
    if fx is None:
        return 0.0, math.pi, f"no fix at ≥ {COURSE_SPEED_MPS} m/s: yaw 0 with σ 180° (KF-GINS may not converge)"
    t, dt, w = imu_b
    sel = (t > t0) & (t <= fx.t_s)
    dpsi = float(np.sum((w[sel] - b_g) @ C_bn0[2] * dt[sel])) + OMEGA_IE_RPS * math.sin(lat) * (fx.t_s - t0)
    x_v = C_bn0 @ np.asarray(C_v_b).T @ np.array([1.0, 0.0, 0.0])
    vn, ve = float(fx.v_ned_mps[0]), float(fx.v_ned_mps[1])
    speed = math.hypot(vn, ve)
    u = np.array([-ve, vn]) / speed
    s_perp = math.sqrt(max(float(u @ fx.vel_cov()[:2, :2] @ u), 0.0))
    yaw = float(wrap_pi(math.atan2(ve, vn) - math.atan2(x_v[1], x_v[0]) - dpsi))
    sig = math.sqrt((s_perp / speed) ** 2 + COG_SLIP_SIGMA_RAD**2 + (float(b_g_sigma[2]) * (fx.t_s - t0)) ** 2)
    return yaw, sig, (f"yaw from the course at {speed:.1f} m/s, {fx.t_s - t0:.1f} s after the start, "
                      f"less the {math.degrees(dpsi):.1f}° turned since")


def initial_state(loaded, m, imu_g, noise, filter_profile) -> dict:
    """KF-GINS's initial state at the IMU file's first epoch (SI, body FRD, NED): the IMU point
    from the nearest usable fix (antenna − C_bn·lever arm), its σ and velocity; roll, pitch and
    the gyro bias levelled from the static start (``ins.nav.alignment.level_static``, as the
    navigator levels); yaw from the GNSS course (:func:`_yaw_from_course`). With a /truth that
    has attitude, position, velocity and attitude come from it instead (σ as above)."""
    from ins.earth import radii
    from ins.nav.alignment import level_static
    from ins.rotation import dcm_to_euler, euler_to_dcm

    notes: list[str] = []
    t0 = float(imu_g.t_s[0])
    fixes = [f for f in loaded.fixes if f.usable]
    before = [f for f in fixes if f.t_s <= t0]
    fx = before[-1] if before else fixes[0]
    w_b, f_b = imu_g.omega_ib_b_rps @ m.C_b_imu.T, imu_g.f_ib_b_mps2 @ m.C_b_imu.T
    window_s = float(filter_profile.si("alignment.window_s", 30.0)) if filter_profile else 30.0
    rest = _rest_window(imu_g.t_s, fixes, t0, window_s)
    T = float(np.sum(imu_g.dt_s[rest]))
    if T < 1.0:
        rest, T = imu_g.t_s <= t0 + 1.0, 1.0
        notes.append("no static start: roll/pitch levelled over the first second, σ 2°")
    lv = level_static(w_b[rest], f_b[rest], T, noise, fx.lat_rad, C_b_imu=m.C_b_imu)
    tilt_sigma = lv.tilt_sigma_rad if not notes else math.radians(2.0)
    C_bn0 = euler_to_dcm(lv.roll_rad, lv.pitch_rad, 0.0)
    yaw, yaw_sigma, note = _yaw_from_course((imu_g.t_s, imu_g.dt_s, w_b), fixes, C_bn0, m.C_v_b,
                                            lv.b_g_rps, lv.b_g_sigma_rps, fx.lat_rad, t0)
    notes.append(f"roll/pitch levelled over {T:.1f} s at rest; " + note)
    rpy = np.array([lv.roll_rad, lv.pitch_rad, yaw])
    d_ned = euler_to_dcm(*rpy) @ m.lever_arm_b_m  # antenna − IMU point, NED
    RN, RE = radii(fx.lat_rad)
    lat = fx.lat_rad - d_ned[0] / (RN + fx.h_m)
    lon = fx.lon_rad - d_ned[1] / ((RE + fx.h_m) * math.cos(fx.lat_rad))
    pos, h = np.array([lat, lon]), fx.h_m + d_ned[2]
    vel = np.asarray(fx.v_ned_mps, float) if fx.has_velocity else np.zeros(3)
    vel_sigma = np.sqrt(np.diag(fx.vel_cov())) if fx.has_velocity else np.full(3, filter_profile.si(
        "init.vel_sigma_mps", 0.5) if filter_profile else 0.5)
    tr = loaded.truth
    if tr is not None and len(tr) and np.all(np.isfinite(tr.rpy_rad[0])):
        k = int(np.argmin(np.abs(tr.t_s - t0)))
        pos, h, vel = np.array([tr.lat_rad[k], tr.lon_rad[k]]), float(tr.h_m[k]), tr.v_ned_mps[k].copy()
        rpy = dcm_to_euler(euler_to_dcm(*tr.rpy_rad[k]))
        notes.append(f"position, velocity and attitude from /truth at {tr.t_s[k] - t0:+.3f} s (σ as levelled)")
    return dict(lat_rad=float(pos[0]), lon_rad=float(pos[1]), h_m=float(h), v_ned_mps=vel, rpy_rad=rpy,
                pos_sigma_m=np.sqrt(np.diag(fx.pos_cov())), vel_sigma_mps=vel_sigma,
                att_sigma_rad=np.array([tilt_sigma, tilt_sigma, yaw_sigma]),
                b_g_rps=np.asarray(lv.b_g_rps, float), b_g_sigma_rps=np.asarray(lv.b_g_sigma_rps, float),
                notes=notes)


def kfgins_config(imu_path, gnss_path, out_path, sow0: float, rate_hz: float,
                  init: dict, noise, m, notes: list[str]) -> dict:
    """kf-gins.yaml as a dict, every value in KF-GINS's units (see REQUIRED_KEYS' comment)."""
    R2D = 180.0 / math.pi
    deg_h = lambda rps: (np.asarray(rps) * R2D * 3600.0).tolist()  # noqa: E731
    C = m.C_b_imu
    tau = float(noise.gyro_bias_tau_s[0])
    if not (np.allclose(noise.gyro_bias_tau_s, tau) and np.allclose(noise.accel_bias_tau_s, tau)):
        notes.append(f"KF-GINS has one correlation time: the gyro's {tau:g} s is used for every IMU error")
    sf = lambda r: _axis_sigma(np.asarray(r) * 1e6, C).tolist()  # noqa: E731  ratio → ppm
    return {
        "imupath": str(imu_path), "gnsspath": str(gnss_path), "outputpath": str(out_path),
        "imudatalen": 7, "imudatarate": int(round(rate_hz)),
        "starttime": sow0, "endtime": -1,
        "initpos": [math.degrees(init["lat_rad"]), math.degrees(init["lon_rad"]), init["h_m"]],
        "initvel": list(map(float, init["v_ned_mps"])),
        "initatt": (np.degrees(init["rpy_rad"])).tolist(),
        "initgyrbias": deg_h(init["b_g_rps"]), "initaccbias": [0.0, 0.0, 0.0],
        "initgyrscale": [0.0, 0.0, 0.0], "initaccscale": [0.0, 0.0, 0.0],
        "initposstd": init["pos_sigma_m"].tolist(), "initvelstd": list(map(float, init["vel_sigma_mps"])),
        "initattstd": np.degrees(init["att_sigma_rad"]).tolist(),
        "initbgstd": deg_h(init["b_g_sigma_rps"]),
        "initbastd": (_axis_sigma(noise.accel_bias_sigma0_mps2, C) / 1e-5).tolist(),
        "initsgstd": sf(noise.gyro_sf_ratio), "initsastd": sf(noise.accel_sf_ratio),
        "imunoise": {
            "arw": (_axis_sigma(noise.gyro_arw_rad_sqrt_s, C) * R2D * 60.0).tolist(),
            "vrw": (_axis_sigma(noise.accel_vrw_mps_sqrt_s, C) * 60.0).tolist(),
            "gbstd": deg_h(_axis_sigma(noise.gyro_bi_rps, C)),
            "abstd": (_axis_sigma(noise.accel_bi_mps2, C) / 1e-5).tolist(),
            "gsstd": sf(noise.gyro_sf_ratio), "asstd": sf(noise.accel_sf_ratio),
            "corrtime": tau / 3600.0,
        },
        "antlever": [float(x) for x in m.lever_arm_b_m],
    }


_UNITS = {"imudatarate": "Hz", "starttime": "GPS seconds of week", "endtime": "-1: to the IMU file's end",
          "initpos": "lat deg, lon deg, h m (IMU point)", "initvel": "N E D m/s",
          "initatt": "roll pitch yaw deg (ZYX)", "initgyrbias": "deg/h", "initaccbias": "mGal",
          "initgyrscale": "ppm", "initaccscale": "ppm", "initposstd": "N E D m", "initvelstd": "N E D m/s",
          "initattstd": "deg", "initbgstd": "deg/h", "initbastd": "mGal", "initsgstd": "ppm",
          "initsastd": "ppm", "arw": "deg/sqrt(h)", "vrw": "m/s/sqrt(h)", "gbstd": "deg/h",
          "abstd": "mGal", "gsstd": "ppm", "asstd": "ppm", "corrtime": "h",
          "antlever": "m, forward right down, IMU (body) frame"}


def dump_yaml(cfg: dict, header: list[str]) -> str:
    """The flat YAML KF-GINS's yaml-cpp reads: scalars, flow lists, one nested mapping."""
    def val(v):
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, (list, tuple)):
            return "[ " + ", ".join(val(x) for x in v) + " ]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = [f"# {h}" for h in header]
    for k, v in cfg.items():
        if isinstance(v, dict):
            lines.append(f"{k}:")
            lines += [f"  {kk}: {val(vv)}" + (f"  # {_UNITS[kk]}" if kk in _UNITS else "") for kk, vv in v.items()]
        else:
            lines.append(f"{k}: {val(v)}" + (f"  # {_UNITS[k]}" if k in _UNITS else ""))
    return "\n".join(lines) + "\n"


def convert(log_path, out_dir) -> Converted:
    """Write DIR/imu.txt, DIR/gnss.txt and DIR/kf-gins.yaml (KF-GINS's result files go to
    DIR/kfgins-result/) from a project log."""
    from gnss.gpstime import SECONDS_PER_WEEK
    from ins.config import mounting, noise_model
    from ins.importers.kfgins import write_gnss, write_imu
    from ins.replay import load_log, pipeline_config

    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    loaded = load_log(log_path)
    cfg = pipeline_config(loaded.profiles, source=str(log_path))
    m = mounting(cfg.mounting_profile)
    notes: list[str] = []
    imu_g = _imu_on_gps_time(loaded.imu, m.imu_time_offset_s, notes)
    fixes = [f for f in loaded.fixes if f.usable]
    weeks = {int(t // SECONDS_PER_WEEK) for t in (imu_g.t_s[0], imu_g.t_s[-1], fixes[0].t_s, fixes[-1].t_s)}
    if len(weeks) > 1:
        raise InputError(f"{log_path}: the log crosses a GPS week boundary; KF-GINS's files hold seconds of week only")
    imu_path, gnss_path, res = out_dir / "imu.txt", out_dir / "gnss.txt", out_dir / "kfgins-result"
    res.mkdir(exist_ok=True)
    write_imu(imu_path, imu_g, m.C_b_imu)
    write_gnss(gnss_path, fixes)
    sow0 = float(f"{imu_g.t_s[0] % SECONDS_PER_WEEK:.6f}")  # as write_imu prints it: KF-GINS
    # refuses a start time before its IMU file's first row
    noise = noise_model(cfg.imu_profile)
    init = initial_state(loaded, m, imu_g, noise, cfg.filter_profile)
    notes += init.pop("notes")
    rate = float(cfg.imu_profile.si("sampling.rate_hz", 0.0)) or 1.0 / float(np.median(imu_g.dt_s))
    kc = kfgins_config(imu_path, gnss_path, res, sow0, rate, init, noise, m, notes)
    header = [f"KF-GINS configuration for {Path(log_path).name}, written by tools/bench_peers.py",
              "keys and units: i2Nav-WHU/KF-GINS src/kf_gins.cpp (loadConfig, main) and dataset/kf-gins.yaml",
              f"IMU profile {cfg.imu_profile.get('name', '?')}, mounting {cfg.mounting_profile.get('name', '?')}"
              if cfg.mounting_profile else "no mounting profile: IMU axes taken as body axes"] + notes
    cfg_path = out_dir / "kf-gins.yaml"
    cfg_path.write_text(dump_yaml(kc, header))
    return Converted(out_dir, imu_path, gnss_path, cfg_path, res, len(imu_g), len(fixes), kc, notes)


# --- timing --------------------------------------------------------------------------------------
def _load() -> str:
    return "/".join(f"{x:.2f}" for x in os.getloadavg())


def child_cpu(cmd: list[str], cwd=None, env=None) -> tuple[float, float, str]:
    """(CPU s of the child: user + system, wall s, its stdout) of one run; SystemExit on failure."""
    r0, w0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, errors="replace")
    wall, r1 = time.perf_counter() - w0, resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"bench_peers: {shlex.join(cmd)} failed (exit {p.returncode}):\n"
                         f"{(p.stdout + p.stderr).strip()[-2000:]}")
    return (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), wall, p.stdout


def self_command(log, out: Path) -> tuple[list[str], dict]:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return [sys.executable, "-m", "ins.cli.replay", str(log), "--out", str(out), "--no-progress"], env


def time_processes(log, conv: Converted, kfgins: str | None, repeat: int) -> dict:
    """Least child CPU of ``repeat`` alternating rounds (after one warm-up of each: the numba
    cache and the page cache), for this project's replay and, when given, KF-GINS."""
    cmd, env = self_command(log, conv.dir / "replay")
    kcmd = [kfgins, str(conv.config_path)] if kfgins else None
    r = {"self_cmd": cmd, "kfgins_cmd": kcmd, "load_before": _load()}
    child_cpu(cmd, env=env)
    if kcmd:
        child_cpu(kcmd, cwd=conv.dir)
    best = {"self": (math.inf, math.inf), "kfgins": (math.inf, math.inf)}
    out = ""
    for _ in range(repeat):
        c, w, _o = child_cpu(cmd, env=env)
        best["self"] = min(best["self"], (c, w))
        if kcmd:
            c, w, out = child_cpu(kcmd, cwd=conv.dir)
            best["kfgins"] = min(best["kfgins"], (c, w))
    r["load_after"] = _load()
    r["self_cpu"], r["self_wall"] = best["self"]
    if kcmd:
        r["kfgins_cpu"], r["kfgins_wall"] = best["kfgins"]
        mt = re.search(r"Cost\s+([0-9.eE+-]+)\s*s in total", out)
        r["kfgins_printed_s"] = float(mt.group(1)) if mt else None
        nav = conv.output_dir / "KF_GINS_Navresult.nav"
        r["kfgins_epochs"] = sum(1 for _ in open(nav)) if nav.exists() else None
    return r


def time_filter(log, repeat: int) -> dict:
    """This project's filter alone in this process: ``feed`` over the loaded streams, the least
    CPU of ``repeat`` runs after a warm-up (kernels loaded from the numba cache)."""
    from ins.replay import feed, load_log, pipeline_config

    loaded = load_log(log)
    cfg = pipeline_config(loaded.profiles, source=str(log))
    feed(cfg, loaded.imu, loaded.fixes)
    best_c = best_w = math.inf
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        feed(cfg, loaded.imu, loaded.fixes)
        best_c, best_w = min(best_c, time.process_time() - c0), min(best_w, time.perf_counter() - w0)
    return {"filter_cpu": best_c, "filter_wall": best_w, "n_imu": len(loaded.imu)}


# --- report --------------------------------------------------------------------------------------
SKIP = ("KF-GINS SIDE SKIPPED: {why}. Only this project was timed; build KF-GINS "
        "(tools/bench_peers.py docstring: git clone, cmake, make) and pass --kfgins PATH.")


def report(log, conv: Converted, proc: dict, filt: dict, repeat: int, skipped: str | None) -> str:
    n = conv.n_imu
    L = [f"bench_peers: {Path(log).name}: {n} IMU epochs, {conv.n_fix} fixes; least of {repeat} "
         f"alternating rounds, CPU of the child (user + system)",
         f"  KF-GINS inputs: {conv.imu_path}, {conv.gnss_path}, {conv.config_path}",
         *(f"    note: {x}" for x in conv.notes),
         f"  load average before {proc['load_before']}, after {proc['load_after']} (1/5/15 min; 2 shared cores)",
         f"  this project, whole process: {proc['self_cpu']:.2f} CPU-s ({proc['self_wall']:.2f} s wall), "
         f"{n / proc['self_cpu']:.0f} epochs/CPU-s",
         f"      $ {shlex.join(proc['self_cmd'])}",
         f"  this project, filter only (ins.replay.feed in process): {filt['filter_cpu']:.2f} CPU-s "
         f"({filt['filter_wall']:.2f} s wall), {filt['n_imu'] / filt['filter_cpu']:.0f} epochs/CPU-s"]
    if skipped:
        L += ["", "  !!! " + SKIP.format(why=skipped) + " !!!"]
        return "\n".join(L) + "\n"
    ke = proc.get("kfgins_epochs")
    L += [f"  KF-GINS, whole process: {proc['kfgins_cpu']:.2f} CPU-s ({proc['kfgins_wall']:.2f} s wall)"
          + (f", {ke / proc['kfgins_cpu']:.0f} epochs/CPU-s ({ke} epochs in its result)" if ke else ""),
          f"      $ {shlex.join(proc['kfgins_cmd'])}   (cwd {conv.dir})",
          f"  ratio, whole processes: this project / KF-GINS = {proc['self_cpu'] / proc['kfgins_cpu']:.2f}×",
          "  KF-GINS filter only: cannot be split out of its process without instrumenting it; "
          + (f"it prints \"Cost {proc['kfgins_printed_s']:g} s in total\" (wall clock of its whole main: "
             "configuration, file reading, filter, three result files written per epoch)"
             if proc.get("kfgins_printed_s") is not None else "it printed no timing of its own")]
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="bench_peers.py", description=__doc__.split("\n\n")[0])
    p.add_argument("log", nargs="?", default=str(LOG), metavar="LOG.mcap")
    p.add_argument("--out", default=str(OUT), metavar="DIR", help=f"where the inputs go (default {OUT})")
    p.add_argument("--kfgins", metavar="PATH", help="a KF-GINS binary you built")
    p.add_argument("--repeat", type=int, default=MIN_REPEAT, help=f"rounds of each (≥ {MIN_REPEAT})")
    p.add_argument("--convert-only", action="store_true", help="write the KF-GINS inputs and stop")
    a = p.parse_args(argv)
    if not Path(a.log).is_file():
        print(f"bench_peers: {a.log}: no such log file.", file=sys.stderr)
        return 2
    if a.repeat < MIN_REPEAT:
        print(f"bench_peers: --repeat {a.repeat}: give at least {MIN_REPEAT} rounds.", file=sys.stderr)
        return 2
    skipped = None
    if a.kfgins is None:
        skipped = "no --kfgins PATH given"
    elif not Path(a.kfgins).exists():
        skipped = f"--kfgins {a.kfgins}: no such file"
    elif not (Path(a.kfgins).is_file() and os.access(a.kfgins, os.X_OK)):
        print(f"bench_peers: --kfgins {a.kfgins}: not an executable file.", file=sys.stderr)
        return 2
    if Path(a.out).exists() and not Path(a.out).is_dir():
        print(f"bench_peers: --out {a.out}: is a file, not a directory.", file=sys.stderr)
        return 2
    try:
        conv = convert(a.log, a.out)
    except InputError as e:
        print(f"bench_peers: {e}", file=sys.stderr)
        return 2
    if a.convert_only:
        print(f"bench_peers: KF-GINS inputs written: {conv.imu_path}, {conv.gnss_path}, {conv.config_path}")
        return 0
    if skipped:
        print("!!! " + SKIP.format(why=skipped) + " !!!", file=sys.stderr)
    kfgins = None if skipped else str(Path(a.kfgins).resolve())
    proc = time_processes(a.log, conv, kfgins, a.repeat)
    filt = time_filter(a.log, a.repeat)
    text = report(a.log, conv, proc, filt, a.repeat, skipped)
    print(text, end="")
    (conv.dir / "report.txt").write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
