"""Scripts for the device emulator built on the ``ins`` side: a stationary or simulated drive
(:mod:`ins.sim`), or the samples and fixes of an MCAP log (:mod:`ins.log`).

:class:`drivers.emulator.Emulator` plays a :class:`drivers.emulator.Script`; the builders live
here so that ``drivers/`` depends on the core alone (``tests/test_layering.py``).
"""
from __future__ import annotations

import math
import struct
import sys

import numpy as np

from drivers.emulator import Script
from ins.config import noise_model
from ins.earth import dpos_ned_to_dllh, gravity_ned, omega_ie_n
from ins.errors import InputError
from ins.rotation import euler_to_dcm
from ins.sim.imu_errors import apply_imu_errors

OLSZTYN_LLH = (math.radians(53.7784), math.radians(20.4801), 130.0)  # the paper's authors' city


def static_script(duration_s: float, imu_profile, seed: int = 0, llh=OLSZTYN_LLH,
                  rpy_rad=(0.01, -0.02, math.radians(30.0)), gnss_rate_hz: float = 5.0,
                  rate_hz: float = 819.2, noise: bool = True, static_s: float | None = None) -> Script:
    """A stationary IMU (level-ish, heading 30°) at ``llh``: f = C_nb·(−g_n), ω = C_nb·ω_ie_n,
    plus the profile's noise (seeded); fixes scattered by their own hAcc/vAcc."""
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    C_bn = euler_to_dcm(*rpy_rad)
    g_n = np.asarray(gravity_ned(llh[0], llh[2]), dtype=float).reshape(3)
    f_b = C_bn.T @ (-g_n)
    w_b = C_bn.T @ np.asarray(omega_ie_n(llh[0]), dtype=float).reshape(3)
    om = np.tile(w_b, (n, 1))
    f = np.tile(f_b, (n, 1))
    if noise:
        om, f, _ = apply_imu_errors(om, f, rate_hz, noise_model(imu_profile), rng, bias_model="gauss_markov")
    m = int(duration_s * gnss_rate_hz) + 1
    ft = np.arange(m) / gnss_rate_hz
    h_acc, v_acc, s_acc = 1.5, 2.5, 0.1
    # below the per-axis σ the filter reads (hAcc/√2, vAcc): the reports are conservative
    dn = rng.normal(0.0, [h_acc / 2, h_acc / 2, v_acc / 2], (m, 3))
    dllh = np.array([dpos_ned_to_dllh(llh[0], llh[2], d) for d in dn]).reshape(m, 3)
    llh_f = np.asarray(llh, dtype=float) + dllh
    v = rng.normal(0.0, s_acc / 2, (m, 3))
    truth = np.column_stack([t[::max(1, int(rate_hz // 10))]] + [np.full(len(t[::max(1, int(rate_hz // 10))]), x)
                                                                   for x in (*llh, 0.0, 0.0, 0.0, *rpy_rad)])
    return Script(t, om, f, np.full((n, 3), 25.0), ft, llh_f, v, np.tile([h_acc, v_acc, s_acc], (m, 1)),
                  np.full(m, 9), np.full(m, 3), np.ones(m, bool), float(duration_s), truth, name="sim static")


def drive_script(duration_s: float, imu_profile, seed: int = 0, gnss_rate_hz: float = 5.0,
                 rate_hz: float = 819.2, static_s: float = 30.0) -> Script:
    """A simulated drive from the simulator engineer's :func:`ins.sim.trajectory.simulate_drive`."""
    try:
        from ins.sim import trajectory
    except ImportError as e:
        raise InputError(f"--sim drive needs ins.sim.trajectory, not available here ({e})") from None

    sim = trajectory.simulate_drive(duration_s=duration_s, imu_rate_hz=rate_hz, gnss_rate_hz=gnss_rate_hz,
                                    seed=seed, noise=noise_model(imu_profile), static_s=static_s)
    imu = sim.imu
    fixes = sim.fixes
    t0 = float(imu.t_s[0] - imu.dt_s[0])  # the trajectory's start: its fixes sit on a grid from here
    truth_sol = sim.truth
    step = max(1, int(rate_hz // 10))
    truth = np.column_stack([truth_sol.t_s[::step] - t0, truth_sol.lat_rad[::step], truth_sol.lon_rad[::step],
                             truth_sol.h_m[::step], truth_sol.v_ned_mps[::step], truth_sol.rpy_rad[::step]])
    return _script_from(imu, fixes, t0, truth, "sim drive", math.nan)


def _script_from(imu, fixes, t0: float, truth, name: str, t0_gps: float) -> Script:
    ft = np.array([f.t_s for f in fixes], dtype=float) - t0
    llh = np.array([[f.lat_rad, f.lon_rad, f.h_m] for f in fixes], dtype=float).reshape(-1, 3)
    v = np.array([np.nan_to_num(f.v_ned_mps) for f in fixes], dtype=float).reshape(-1, 3)
    acc = np.array([[f.h_acc_m, f.v_acc_m, f.s_acc_mps] for f in fixes], dtype=float).reshape(-1, 3)
    acc = np.where(np.isfinite(acc), acc, [2.0, 3.0, 0.2])
    temp = np.where(np.isfinite(imu.temp_c), imu.temp_c, 25.0)
    return Script(imu.t_s - t0, imu.omega_ib_b_rps, imu.f_ib_b_mps2, temp, ft, llh, v, acc,
                  np.array([max(f.num_sv, 4) for f in fixes]), np.array([f.fix_type for f in fixes]),
                  np.array([bool(f.valid) for f in fixes]), float(imu.t_s[-1] - t0), truth, t0_gps, name)


def log_script(path: str) -> Script:
    """The IMU samples (IMU axes) and fixes of an MCAP log, on its own time axis."""
    from ins.log import LogReader

    try:
        r = LogReader(path, warn=False)
        imu = r.imu()
        fixes = r.fixes()
    except (OSError, ValueError, struct.error) as e:
        # struct.error: a topic whose messages are not of the schema the reader decodes
        raise InputError(f"{path}: cannot read the log to play ({type(e).__name__}: {e}); is it a log "
                         "of this project (ins-log info shows its topics and schemas)?") from None
    if not r.complete:  # one line, not a raw UserWarning
        print(f"ins-emulate: warning: {path}: {r.warning}; playing what is readable", file=sys.stderr)
    if len(imu) < 2:
        raise InputError(f"{path}: the log holds {len(imu)} IMU samples; nothing to play")
    t0 = float(imu.t_s[0])
    sol = r.truth()
    truth = None
    if sol is not None and len(sol):
        truth = np.column_stack([sol.t_s - t0, sol.lat_rad, sol.lon_rad, sol.h_m, sol.v_ned_mps, sol.rpy_rad])
    return _script_from(imu, fixes, t0, truth, f"log {path}", t0)
