"""`ins-emulate`: Emulate the ADIS16354 bridge and a u-blox receiver on pseudo-terminals.

    ins-emulate (--log LOG.mcap | --sim static|drive) [--imu-rate-hz 100] [--gnss-rate-hz 1]
                [--duration S] [--report FILE.json] [--fault-bitflip-rate P] ...

Prints ``imu: /dev/pts/N`` and ``gps: /dev/pts/M`` (flushed) before it sends anything, then
plays at real rate until the script ends, ``--duration`` passes, or SIGINT/SIGTERM.
"""
from __future__ import annotations

import math
import os
import signal
import sys

from ins.cli.common import parser, run_main
from ins.config import resolve_profile
from ins.errors import InputError


def build_parser():
    p = parser("ins-emulate", __doc__)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--log", metavar="LOG.mcap", help="play the IMU samples and fixes of a log")
    src.add_argument("--sim", choices=("static", "drive"), help="play a simulated trajectory")
    p.add_argument("--imu-rate-hz", type=float, default=100.0,
                   help="bridge sample rate at power-up (a SMPL_PRD write changes it; default 100)")
    p.add_argument("--gnss-rate-hz", type=float, default=1.0,
                   help="receiver navigation rate at power-up (CFG-RATE changes it; default 1)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds to play (default: the whole log; 60 s for --sim static, and for --sim "
                        "drive the rest plus 90 s: long enough for the car to move and give a heading)")
    p.add_argument("--imu-profile", default="adis16354", help="IMU profile (scale factors, noise)")
    p.add_argument("--sim-static-s", type=float, default=30.0,
                   help="--sim drive: seconds at rest before moving (alignment; default 30)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulation and of the faults")
    p.add_argument("--report", metavar="FILE.json", help="write frame counts (sent, damaged) here, every second and at the end")
    p.add_argument("--truth", metavar="FILE.npz", help="write the emulated trajectory (GPS time) here")
    p.add_argument("--link-dir", metavar="DIR",
                   help="also make DIR/imu and DIR/gps symlinks to the ptys (kept valid across --fault-reopen-at)")
    p.add_argument("--wait-host", type=float, default=math.inf, metavar="S",
                   help="stay silent until the host first writes to a port (at most S s), so the script "
                        "starts with the host's session however long its start-up; default: wait for the "
                        "host however long it takes; 0: play from power-up as real devices do")
    p.add_argument("--bridge-drift-ppm", type=float, default=0.0, help="bridge crystal error (default 0)")
    p.add_argument("--bridge-clock-start-s", type=float, default=1000.0,
                   help="bridge clock at start; 4290 exercises the 32-bit µs wrap within 5 s")
    p.add_argument("--gnss-latency-ms", type=float, default=0.0,
                   help="delay from a GNSS epoch to its messages (match the GNSS profile's timing.latency_s)")
    f = p.add_argument_group("faults (seeded by --seed)")
    f.add_argument("--fault-bitflip-rate", type=float, default=0.0, metavar="P", help="probability per frame of one flipped bit")
    f.add_argument("--fault-cut-rate", type=float, default=0.0, metavar="P", help="probability per frame of a cut frame")
    f.add_argument("--fault-garbage-rate", type=float, default=0.0, metavar="P",
                   help="probability per frame of a burst of garbage bytes before it")
    f.add_argument("--fault-saturate-rate", type=float, default=0.0, metavar="P",
                   help="probability per IMU sample of a shock beyond the ±1.7 g range (EA and over-range set)")
    f.add_argument("--fault-reopen-at", action="append", default=[], metavar="S[:imu|gps]",
                   help="close both ports (a USB unplug) S seconds after start, or only the one named; repeatable ...")
    f.add_argument("--fault-reopen-gap", type=float, default=2.0, metavar="S", help="... and reopen them S seconds later")
    f.add_argument("--fault-gnss-late-rate", type=float, default=0.0, metavar="P",
                   help="probability per GNSS epoch of coming late (a stalled receiver port) ...")
    f.add_argument("--fault-gnss-late-max-ms", type=float, default=0.0, metavar="MS",
                   help="... by a delay uniform in [0, MS] on top of --gnss-latency-ms")
    return p


#: --sim drive, by default: after the rest, this long for the simulated car to set off (the
#: drive builder starts a manoeuvre only when it and the final stop fit) and give a heading
DRIVE_AFTER_REST_S = 90.0


def _default_sim_s(sim: str, static_s: float) -> float:
    return static_s + DRIVE_AFTER_REST_S if sim == "drive" else 60.0


