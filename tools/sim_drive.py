"""Write a simulated drive as an MCAP log (the README example, drills and benchmarks use it).

    PYTHONPATH=. .venv/bin/python tools/sim_drive.py OUT.mcap [--duration 600] [--imu-rate 100]
        [--gnss-rate 1] [--seed 0] [--noise adis16354|none|PROFILE.toml] [--mounting default]
        [--scenario drive] [--outage T0:T1 ...] [--vibration 0.5 0.5] [--jitter 0.0015]
        [--truth-rate 10] [--compress]
    PYTHONPATH=. .venv/bin/python tools/sim_drive.py --bench [--duration 3600] [--imu-rate 200]
    PYTHONPATH=. .venv/bin/python tools/sim_drive.py --verify [--duration 3600] [--imu-rate 200]

The log holds what a real recording holds — /imu in the IMU's own axes (the mounting profile's
rotation applied backwards, so replay rotates it into body axes again), /gnss/* fixes of the
antenna at the mounting profile's lever arm, the four profiles — plus /truth (at
``--truth-rate``, true sensor biases included) and a "simulation" metadata record (scenario,
seed, rates, noise, outages). Outage windows are seconds from the start.

``--bench`` prints the generation speed (ideal IMU, sensor errors, GNSS) of a drive;
``--verify`` prints how far an independent RK4 integration of the ideal increments (and the
project's strapdown, when present) drifts from the truth — the simulator's exactness figure.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from ins.config import dumps_toml, mounting, noise_model, resolve_profile  # noqa: E402
from ins.sim.scenarios import SCENARIOS, scenario  # noqa: E402
from ins.sim.trajectory import body_to_imu_axes, ideal_imu, simulate  # noqa: E402
from ins.types import Event  # noqa: E402


def _outage(text: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"outage must be T0:T1 in seconds from the start, got {text!r}")
    if b <= a:
        raise argparse.ArgumentTypeError(f"outage {text!r} ends before it starts")
    return a, b


def _cpu() -> float:
    return time.process_time()


def bench(a) -> int:
    nm = noise_model(resolve_profile(a.noise, "imu")) if a.noise != "none" else None
    n = int(a.duration * a.imu_rate)
    t0, c0 = time.perf_counter(), _cpu()
    tr = scenario(a.scenario, a.duration, a.seed)
    t1, c1 = time.perf_counter(), _cpu()
    ideal_imu(tr, a.imu_rate)
    t2, c2 = time.perf_counter(), _cpu()
    r = simulate(tr, a.imu_rate, a.gnss_rate, a.seed, nm)
    t3, c3 = time.perf_counter(), _cpu()
    print(f"{a.scenario} {a.duration:g} s at {a.imu_rate:g} Hz: {n} IMU samples, {len(r.fixes)} fixes")
    print(f"  trajectory build      {t1 - t0:7.2f} s wall  {c1 - c0:7.2f} s CPU")
    print(f"  ideal IMU             {t2 - t1:7.2f} s wall  {c2 - c1:7.2f} s CPU   "
          f"({n / max(c2 - c1, 1e-9):,.0f} samples per CPU-second)")
    print(f"  full simulate()       {t3 - t2:7.2f} s wall  {c3 - c2:7.2f} s CPU   "
          f"(ideal + {'errors' if nm else 'no errors'} + GNSS + truth)")
    return 0


def verify(a) -> int:
    from gnss.geodesy import geodetic_to_ned
    from ins.sim.reference import attitude_error_rad, integrate_increments

    tr = scenario(a.scenario, a.duration, a.seed)
    imu = ideal_imu(tr, a.imu_rate)
    s = tr.sample(imu.t_s)
    o = (s.lat_rad[0], s.lon_rad[0], s.h_m[0])
    ref = geodetic_to_ned(s.lat_rad, s.lon_rad, s.h_m, *o)

    def report(name, lat, lon, h, v, att_err):
        d = geodetic_to_ned(lat, lon, h, *o) - ref
        e = np.linalg.norm(d, axis=1)
        print(f"  {name:28s} max 3D {e.max():.2e} m  end: horizontal {np.hypot(*d[-1, :2]):.2e} m, "
              f"vertical {d[-1, 2]:+.2e} m; max |dv| {np.abs(v - s.v_ned_mps).max():.1e} m/s, "
              f"max attitude {att_err:.1e} rad")

    print(f"error-free {a.scenario} {a.duration:g} s at {a.imu_rate:g} Hz, {len(imu)} samples:")
    c0 = _cpu()
    t, lat, lon, h, v, q = integrate_increments(tr.nav_state(tr.t0_s), imu)
    report("RK4 reference (independent)", lat, lon, h, v, attitude_error_rad(q, s.C_bn).max())
    print(f"  (RK4 reference: {_cpu() - c0:.1f} s CPU incl. numba compile on first use)")
    try:
        from ins.strapdown import mechanize_batch
    except ImportError:
        print("  ins.strapdown not available: strapdown check skipped")
        return 0
    sol = mechanize_batch(tr.nav_state(tr.t0_s), imu, coning_sculling=True)
    datt = np.abs(np.angle(np.exp(1j * (sol.rpy_rad - s.rpy_rad)))).max()
    report("ins.strapdown.mechanize_batch", sol.lat_rad, sol.lon_rad, sol.h_m, sol.v_ned_mps, datt)
    return 0


def write(a) -> int:
    from ins.log import LogWriter

    if not a.out:
        print("sim_drive.py: error: give an output file OUT.mcap (or --bench / --verify)", file=sys.stderr)
        return 2
    prof = {"imu": resolve_profile(a.imu_profile, "imu"), "gnss": resolve_profile(a.gnss_profile, "gnss"),
            "mounting": resolve_profile(a.mounting, "mounting"), "filter": resolve_profile(a.filter_profile, "filter")}
    mnt = mounting(prof["mounting"])
    if mnt.imu_time_offset_s != 0.0:
        # IMU stamps are exact here: a recorded offset would make replay shift them wrongly.
        data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in prof["mounting"].data.items()}
        data["imu"]["time_offset_s"] = 0.0
        data["source"] = f"{prof['mounting'].get('source', '')}; time offset set to 0 for simulation"
        prof["mounting"] = dumps_toml(data)  # the writer stores profile text as given
        print(f"note: {a.mounting}: imu.time_offset_s set to 0 in the log (simulated stamps are exact)")
    nm = None if a.noise == "none" else noise_model(resolve_profile(a.noise, "imu"))
    tr = scenario(a.scenario, a.duration, a.seed)
    c0 = _cpu()
    r = simulate(tr, a.imu_rate, a.gnss_rate, a.seed, nm, lever_arm_b_m=mnt.lever_arm_b_m, outages=a.outage,
                 gyro_range_dps=prof["imu"].get("gyro.range_dps") if nm else None,
                 accel_range_g=prof["imu"].get("accel.range_g") if nm else None,
                 vib_accel_rms_mps2=a.vibration[0], vib_gyro_rms_dps=a.vibration[1], imu_jitter_s=a.jitter)
    c1 = _cpu()
    # body → IMU axes: f_imu = C_b_imuᵀ f_b (the pipeline applies C_b_imu on replay)
    r.imu.temp_c[:] = 25.0
    imu_axes = body_to_imu_axes(r.imu, mnt.C_b_imu)
    step = max(1, int(round(a.imu_rate / a.truth_rate))) if a.truth_rate > 0 else 1
    meta = dict(r.meta, scenario=a.scenario, noise=a.noise, mounting=a.mounting, truth_rate_hz=repr(a.imu_rate / step))
    with LogWriter(a.out, profiles=prof, config={"command": "tools/sim_drive.py " + " ".join(a.argv)},
                   source=f"simulation: {tr.description}", crash_safe=not a.compress) as w:
        w.write_metadata("simulation", meta)
        for k in range(0, len(imu_axes), 100_000):
            w.write_imu(imu_axes[k:k + 100_000])
        for f in r.fixes:
            w.write_fix(f)
        w.write_truth(r.truth[step - 1::step])  # epochs on whole multiples of the step
        for t0, t1 in a.outage:
            w.write_event(Event(tr.t0_s + t0, "sim_outage", f"simulated GNSS outage {t0:g}–{t1:g} s from the start "
                                f"({t1 - t0:g} s)"))
    c2 = _cpu()
    size = os.path.getsize(a.out)
    print(f"wrote {a.out}: {tr.description}; {len(r.imu)} IMU samples at {a.imu_rate:g} Hz, {len(r.fixes)} fixes, "
          f"{len(r.truth[step - 1::step])} truth epochs; {size / 1e6:.1f} MB")
    print(f"  simulate {c1 - c0:.1f} s CPU, write {c2 - c1:.1f} s CPU")
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(prog="sim_drive.py", description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", help="output .mcap")
    ap.add_argument("--scenario", default="drive", choices=list(SCENARIOS))
    ap.add_argument("--duration", type=float, default=None, help="s (default: 600; 3600 with --bench/--verify)")
    ap.add_argument("--imu-rate", type=float, default=None, help="Hz (default 100; 200 with --bench/--verify)")
    ap.add_argument("--gnss-rate", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--noise", default="adis16354", help="IMU profile whose [noise] to apply, or 'none'")
    ap.add_argument("--imu-profile", default="adis16354")
    ap.add_argument("--gnss-profile", default="lea-6t")
    ap.add_argument("--mounting", default="default")
    ap.add_argument("--filter-profile", default="filter")
    ap.add_argument("--outage", type=_outage, action="append", default=[], metavar="T0:T1")
    ap.add_argument("--vibration", type=float, nargs=2, default=(0.0, 0.0), metavar=("ACC_MPS2", "GYRO_DPS"),
                    help="band-limited (10-30 Hz) vibration RMS while moving, e.g. 0.5 0.5")
    ap.add_argument("--jitter", type=float, default=0.0, help="IMU sample-time jitter, ±s (e.g. 0.0015)")
    ap.add_argument("--truth-rate", type=float, default=10.0, help="Hz of /truth (0: every IMU sample)")
    ap.add_argument("--compress", action="store_true", help="zstd chunks (smaller, not crash-safe)")
    ap.add_argument("--bench", action="store_true")
    ap.add_argument("--verify", action="store_true")
    a = ap.parse_args(argv)
    a.argv = argv
    heavy = a.bench or a.verify
    a.duration = a.duration if a.duration is not None else (3600.0 if heavy else 600.0)
    a.imu_rate = a.imu_rate if a.imu_rate is not None else (200.0 if heavy else 100.0)
    from ins.cli.common import run_main
    from ins.errors import InputError

    def body(_argv):
        try:
            return bench(a) if a.bench else verify(a) if a.verify else write(a)
        except ValueError as e:  # the simulator's own checks (durations, windows, σ's)
            raise InputError(str(e)) from None

    return run_main(body, argv)


if __name__ == "__main__":
    sys.exit(main())
