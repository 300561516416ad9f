"""Benchmark of the GNSS-outage drills against one whole replay, both as the user runs them.

    PYTHONPATH=. .venv/bin/python tools/bench_drills.py [--repeat 3] [--per-window]

Times, as whole processes (CPU of the child: user + system, imports and decoding included):
- ``ins-replay examples/drive-0708.mcap --out DIR`` (one whole replay);
- ``ins-outage examples/drive-0708.mcap --length 10,30,60 --every 5 --start 45 --out DIR`` (the
  dense sweep, 89 windows);
alternating the two, each figure the least of ``--repeat`` runs (on a shared machine a run's
figure is mostly the neighbours' load; the least is what the code costs when it has the core),
with the load average before and after. ``--per-window`` also times, in this process, the
former way of running the same windows (each replayed from the log's start) beside the one pass.
"""
from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba-cache"))
os.environ.setdefault("RERUN_ANALYTICS", "0")
os.environ.setdefault("MPLBACKEND", "Agg")

LOG = REPO / "examples" / "drive-0708.mcap"
SWEEP = ["--length", "10,30,60", "--every", "5", "--start", "45"]
#: the dense sweep may cost at most this many whole replays
TARGET_RATIO = 3.0


def _child_cpu(args: list[str]) -> float:
    """CPU seconds (user + system) of one child process running ``python -m args``."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-m", *args], env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"bench_drills: {' '.join(args[:2])} failed:\n{p.stderr.strip()[-2000:]}")
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def whole_processes(repeat: int) -> tuple[float, float]:
    best_r = best_d = math.inf
    with tempfile.TemporaryDirectory() as tmp:
        replay = ["ins.cli.replay", str(LOG), "--out", os.path.join(tmp, "replay")]
        sweep = ["ins.cli.outage", str(LOG), *SWEEP, "--out", os.path.join(tmp, "drill")]
        _child_cpu(replay)  # warm-up: fills the numba cache if it is empty (a first run compiles)
        for _ in range(repeat):
            best_r = min(best_r, _child_cpu(replay))
            best_d = min(best_d, _child_cpu(sweep))
    return best_r, best_d


def per_window(repeat: int) -> None:
    """The same 89 windows, one pass against each window replayed from the log's start."""
    from ins import outage as O
    from ins.replay import load_log

    loaded = load_log(LOG)
    ref = O.reference_of(loaded)
    lengths = [10.0, 30.0, 60.0]
    starts = O.plan_starts(loaded, ref, lengths, 5.0, 45.0)
    O.run_drills(loaded, lengths, starts[:2], ref=ref)  # warm-up (kernels loaded from the cache)
    best = math.inf
    for _ in range(repeat):
        c = time.process_time()
        O.run_drills(loaded, lengths, starts, ref=ref)
        best = min(best, time.process_time() - c)
    c = time.process_time()
    for s in starts:
        O.run_window_alone(loaded, s, max(lengths), ref=ref)
    alone = time.process_time() - c
    print(f"  in process, {len(starts)} windows: one pass {best:.2f} CPU-s (least of {repeat}); "
          f"each window from the log's start {alone:.2f} CPU-s (one run), {alone / best:.1f}×")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure; the least is printed (default 3)")
    ap.add_argument("--per-window", action="store_true", help="also time the former per-window runs")
    a = ap.parse_args(argv)
    repeat = max(1, a.repeat)
    print(f"machine: {os.cpu_count()} CPUs, load average {_load()} (1/5/15 min) before")
    r, d = whole_processes(repeat)
    print(f"  ins-replay {LOG.name} --out DIR                       {r:6.2f} CPU-s (whole process, least of {repeat})")
    print(f"  ins-outage {LOG.name} {' '.join(SWEEP)}  {d:6.2f} CPU-s (whole process, least of {repeat})")
    verdict = "within" if d <= TARGET_RATIO * r else "ABOVE"
    print(f"  dense sweep / whole replay = {d / r:.2f} ({verdict} the target of {TARGET_RATIO:g}×)")
    if a.per_window:
        per_window(repeat)
    print(f"load average {_load()} after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
