"""Benchmark of `ins-import kfgins` on a large IMU text file: rows/s and peak memory.

    python tools/bench_import.py [--minutes 57] [--rate 200] [--runs 3] [--keep DIR]

Writes a synthetic KF-GINS IMU file (seconds of week, Δθ rad, Δv m/s; single-space separated as
KF-GINS's own writer does) and a one-line GNSS file, then times the import in-process: the
reader alone and the whole import (read + MCAP write), least of --runs, CPU and wall seconds,
with the load average it ran under. Peak memory is the tracemalloc peak of one whole import
(numpy's buffers are traced), set beside the size of the output's in-memory arrays.
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np


def make_kfgins_imu(path: Path, minutes: float, rate_hz: float, seed: int = 1) -> int:
    rng = np.random.default_rng(seed)
    n = int(minutes * 60 * rate_hz)
    dt = 1.0 / rate_hz
    with open(path, "w") as fh:
        for a in range(0, n, 100_000):
            k = np.arange(a, min(a + 100_000, n))
            M = np.column_stack([388800.0 + k * dt, rng.normal(0, 1e-4, (len(k), 3)),
                                 rng.normal([0, 0, -9.8 * dt], 1e-3, (len(k), 3))])
            np.savetxt(fh, M, fmt=["%.6f"] + ["%.12e"] * 6, delimiter=" ")
    return n


def batch_bytes(b) -> int:
    return sum(getattr(b, f).nbytes for f in ("t_s", "dt_s", "omega_ib_b_rps", "f_ib_b_mps2",
                                              "device_time_s", "seq", "temp_c", "flags"))


def timed(fn, runs):
    best_cpu = best_wall = float("inf")
    for _ in range(runs):
        c, w = time.process_time(), time.perf_counter()
        out = fn()
        best_cpu, best_wall = min(best_cpu, time.process_time() - c), min(best_wall, time.perf_counter() - w)
    return out, best_cpu, best_wall


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=57.0)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--keep", help="directory for the files (default: a temporary one)")
    a = ap.parse_args(argv)
    from ins.cli.importer import main as ins_import
    from ins.importers import kfgins

    d = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="bench_import_"))
    imu, gnss, out = d / "imu.txt", d / "gnss.txt", d / "out.mcap"
    n = make_kfgins_imu(imu, a.minutes, a.rate)
    gnss.write_text("388800.0 40.0 -105.0 1600.0 0.02 0.02 0.05\n")
    print(f"{imu}: {n} rows, {imu.stat().st_size / 1e6:.1f} MB; load average before: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    b, cpu_r, wall_r = timed(lambda: kfgins.read_imu(imu), a.runs)
    argv_imp = ["kfgins", "--imu", str(imu), "--gnss", str(gnss), "--imu-profile", "adis16354", "--out", str(out)]
    _, cpu_w, wall_w = timed(lambda: ins_import(argv_imp), a.runs)
    tracemalloc.start()
    ins_import(argv_imp)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    arr = batch_bytes(b)
    print(f"reader  (kfgins.read_imu): {n / cpu_r:,.0f} rows per CPU-s ({cpu_r:.2f} CPU-s, {wall_r:.2f} s wall)")
    print(f"import  (ins-import kfgins): {n / cpu_w:,.0f} rows per CPU-s ({cpu_w:.2f} CPU-s, {wall_w:.2f} s wall, "
          f"{n / wall_w:,.0f} rows/s wall); {out.stat().st_size / 1e6:.0f} MB MCAP")
    print(f"peak traced memory of one import: {peak / 1e6:.0f} MB = {peak / arr:.2f}x the output's "
          f"in-memory arrays ({arr / 1e6:.0f} MB)")
    print(f"least of {a.runs} runs; load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if not a.keep:
        for f in (imu, gnss, out):
            f.unlink(missing_ok=True)
        d.rmdir()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
