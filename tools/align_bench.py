"""Speed of the static alignment on a long window (prints its figures).

    PYTHONPATH=. .venv/bin/python tools/align_bench.py [--minutes 60] [--rate 819.2]

White-noise ADIS16354 data at rest; times ``align_static`` (stationarity test, leveling, blocks,
gyrocompass budget) and ``detect_stationary`` alone.
"""
import argparse
import math
import time

import numpy as np

from ins.align import align_static
from ins.config import config_path, load_profile, noise_model
from ins.sim.imu_errors import white
from ins.stationary import detect_stationary
from ins.types import ImuBatch


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=819.2)
    a = ap.parse_args()
    nm = noise_model(load_profile(config_path("imu/adis16354.toml")))
    n = int(a.minutes * 60 * a.rate)
    rng = np.random.default_rng(0)
    g = white(n, a.rate, nm.gyro_arw_rad_sqrt_s, rng)
    f = white(n, a.rate, nm.accel_vrw_mps_sqrt_s, rng)
    f[:, 2] -= 9.806
    b = ImuBatch.from_rates(np.arange(1, n + 1) / a.rate, g, f)
    t = time.perf_counter()
    detect_stationary(g, f, 1.0 / a.rate, nm)
    t_det = time.perf_counter() - t
    t = time.perf_counter()
    res = align_static(b, nm, math.radians(45), yaw_sigma_limit_rad=math.radians(5))
    t_al = time.perf_counter() - t
    print(f"{n} samples ({a.minutes:g} min at {a.rate:g} Hz): detect_stationary {t_det:.2f} s "
          f"({n / t_det / 1e6:.2f} M samples/s), align_static {t_al:.2f} s ({res.stats['blocks']} blocks, "
          f"stationary={res.stationary})")


if __name__ == "__main__":
    main()
