"""Monte Carlo study of static alignment (bigger than the unit tests; prints its figures).

    PYTHONPATH=. .venv/bin/python tools/align_montecarlo.py [--runs 200] [--seed 1]

1. Leveling, ADIS16354 profile noise, 360 s sessions at random tilt (±30°), heading, latitude
   (0–80°): error vs the predicted σ, 10 s block σ vs its prediction.
2. The same with the paper's own figures (VRW 0.25 m/s/√h, no accelerometer bias instability):
   predicted and simulated block σ against the paper's measured 0.0084°.
3. Gyrocompassing, tactical profile, 600 s, per latitude: Monte Carlo σ_yaw vs predicted.
4. The ADIS16354 verdict: predicted σ_yaw by window length, with and without its turn-on bias,
   and the gyro bias a 1° gyrocompass would need.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time

import numpy as np

from ins.align import align_static, predict_yaw_sigma
from ins.config import config_path, load_profile, noise_model
from ins.earth import OMEGA_IE_RPS, gravity_ned, omega_ie_n
from ins.rotation import euler_to_dcm, wrap_pi
from ins.sim.imu_errors import apply_imu_errors
from ins.types import ImuBatch

D = math.radians


def sim(noise, r, p, y, lat, T, fs, rng, **kw):
    n = int(T * fs)
    C = euler_to_dcm(r, p, y)
    w = np.tile(C.T @ omega_ie_n(lat), (n, 1))
    f = np.tile(C.T @ -gravity_ned(lat, 0.0), (n, 1))
    g, a, _ = apply_imu_errors(w, f, fs, noise, rng, **kw)
    return ImuBatch.from_rates(np.arange(1, n + 1) / fs, g, a)


def leveling(noise, runs, rng, label):
    z, blk, err = [], [], []
    for _ in range(runs):
        r, p = rng.uniform(-D(30), D(30), 2)
        y, lat = rng.uniform(-math.pi, math.pi), rng.uniform(0, D(80))
        res = align_static(sim(noise, r, p, y, lat, 360.0, 100.0, rng, turn_on_bias=False), noise, lat,
                           yaw_sigma_limit_rad=D(5))
        e = np.array([res.roll_rad - r, res.pitch_rad - p])
        err.append(np.degrees(e))
        z.append(e / [res.roll_sigma_rad, res.pitch_sigma_rad])
        pb = res.stats["predicted_block_sigma_deg"]
        blk.append([res.stats["roll"]["std_deg"] / pb["roll"], res.stats["pitch"]["std_deg"] / pb["pitch"]])
    err, z, blk = map(np.asarray, (err, z, blk))
    print(f"{label}: {runs} sessions of 360 s")
    print(f"  max |error| roll {np.abs(err[:, 0]).max():.4f}°, pitch {np.abs(err[:, 1]).max():.4f}°; "
          f"RMS error/σ_pred {np.sqrt(np.mean(z**2)):.2f} (below 1 when σ carries a 0.664·B floor: "
          f"the simulated flicker has no content below 1/session)")
    print(f"  10 s block σ / predicted: RMS {np.sqrt(np.mean(blk**2)):.3f}, 5–95 % {np.percentile(blk, 5):.2f}–"
          f"{np.percentile(blk, 95):.2f}; last predicted block σ {pb['roll']:.4f}° / {pb['pitch']:.4f}°")


def gyrocompass(noise, runs, rng, lat_deg):
    e, s = [], []
    lat = D(lat_deg)
    for _ in range(runs):
        r, p = rng.uniform(-D(30), D(30), 2)
        y = rng.uniform(-math.pi, math.pi)
        res = align_static(sim(noise, r, p, y, lat, 600.0, 2.0, rng), noise, lat, yaw_sigma_limit_rad=D(5))
        e.append(float(wrap_pi(res.gyrocompass_yaw_rad - y)))
        s.append(res.gyrocompass_yaw_sigma_rad)
    e, s = np.asarray(e), np.asarray(s)
    ratio = np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(s**2))
    frac3 = np.mean(np.abs(e) > 3 * s)
    print(f"  lat {lat_deg:4.0f}°: predicted σ_yaw {math.degrees(s.mean()):6.2f}°, MC {math.degrees(np.sqrt(np.mean(e**2))):6.2f}° "
          f"(ratio {ratio:.3f}), beyond 3σ {100 * frac3:.1f} %, feasible at 5°: {'yes' if s.mean() <= D(5) else 'no'}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    adis = noise_model(load_profile(config_path("imu/adis16354.toml")))
    tact = noise_model(load_profile(config_path("imu/tactical.toml")))
    t0 = time.perf_counter()
    b_a_mg = float(np.max(adis.accel_bi_mps2)) / 9.80665e-3
    leveling(adis, max(a.runs // 4, 10), rng, f"1. leveling, ADIS16354 profile (accel B = {b_a_mg:.2g} mg)")
    paper = dataclasses.replace(adis, accel_bi_mps2=np.zeros(3), accel_vrw_mps_sqrt_s=np.full(3, 0.25 / 60))
    leveling(paper, max(a.runs // 4, 10), rng, "2. leveling, paper figures (VRW 0.25 m/s/√h, no accel B); paper measured 0.0084°")
    print("3. gyrocompassing, tactical profile (ARW 0.01 °/√h, B 0.1 °/h, turn-on 0.3 °/h), 600 s")
    for lat in (0, 30, 45, 60, 70, 80):
        gyrocompass(tact, a.runs, rng, lat)
    print("4. ADIS16354 gyrocompass budget at 45°")
    for T in (30.0, 360.0, 3600.0):
        s1, _ = predict_yaw_sigma(adis, T, D(45), 0.0, 0.0)
        s2, _ = predict_yaw_sigma(adis, T, D(45), 0.0, 0.0, turn_on=False)
        print(f"  T {T:6.0f} s: σ_yaw {math.degrees(s1):8.0f}° with the 300 °/h turn-on bias, "
              f"{math.degrees(s2):6.0f}° with it calibrated away (uniform yaw has σ 104°)")
    for lat in (0, 45, 60):
        w_h_deg_h = math.degrees(OMEGA_IE_RPS * math.cos(D(lat))) * 3600.0
        print(f"  {lat:2d}° latitude: horizontal Earth rate {w_h_deg_h:.1f} °/h; "
              f"1° of yaw needs a gyro bias error ≤ {w_h_deg_h * D(1.0):.3f} °/h; "
              f"the paper's 5 °/h rule of thumb gives σ_yaw ≈ {math.degrees(5.0 / w_h_deg_h):.0f}°")
    print(f"elapsed {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
