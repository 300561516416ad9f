#!/usr/bin/env python3
"""Benchmark of the live path (issue 5): the emulator at 819.2 samples/s plus 5 Hz GNSS, and
``ins-run`` on its ptys for N minutes. Prints

- latency from a frame's arrival (host read time, stamped in the reader thread) to the
  real-time state at its samples (the output predictor, ins/predictor.py): p50, p99, max
  (target p99 ≤ 5 ms), measured inside ins-run per port read; beside it the two older
  figures, labelled: arrival → the delayed filter ran over the samples, and arrival → the
  first delayed state (/nav/state) at a sample (+ the 0.5 s hold);
- where the time goes: the main loop's pieces per read (time mapping, predictor), the
  navigator thread's per filter run (filter, predictor re-check, log), the queue wait;
- lost samples (target 0): frames the emulator sent between START and STOP that are not in
  the log, and the decoder's sequence-gap count;
- CPU use of ins-run and of the emulator (user + system seconds per wall second, from the
  children's rusage: 1.0 = one core).

    PYTHONPATH=. .venv/bin/python tools/bench_live.py [--minutes 10] [--sim static|drive] [--busy-cores 1]
    PYTHONPATH=. .venv/bin/python tools/bench_live.py --offline [--offline-s 150] [--push 8] [--no-warm-up]

The delayed filter holds samples ``hold_s`` (0.5 s) for fixes that arrive late, so its first
state at a sample is 0.5 s after the sample by design; the real-time state is the predictor's.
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

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    e["RERUN_ANALYTICS"] = "0"
    return e


def _wait(proc: subprocess.Popen, loads: list | None = None) -> tuple[int, float]:
    """Wait for a child; return (status, CPU seconds user+system) from its rusage. With
    ``loads``, the 1-min load average is appended every 5 s meanwhile (the host is shared)."""
    while True:
        pid, status, ru = os.wait4(proc.pid, os.WNOHANG if loads is not None else 0)
        if pid:
            break
        loads.append(os.getloadavg()[0])
        time.sleep(5.0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, ru.ru_utime + ru.ru_stime


def offline(seconds: float, rate_hz: float, push: int, warm: bool) -> int:
    """``Navigator.push_imu``/``push_fix`` alone on a simulated drive (no ptys, no threads): the
    cost per push of ``push`` samples, and the largest pushes with the time and phase they
    happened in (first-use kernels, levelling, heading hand-over)."""
    from ins.config import noise_model, resolve_profile
    from ins.live import warm_up_pipeline
    from ins.pipeline import Navigator, PipelineConfig
    from ins.sim import trajectory

    ip, fp = resolve_profile("adis16354", "imu"), resolve_profile("filter", "filter")
    mp, gp = resolve_profile("default", "mounting"), resolve_profile("lea-6t", "gnss")
    sim = trajectory.simulate_drive(duration_s=seconds, imu_rate_hz=rate_hz, gnss_rate_hz=5.0, seed=0,
                                    noise=noise_model(ip), static_s=30.0)
    imu, fixes = sim.imu, sim.fixes
    t0 = time.perf_counter()
    if warm:
        warm_up_pipeline(ip, fp, mp, gp)
    t_warm = time.perf_counter() - t0
    nav = Navigator(PipelineConfig(ip, fp, mp, gp, output_rate_hz=10.0))
    rows, fi = [], 0
    for i0 in range(0, len(imu), push):
        b = imu[i0:i0 + push]
        while fi < len(fixes) and fixes[fi].t_s <= b.t_s[-1] - 0.1:  # fixes 0.1 s late, as live
            c = time.perf_counter()
            nav.push_fix(fixes[fi])
            rows.append((time.perf_counter() - c, False, fixes[fi].t_s, nav.phase))
            fi += 1
        c = time.perf_counter()
        nav.push_imu(b)
        rows.append((time.perf_counter() - c, True, b.t_s[-1], nav.phase))
    d = np.array([r[0] for r in rows]) * 1e3
    im = np.array([r[1] for r in rows])
    print(f"bench_live --offline: {seconds:g} s simulated drive at {rate_hz:g} samples/s, pushes of {push}, "
          f"warm-up {'%.2f s' % t_warm if warm else 'off'}, load average {os.getloadavg()[0]:.1f}")
    for name, m in (("push_imu", im), ("push_fix", ~im)):
        print(f"  {name}: p50 {np.percentile(d[m], 50):.2f} ms, p99 {np.percentile(d[m], 99):.2f} ms, "
              f"max {d[m].max():.1f} ms over {int(m.sum())} calls")
    print("  largest pushes:", ", ".join(f"{d[j]:.1f} ms ({'imu' if rows[j][1] else 'fix'} at "
                                          f"{rows[j][2] - imu.t_s[0]:.1f} s, {rows[j][3]})"
                                          for j in np.argsort(d)[::-1][:5]))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--sim", choices=("static", "drive"), default="drive")
    p.add_argument("--imu-rate-hz", type=float, default=819.2)
    p.add_argument("--gnss-rate-hz", type=float, default=5.0)
    p.add_argument("--keep", metavar="DIR", help="keep the log and reports here")
    p.add_argument("--busy-cores", type=int, default=0,
                   help="added CPU load: this many busy-loop processes (nice 0) for the whole run")
    p.add_argument("--offline", action="store_true", help="only the navigator's cost per push (simulated drive)")
    p.add_argument("--offline-s", type=float, default=150.0, help="length of the offline drive (≥ 60 s: it moves after ~35 s)")
    p.add_argument("--push", type=int, default=8, help="samples per offline push (a reader's read at 819.2/s)")
    p.add_argument("--no-warm-up", action="store_true", help="offline without ins-run's warm-up (the first-use spikes)")
    a = p.parse_args(argv)
    if a.offline:
        return offline(a.offline_s, a.imu_rate_hz, a.push, not a.no_warm_up)
    d = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="bench_live_"))
    d.mkdir(parents=True, exist_ok=True)
    # the added load starts first and ends last: ins-run and the emulator never see a quiet host
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(max(a.busy_cores, 0))]
    try:
        return _live(a, d, busy)
    finally:
        for b in busy:
            b.kill()
            b.wait()


def _live(a, d: Path, busy: list) -> int:
    dur = a.minutes * 60.0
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
    loads: list = []
    rc, cpu_run = _wait(run, loads)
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
    def lat(key: str, label: str, n_label: str, fmt: str = ".2f") -> None:
        if f"{key}_p50_ms" in st and st.get(f"{key}_n", 0):
            print(f"  {label}: p50 {st[key + '_p50_ms']:{fmt}} ms, p99 {st[key + '_p99_ms']:{fmt}} ms, "
                  f"max {st[key + '_max_ms']:.1f} ms over {st[key + '_n']} {n_label}")

    lat("rt_latency", "latency arrival → real-time state (predictor at that read's samples; target p99 ≤ 5 ms)", "reads")
    print(f"  latency arrival → delayed filter ran over it (navigator thread, every 50 ms): p50 {st['latency_p50_ms']:.2f} ms, "
          f"p99 {st['latency_p99_ms']:.2f} ms, max {st['latency_max_ms']:.1f} ms over {st['latency_batches']} reads")
    lat("state_latency", "latency arrival → delayed state (first /nav/state row at that sample: + the 0.5 s hold)",
        "output rows", ".1f")
    parts = {k[5:-7]: (st[k], st[k.replace("_p50_", "_p99_")]) for k in st if k.startswith("part_") and k.endswith("_p50_ms")}
    if parts:
        print("  main loop per read, p50/p99: " + ", ".join(f"{n} {parts[n][0]:.3f}/{parts[n][1]:.2f} ms"
                                                      for n in ("map", "predictor") if n in parts))
    print(f"  navigator thread per filter run (every 50 ms, {st['samples_per_batch']:.1f} samples): p50 "
          f"{st['proc_p50_ms']:.2f} ms, p99 {st['proc_p99_ms']:.2f} ms over {st['proc_batches']} runs; "
          + ", ".join(f"{n} {parts[n][0]:.3f}/{parts[n][1]:.2f} ms" for n in ("navigator", "recheck", "log") if n in parts))
    lat("queue_wait", "reader's post → main loop takes it (in the latencies above)", "reads")
    if "predictor_reseeds" in st:
        print(f"  predictor: {st['predictor_reseeds']} re-seeds from the delayed state (updates), "
              f"{st['predictor_advanced_samples']} samples advanced alone")
    print(f"  samples: sent {sent}, in the log {n_log}, lost {sent - n_log} (decoder gaps {st['imu_lost']}; target 0); "
          f"fixes {st['fixes']}")
    print(f"  CPU: ins-run {cpu_run / wall_run:.2f} core, emulator {cpu_emu / wall_run:.2f} core, added load "
          f"{len(busy)} busy core(s) "
          f"(wall {wall_run:.0f} s; 1-min load average of the 2-core host during the run: mean "
          f"{np.mean(loads) if loads else os.getloadavg()[0]:.1f}, max {max(loads, default=os.getloadavg()[0]):.1f})")
    tbs = (f" (every 10 s: median {st['timebase_sigma_p50_ms']:.2f} ms, max {st['timebase_sigma_max_ms']:.2f} ms)"
           if st.get("timebase_sigma_n") else "")
    print(f"  time base: σ {st['timebase_sigma_ms']:.2f} ms at the end{tbs}, bridge drift "
          f"{st['timebase_imu_drift_ppm']:.1f} ppm; navigator phase at the end: {st['phase']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
