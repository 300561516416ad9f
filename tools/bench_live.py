#!/usr/bin/env python3
"""Benchmark of the live path (issue 5): the emulator at 819.2 samples/s plus 5 Hz GNSS, and
``ins-run`` on its ptys for N minutes. Prints

- latency from a frame's arrival (host read) to the navigator having processed it: p50, p99,
  max (target p99 ≤ 5 ms), measured inside ins-run per port read;
- lost samples (target 0): frames the emulator sent between START and STOP that are not in
  the log, and the decoder's sequence-gap count;
- CPU use of ins-run and of the emulator (user + system seconds per wall second, from the
  children's rusage: 1.0 = one core).

    PYTHONPATH=. .venv/bin/python tools/bench_live.py [--minutes 10] [--sim static|drive]

Two latencies: "navigator done" is when ``push_imu`` returned for the read (what decides
whether the live loop keeps up); "first state" is when the navigator produced a state at a
sample's time. The navigator holds samples ``hold_s`` (0.5 s) for fixes that arrive late, so
the second is the first plus that hold, by design.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    e["RERUN_ANALYTICS"] = "0"
    return e


def _wait(proc: subprocess.Popen) -> tuple[int, float]:
    """Wait for a child; return (status, CPU seconds user+system) from its rusage."""
    _pid, status, ru = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, ru.ru_utime + ru.ru_stime


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--sim", choices=("static", "drive"), default="drive")
    p.add_argument("--imu-rate-hz", type=float, default=819.2)
    p.add_argument("--gnss-rate-hz", type=float, default=5.0)
    p.add_argument("--keep", metavar="DIR", help="keep the log and reports here")
    a = p.parse_args(argv)
    dur = a.minutes * 60.0
    d = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="bench_live_"))
    d.mkdir(parents=True, exist_ok=True)
    emu = subprocess.Popen([sys.executable, "-m", "ins.cli.emulate", "--sim", a.sim, "--duration", str(dur + 60),
                            "--imu-rate-hz", str(a.imu_rate_hz), "--gnss-rate-hz", "1", "--wait-host", "120",
                            "--report", str(d / "emu.json"), "--link-dir", str(d)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    emu.stdout.readline()
    emu.stdout.readline()
    t0 = time.monotonic()
    run = subprocess.Popen([sys.executable, "-m", "ins.cli.run", "--imu", str(d / "imu"), "--gps", str(d / "gps"),
                            "--imu-rate-hz", str(a.imu_rate_hz), "--gnss-rate-hz", str(a.gnss_rate_hz),
                            "--duration", str(dur), "--record", str(d / "bench.mcap"), "--stats", str(d / "stats.json"),
                            "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=_env())
    rc, cpu_run = _wait(run)
    wall_run = time.monotonic() - t0
    emu.terminate()
    _, cpu_emu = _wait(emu)
    if rc != 0:
        print(f"ins-run failed ({rc}): {run.stderr.read()}", file=sys.stderr)
        return 1
    st = json.loads((d / "stats.json").read_text())
    rep = json.loads((d / "emu.json").read_text())
    from ins.log import LogReader

    r = LogReader(d / "bench.mcap")
    n_log = r.count("/imu")
    sent = sum(s["sent"] - s["damaged"] for s in rep["imu"]["sessions"])
    print(f"bench_live: {a.minutes:g} min, emulator {rep['imu_rate_hz']:.1f} samples/s + {rep['gnss_rate_hz']:g} Hz GNSS "
          f"({a.sim}), log {d / 'bench.mcap'} ({(d / 'bench.mcap').stat().st_size / 1e6:.1f} MB)")
    print(f"  latency arrival → navigator done: p50 {st['latency_p50_ms']:.2f} ms, p99 {st['latency_p99_ms']:.2f} ms, "
          f"max {st['latency_max_ms']:.1f} ms over {st['latency_batches']} reads (target p99 ≤ 5 ms)")
    if "state_latency_p50_ms" in st:
        print(f"  latency arrival → first state at that sample (output rows, {st['state_latency_n']}): "
              f"p50 {st['state_latency_p50_ms']:.1f} ms, p99 {st['state_latency_p99_ms']:.1f} ms, "
              f"max {st['state_latency_max_ms']:.1f} ms (includes the 0.5 s hold for late fixes)")
    print(f"  of which processing (map, record, navigator) per batch: p50 {st['proc_p50_ms']:.2f} ms, "
          f"p99 {st['proc_p99_ms']:.2f} ms over {st['proc_batches']} batches of {st['samples_per_batch']:.1f} samples; "
          "the rest is waiting for a CPU and the GIL")
    print(f"  samples: sent {sent}, in the log {n_log}, lost {sent - n_log} (decoder gaps {st['imu_lost']}; target 0); "
          f"fixes {st['fixes']}")
    print(f"  CPU: ins-run {cpu_run / wall_run:.2f} core, emulator {cpu_emu / wall_run:.2f} core "
          f"(wall {wall_run:.0f} s, load average {os.getloadavg()[0]:.1f})")
    print(f"  time base: σ {st['timebase_sigma_ms']:.2f} ms, bridge drift {st['timebase_imu_drift_ppm']:.1f} ppm; "
          f"navigator phase at the end: {st['phase']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
