"""Replay I/O against the filter: LogReader decode, sinks, whole ins-replay (prints figures).

    PYTHONPATH=. .venv/bin/python tools/bench_replay_io.py [LOG.mcap]

On the bundled drive-0708 log (54 860 IMU samples, 2 197 fixes) by default. CPU seconds per
stage (the machine is shared; CPU time is what a stage costs) and wall seconds; the issue wants
the whole replay within 1.5x the filter alone. A whole run and a whole replay go first (numba's
cache, first-use paths); each figure is the least of 3 runs.
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

REPEAT = 3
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
    # warm-up: one whole run and one whole replay (a 2000-sample run left paths of the full drive
    # uncompiled, which then counted in the filter's figure: 0.65 s against 0.40 s warm)
    run(cfg, L.imu, L.fixes)
    with tempfile.TemporaryDirectory() as d:
        replay(log, d)

    def best(fn, k=REPEAT):
        # the least of k runs (timeit's convention): one run's figure on this shared machine is
        # mostly the neighbours' load
        bc = bw = float("inf")
        for _ in range(k):
            c0, w0 = time.process_time(), time.perf_counter()
            r = fn()
            bc, bw = min(bc, time.process_time() - c0), min(bw, time.perf_counter() - w0)
        return r, bc, bw

    def decode():
        r = LogReader(log)
        return r.imu(), r.fixes()

    (imu, fixes), dec_c, dec_w = best(decode)
    out, fil_c, fil_w = best(lambda: run(cfg, imu, fixes))

    def whole():
        with tempfile.TemporaryDirectory() as d:
            return replay(log, d)[0]

    s, rep_c, rep_w = best(whole)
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
