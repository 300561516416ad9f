"""Benchmark of the rerun sink: prints the seconds write_rrd takes for a synthetic replay.

    PYTHONPATH=. .venv/bin/python tools/bench_viewer.py [EPOCHS]

Default 100 000 epochs (1000 s of a 100 Hz solution, 4 Hz fixes with one innovation each),
the size of a long drive's replay. Prints epochs, seconds, epochs/s and the file size.
"""
import math
import os
import sys
import tempfile
import time

import numpy as np

os.environ.setdefault("RERUN_ANALYTICS", "0")

from ins.nav.layout import N_X  # noqa: E402
from ins.types import Event, GnssFix, Innovation, SolutionBatch  # noqa: E402
from ins.viewer import write_rrd  # noqa: E402


def synthetic(n: int, rate_hz: float = 100.0):
    t = 1.4e9 + np.arange(n) / rate_hz
    ang = 0.01 * (t - t[0])
    lat = math.radians(39.9) + 500 * np.sin(ang) / 6.37e6
    lon = math.radians(-105.1) + 500 * (1 - np.cos(ang)) / 4.9e6
    rng = np.random.default_rng(0)
    sol = SolutionBatch(t, lat, lon, np.full(n, 1600.0), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)),
                        rng.normal(size=(n, 3)) * 1e-3, rng.normal(size=(n, 3)) * 1e-5, np.abs(rng.normal(size=(n, N_X))))
    idx = np.arange(0, n, int(rate_hz / 4))
    fixes = [GnssFix(t_s=t[i], lat_rad=lat[i], lon_rad=lon[i], h_m=1600.0, h_acc_m=0.02, v_acc_m=0.03) for i in idx]
    inn = [Innovation(t[i], "gnss_pos", rng.normal(size=3), np.ones(3), float(rng.chisquare(3)), True) for i in idx]
    ev = [Event(t[0], "aligned", "aligned")]
    return sol, fixes, inn, ev


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("epochs", nargs="?", type=int, default=100_000, help="solution epochs (default 100 000)")
    n = ap.parse_args().epochs
    if n < 10:
        ap.error(f"epochs must be at least 10, got {n}")
    sol, fixes, inn, ev = synthetic(n)
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "bench.rrd")
        t = time.perf_counter()
        write_rrd(path, sol, fixes, inn, ev, outages=[(sol.t_s[n // 3], sol.t_s[n // 3] + 30.0)], truth=sol)
        dt = time.perf_counter() - t
        size = os.path.getsize(path)
    print(f"write_rrd: {n} epochs, {len(fixes)} fixes, {len(inn)} innovations (with truth): "
          f"{dt:.2f} s = {n / dt:,.0f} epochs/s, file {size / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