def _make_link_dir(path: str) -> None:
    """The --link-dir folder, created when missing (the ptys' symlinks go there)."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as e:
        raise InputError(f"--link-dir {path}: cannot create the folder ({e.strerror})") from None
    if not os.path.isdir(path):
        raise InputError(f"--link-dir {path}: exists and is not a folder")


def _main(argv=None):
    from drivers.emulator import Emulator, Faults
    from ins.sim.emulation import drive_script, log_script, static_script

    a = build_parser().parse_args(argv)
    for name in ("imu_rate_hz", "gnss_rate_hz"):
        if not getattr(a, name) > 0:
            raise InputError(f"--{name.replace('_', '-')} must be > 0, got {getattr(a, name)}")
    if not 0.0 < a.gnss_rate_hz <= 20.0:
        raise InputError(f"--gnss-rate-hz must be in (0, 20], got {a.gnss_rate_hz}")
    for name in ("fault_bitflip_rate", "fault_cut_rate", "fault_garbage_rate", "fault_saturate_rate",
                 "fault_gnss_late_rate"):
        v = getattr(a, name)
        if not 0.0 <= v <= 1.0:
            raise InputError(f"--{name.replace('_', '-')} is a probability in [0, 1], got {v}")
    if not 0.0 <= a.fault_gnss_late_max_ms <= 10_000.0:
        raise InputError(f"--fault-gnss-late-max-ms must be in [0, 10000] ms, got {a.fault_gnss_late_max_ms}")
    if a.duration is not None and not a.duration > 0:
        raise InputError(f"--duration must be > 0, got {a.duration}")
    if not a.wait_host >= 0:
        raise InputError(f"--wait-host must be ≥ 0 s, got {a.wait_host}")
    if a.link_dir:
        _make_link_dir(a.link_dir)
    prof = resolve_profile(a.imu_profile, "imu")
    if a.log:
        script = log_script(a.log)
    else:
        dur = a.duration if a.duration is not None else _default_sim_s(a.sim, a.sim_static_s)
        # simulate at the highest rates a host may configure (819.2 /s, 5 Hz): the emulator
        # resamples to the configured ones
        builder = static_script if a.sim == "static" else drive_script
        script = builder(dur + 1.0, prof, seed=a.seed, gnss_rate_hz=5.0, rate_hz=819.2, static_s=a.sim_static_s)
    plans = []
    for spec in a.fault_reopen_at:
        t, _, which = spec.partition(":")
        try:
            t_s = float(t)
        except ValueError:
            raise InputError(f"--fault-reopen-at: '{spec}' is not S or S:imu / S:gps") from None
        which = which or "both"
        if which not in ("imu", "gps", "both") or not t_s >= 0:
            raise InputError(f"--fault-reopen-at: '{spec}' is not S or S:imu / S:gps (S ≥ 0)")
        plans.append((t_s, which))
    if not a.fault_reopen_gap > 0:
        raise InputError(f"--fault-reopen-gap must be > 0, got {a.fault_reopen_gap}")
    faults = Faults(bitflip_rate=a.fault_bitflip_rate, cut_rate=a.fault_cut_rate,
                    garbage_rate=a.fault_garbage_rate, saturate_rate=a.fault_saturate_rate,
                    reopen_gap_s=a.fault_reopen_gap, reopen=plans, gnss_late_rate=a.fault_gnss_late_rate,
                    gnss_late_max_s=a.fault_gnss_late_max_ms * 1e-3, seed=a.seed)
    emu = Emulator(script, prof, a.imu_rate_hz, a.gnss_rate_hz, a.duration, faults, a.link_dir,
                   a.bridge_clock_start_s, a.bridge_drift_ppm, a.gnss_latency_ms * 1e-3, a.report, a.truth)

    def ready(e):
        print(f"imu: {e.imu_port.path}", flush=True)
        print(f"gps: {e.gps_port.path}", flush=True)

    signal.signal(signal.SIGTERM, emu.stop)
    signal.signal(signal.SIGINT, emu.stop)
    try:
        rep = emu.run(on_ready=ready, wait_host_s=a.wait_host)
    finally:
        emu.close()
    print(f"ins-emulate: sent {rep.imu.frames_sent} IMU frames ({rep.imu.frames_damaged} damaged), "
          f"{rep.gps.frames_sent} UBX messages ({rep.gps.frames_damaged} damaged) in {rep.duration_s:.1f} s",
          file=sys.stderr)
    return 0


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
