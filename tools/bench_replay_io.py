"""Replay I/O against the filter: LogReader decode, sinks, whole ins-replay (prints figures).

    PYTHONPATH=. .venv/bin/python tools/bench_replay_io.py [LOG.mcap]

On the bundled drive-0708 log (54 860 IMU samples, 2 197 fixes) by default. CPU seconds per
stage (the machine is shared; CPU time is what a stage costs) and wall seconds; the issue wants
the whole replay within 1.5x the filter alone. The filter runs once first to warm numba's cache.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    log = Path(argv[0]) if argv else REPO / "examples" / "drive-0708.mcap"
    from ins.log import LogReader
    from ins.pipeline import run
    from ins.replay import load_log, pipeline_config, replay

    L = load_log(log)
    cfg = pipeline_config(L.profiles)
    run(cfg, L.imu[:2000], [f for f in L.fixes if f.t_s < L.imu.t_s[2000]])  # numba warm-up

    c0, w0 = time.process_time(), time.perf_counter()
    r = LogReader(log)
    imu, fixes = r.imu(), r.fixes()
    dec_c, dec_w = time.process_time() - c0, time.perf_counter() - w0

    c0, w0 = time.process_time(), time.perf_counter()
    out = run(cfg, imu, fixes)
    fil_c, fil_w = time.process_time() - c0, time.perf_counter() - w0

    with tempfile.TemporaryDirectory() as d:
        c0, w0 = time.process_time(), time.perf_counter()
        s, _ = replay(log, d)
        rep_c, rep_w = time.process_time() - c0, time.perf_counter() - w0
    n = len(imu)
    print(f"log {log.name}: {n} IMU samples, {len(fixes)} fixes, {len(out.solution)} solution epochs")
    print(f"LogReader decode (imu + fixes): {dec_c:6.2f} CPU-s {dec_w:6.2f} wall-s  "
          f"{n / dec_c:10.0f} samples/CPU-s")
    print(f"filter alone (pipeline.run):    {fil_c:6.2f} CPU-s {fil_w:6.2f} wall-s  {n / fil_c:10.0f} epochs/CPU-s")
    print(f"whole replay (ins-replay):      {rep_c:6.2f} CPU-s {rep_w:6.2f} wall-s  {n / rep_c:10.0f} epochs/CPU-s")
    print(f"  stages (CPU-s): " + ", ".join(f"{k} {v:.2f}" for k, v in s.timings_s.items() if k != "wall"))
    print(f"replay / filter alone: {rep_c / fil_c:.2f}x CPU, {rep_w / fil_w:.2f}x wall (target <= 1.5x); "
          f"decode is {dec_c / fil_c * 100:.0f} % of the filter")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
