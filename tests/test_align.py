"""Static alignment by seeded simulation: leveling, block statistics, gyrocompassing, verdicts.

The simulated IMU sits still at a known attitude; the ideal readings are f^b = C_nb·(−g^n) and
ω^b = C_nb·ω_ie^n, then the profile's noise model is applied (ins.sim.imu_errors). Rates are
lower than the sensors' own (100 Hz, 10 Hz): every budget here depends on noise densities, not on
the sample rate, and it keeps the suite fast.
"""
import math

import numpy as np
import pytest

from ins.align import (align_static, gyrocompass, level, level_jacobian, predict_block_sigma,
                       predict_level_sigma, predict_yaw_sigma)
from ins.config import config_path, load_profile, noise_model
from ins.earth import gravity_ned, omega_ie_n
from ins.errors import InputError
from ins.heading import Magnetometer
from ins.init import static_attitude
from ins.nav.alignment import level_static
from ins.rotation import euler_to_dcm, wrap_pi
from ins.sim.imu_errors import apply_imu_errors
from ins.types import ImuBatch

D = math.radians
ADIS = noise_model(load_profile(config_path("imu/adis16354.toml")))
TACT = noise_model(load_profile(config_path("imu/tactical.toml")))
LIMIT = D(5.0)


def ideal(roll, pitch, yaw, lat, n):
    C_bn = euler_to_dcm(roll, pitch, yaw)
    w = np.tile(C_bn.T @ omega_ie_n(lat), (n, 1))
    f = np.tile(C_bn.T @ -gravity_ned(lat, 0.0), (n, 1))
    return w, f


def sim_batch(noise, roll, pitch, yaw, lat, T_s, fs, rng, **kw):
    n = int(round(T_s * fs))
    w, f = ideal(roll, pitch, yaw, lat, n)
    g, a, _ = apply_imu_errors(w, f, fs, noise, rng, **kw)
    return ImuBatch.from_rates(1000.0 + np.arange(1, n + 1) / fs, g, a)


# --- exact formulas (no noise) ---------------------------------------------------------------
@pytest.mark.parametrize("lat_deg", [0.0, 30.0, 60.0, 80.0, -45.0])
def test_level_and_gyrocompass_exact_without_noise(lat_deg):
    lat = D(lat_deg)
    for r in (-30, -10, 0, 20, 30):
        for p in (-30, 0, 15, 30):
            for y in range(-180, 180, 45):
                w, f = ideal(D(r), D(p), D(y), lat, 1)
                rr, pp = level(f[0])
                yy = gyrocompass(w[0], rr, pp)
                # Pure arithmetic: double precision round-off only.
                assert abs(rr - D(r)) < 1e-12 and abs(pp - D(p)) < 1e-12
                assert abs(wrap_pi(yy - D(y))) < 1e-9


def test_level_four_quadrant_upside_down():
    # Upside down (roll 180°): f_b = [0, 0, +g]; atan2 must give ±180°, not 0.
    r, p = level(np.array([0.0, 0.0, 9.8]))
    assert abs(abs(r) - math.pi) < 1e-12 and abs(p) < 1e-12


def test_level_jacobian_matches_finite_difference():
    f = np.array([1.3, -2.1, -9.3])
    J = level_jacobian(f)
    h = 1e-6
    num = np.column_stack([(np.array(level(f + h * e)) - np.array(level(f - h * e))) / (2 * h) for e in np.eye(3)])
    assert np.allclose(J, num, atol=1e-8)


# --- leveling: the paper's experiment, ADIS16354 noise, 360 s --------------------------------
def test_leveling_adis_360s_tilts_headings_latitudes():
    rng = np.random.default_rng(20150708)
    cases = [(r, p, y, L) for r, p in [(0, 0), (-10, 0), (-20, 0), (-30, 0), (0, 10), (0, -10), (0, -20), (25, 30)]
             for y, L in [(0, 0), (137, 45), (250, 80)]]
    ratios = []
    for r, p, y, L in cases:
        b = sim_batch(ADIS, D(r), D(p), D(y), D(L), 360.0, 100.0, rng, turn_on_bias=False)
        res = align_static(b, ADIS, D(L), yaw_sigma_limit_rad=LIMIT)
        assert res.stationary, res.verdict
        er, ep = res.roll_rad - D(r), res.pitch_rad - D(p)
        # Acceptance: within 3 predicted σ and below 0.01°. The turn-on bias is off: no static
        # method separates a constant accelerometer bias from tilt (it is in *_sigma_total_rad).
        assert abs(er) < 3 * res.roll_sigma_rad and abs(ep) < 3 * res.pitch_sigma_rad
        assert abs(math.degrees(er)) < 0.01 and abs(math.degrees(ep)) < 0.01
        assert res.stats["blocks"] == 36
        ratios.append([res.stats["roll"]["std_deg"] / res.stats["predicted_block_sigma_deg"]["roll"],
                       res.stats["pitch"]["std_deg"] / res.stats["predicted_block_sigma_deg"]["pitch"]])
    # 10 s block σ within 20 % of the prediction: RMS over 24 sessions × 2 angles (each session's
    # std has ~15 % scatter with flicker in it; the mean of 48 is good to a few %).
    rms = math.sqrt(np.mean(np.square(ratios)))
    assert 0.8 < rms < 1.2, rms


def test_block_sigma_paper_figure_vrw_only():
    """With the paper's own VRW (0.25 m/s/√h mean) and no accelerometer bias instability, the
    predicted 10 s block σ is the paper's measured 0.0084° (its sessions: 0.0068–0.0090°), and
    simulation reproduces it within 20 %."""
    import dataclasses
    nm = dataclasses.replace(ADIS, accel_bi_mps2=np.zeros(3), accel_vrw_mps_sqrt_s=np.full(3, 0.26 / 60.0))
    sr, sp = predict_block_sigma(nm, 10.0, 36, np.array([0.0, 0.0, -9.8]))
    assert 0.0075 < math.degrees(sr) < 0.0090 and 0.0075 < math.degrees(sp) < 0.0090
    rng = np.random.default_rng(9)
    stds = []
    for k in range(10):
        b = sim_batch(nm, D(-10), 0.0, D(36 * k), D(52), 360.0, 100.0, rng, turn_on_bias=False)
        res = align_static(b, nm, D(52), yaw_sigma_limit_rad=LIMIT)
        stds += [res.stats["roll"]["std_deg"], res.stats["pitch"]["std_deg"]]
    # 20 values of a std with 35 degrees of freedom: their RMS is good to ~3 %.
    rms = math.sqrt(np.mean(np.square(stds)))
    assert abs(rms / math.degrees(sr) - 1) < 0.2, rms


def test_level_sigma_shrinks_with_window_and_stops_at_floor():
    f = np.array([0.0, 0.0, -9.8])
    s10 = predict_level_sigma(ADIS, 10.0, f)[0]
    # 1e5 s: the white (VRW/√T) part is then < 5 % of the 0.05 mg flicker floor, so σ → floor
    s1000 = predict_level_sigma(ADIS, 1e5, f)[0]
    floor = 0.664 * ADIS.accel_bi_mps2[1] / 9.8
    assert s10 > s1000 > floor * 0.999 and s1000 < floor * 1.05  # white part gone, floor stays
    tot = predict_level_sigma(ADIS, 360.0, f, turn_on=True)[0]
    assert abs(tot - ADIS.accel_bias_sigma0_mps2[1] / 9.8) / tot < 0.01  # 8 mg turn-on dominates


# --- the one σ model against simulation ------------------------------------------------------
#: Seeds of the Monte Carlo checks: 100 seeds × 2 angles (or 3 axes) pooled. RMS(error)/σ of K
#: normal errors is √(χ²_K/K); for K = 200 its 0.01 % and 99.99 % quantiles are 0.82 and 1.19
#: (K = 300: 0.85, 1.15), so the band [0.8, 1.25] holds for a right σ at any seed, while a σ off
#: by a quarter (a wrong √T, a wrong axis) falls outside it.
MC_SEEDS = range(100)
MC_BAND = (0.8, 1.25)


def _still(noise, seed, T_s=60.0, fs=50.0, turn_on_bias=False):
    """Seeded samples at rest at a random tilt (±30°), heading and latitude (0–70°)."""
    rng = np.random.default_rng(seed)
    r, p = rng.uniform(-D(30), D(30), 2)
    y, lat = rng.uniform(-math.pi, math.pi), rng.uniform(0.0, D(70))
    n = int(round(T_s * fs))
    w, f = ideal(r, p, y, lat, n)
    g, a, err = apply_imu_errors(w, f, fs, noise, rng, turn_on_bias=turn_on_bias)
    return g, a, T_s, (r, p, y, lat), err


@pytest.mark.parametrize("turn_on", [False, True])
def test_levelling_sigma_matches_simulation(turn_on):
    """Roll/pitch errors over 100 seeds against the predicted σ: VRW over the window alone
    (``*_sigma_rad``), and with the 8 mg turn-on bias drawn per seed (``*_sigma_total_rad``).
    The accelerometer bias instability is zeroed: the simulated flicker has no content below
    1/window, so the 0.664·B floor of the model (a convention, docs/alignment.md) is not what a
    simulation of one window can check."""
    import dataclasses
    nm = dataclasses.replace(ADIS, accel_bi_mps2=np.zeros(3))
    z = []
    for seed in MC_SEEDS:
        g, a, T, (r, p, y, lat), _ = _still(nm, seed, turn_on_bias=turn_on)
        lv = level_static(g, a, T, nm, lat)
        s = (lv.roll_sigma_total_rad, lv.pitch_sigma_total_rad) if turn_on else (lv.roll_sigma_rad, lv.pitch_sigma_rad)
        z += [(lv.roll_rad - r) / s[0], (lv.pitch_rad - p) / s[1]]
    rms = math.sqrt(np.mean(np.square(z)))
    assert MC_BAND[0] < rms < MC_BAND[1], rms
    # the σ is what the profile says: VRW 0.27 m/s/√h over 60 s is 0.0034° on a level IMU
    lv = level_static(*ideal(0.0, 0.0, 0.0, D(45), 10), 60.0, nm, D(45))
    assert lv.roll_sigma_rad == pytest.approx(0.27 / 60.0 / math.sqrt(60.0) / np.linalg.norm(lv.mean_f_b_mps2),
                                              rel=1e-12)


def test_gyro_bias_at_rest_matches_simulation():
    """Gyro bias about a known heading: error over 100 seeds × 3 axes against the ARW/√T σ
    (tactical profile with its turn-on bias drawn; bias instability zeroed as above)."""
    import dataclasses
    nm = dataclasses.replace(TACT, gyro_bi_rps=np.zeros(3), accel_bi_mps2=np.zeros(3))
    z = []
    for seed in MC_SEEDS:
        g, a, T, (r, p, y, lat), err = _still(nm, seed, T_s=120.0, fs=10.0, turn_on_bias=True)
        lv = level_static(g, a, T, nm, lat, heading_rad=y)
        z += list((lv.b_g_rps - err.gyro_bias_rps[0]) / lv.b_g_sigma_rps)
    rms = math.sqrt(np.mean(np.square(z)))
    assert MC_BAND[0] < rms < MC_BAND[1], rms


def test_both_entry_points_give_the_same_levelling():
    """The navigator's static_attitude and ins-align's align_static level the same samples to
    the same roll, pitch, σ and gyro bias: exactly (one function computes them)."""
    for noise, seed in [(ADIS, 1), (ADIS, 2), (TACT, 3)]:
        g, a, _, (r, p, y, lat), _ = _still(noise, seed, turn_on_bias=True)
        fs = 50.0
        b = ImuBatch.from_rates(1000.0 + np.arange(1, len(g) + 1) / fs, g, a)
        res = align_static(b, noise, lat, yaw_sigma_limit_rad=LIMIT)
        assert res.stationary, res.verdict
        st = static_attitude(g, a, res.t1_s - res.t0_s, noise, lat)
        assert st.roll_rad == res.roll_rad and st.pitch_rad == res.pitch_rad
        assert st.roll_pitch_sigma_rad == max(res.roll_sigma_total_rad, res.pitch_sigma_total_rad)
        assert st.tilt_noise_sigma_rad == max(res.roll_sigma_rad, res.pitch_sigma_rad)
        if not res.gyrocompass_feasible:  # both remove only the vertical Earth rate then
            assert np.array_equal(st.b_g_rps, res.b_g_rps) and np.array_equal(st.b_g_sigma_rps, res.b_g_sigma_rps)


# --- gyrocompassing ------------------------------------------------------------------------
def _gc_runs(noise, lat, n_runs, T_s, fs, rng, headings=None, limit=LIMIT):
    errs, sig = [], []
    for i in range(n_runs):
        y = headings[i] if headings is not None else rng.uniform(-math.pi, math.pi)
        r, p = rng.uniform(-D(30), D(30), 2)
        b = sim_batch(noise, r, p, y, lat, T_s, fs, rng)
        res = align_static(b, noise, lat, yaw_sigma_limit_rad=limit)
        assert res.stationary, res.verdict
        errs.append(float(wrap_pi(res.gyrocompass_yaw_rad - y)))
        sig.append(res.gyrocompass_yaw_sigma_rad)
        if res.gyrocompass_feasible:
            assert res.heading_source == "gyrocompass" and res.yaw_rad == res.gyrocompass_yaw_rad
    return np.array(errs), np.array(sig)


def test_gyrocompass_tactical_45deg_all_headings():
    rng = np.random.default_rng(4)
    heads = np.radians(np.arange(0, 360, 10.0))
    e, s = _gc_runs(TACT, D(45), len(heads), 600.0, 2.0, rng, headings=heads)
    # Every heading within 3 predicted σ (36 seeded draws; P(any beyond 3σ) ≈ 9 %, fixed by seed).
    assert np.all(np.abs(e) < 3 * s), np.degrees(e / s)
    # σ_yaw ≈ 1.66°: turn-on 0.3 °/h over the 10.6 °/h horizontal Earth rate at 45°.
    assert 1.5 < math.degrees(s.mean()) < 1.8


def test_gyrocompass_tactical_monte_carlo_sigma():
    rng = np.random.default_rng(45)
    e, s = _gc_runs(TACT, D(45), 200, 600.0, 2.0, rng)
    # Monte Carlo σ within 20 % of the prediction (200 runs: the std itself is good to ±5 %).
    ratio = np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(s**2))
    assert 0.8 < ratio < 1.2, ratio
    assert abs(np.mean(e / s)) < 0.25  # no bias in yaw (mean of 200 N(0,1): σ 0.07)


@pytest.mark.parametrize("lat_deg", [0.0, 70.0])
def test_gyrocompass_sigma_grows_with_latitude(lat_deg):
    rng = np.random.default_rng(int(lat_deg) + 1)
    e, s = _gc_runs(TACT, D(lat_deg), 120, 600.0, 2.0, rng, limit=D(30))
    ratio = np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(s**2))
    assert 0.8 < ratio < 1.2, ratio  # 120 runs: ±6.5 % on the std
    s45, _ = predict_yaw_sigma(TACT, 600.0, D(45), 0.0, 0.0)
    # 1/cos L: at 70° σ_yaw is cos45/cos70 = 2.07 × the 45° value.
    assert abs(s.mean() / s45 - math.cos(D(45)) / math.cos(D(lat_deg))) < 0.02


def test_adis16354_gyrocompass_infeasible_with_numbers():
    rng = np.random.default_rng(16354)
    b = sim_batch(ADIS, D(2), D(-3), D(75), D(45), 360.0, 100.0, rng)
    res = align_static(b, ADIS, D(45), yaw_sigma_limit_rad=LIMIT)
    assert res.stationary
    assert not res.gyrocompass_feasible and res.yaw_rad is None and res.yaw_sigma_rad is None
    assert res.heading_source == "gnss_cog"
    v = res.verdict
    assert "infeasible" in v and "10.6 °/h" in v and "45.00° latitude" in v  # Earth rate at 45°
    assert "300 °/h" in v  # the turn-on bias the profile states
    gc = res.stats["gyrocompass"]
    # Even with the turn-on bias calibrated away, the 0.664·B floor (≥ 28.7 °/h) is > Earth rate.
    assert gc["bias_instability_floor_deg_h"] > 2.5 * gc["horizontal_earth_rate_deg_h"]
    s_no_turn_on, _ = predict_yaw_sigma(ADIS, 360.0, D(45), 0.0, 0.0, turn_on=False)
    assert s_no_turn_on > D(100)


def test_pole_makes_any_gyro_infeasible():
    rng = np.random.default_rng(90)
    b = sim_batch(TACT, 0.0, 0.0, 0.0, D(89.9), 120.0, 10.0, rng)
    res = align_static(b, TACT, D(89.9), yaw_sigma_limit_rad=LIMIT)
    assert not res.gyrocompass_feasible and "infeasible" in res.verdict
    assert res.stats["gyrocompass"]["horizontal_earth_rate_deg_h"] < 0.03


# --- heading fallbacks -----------------------------------------------------------------------
def test_heading_sources_priority():
    rng = np.random.default_rng(3)
    b = sim_batch(ADIS, D(5), D(-4), D(100), D(40), 60.0, 100.0, rng)
    res = align_static(b, ADIS, D(40), yaw_sigma_limit_rad=LIMIT, heading_rad=D(30), heading_sigma_rad=D(2))
    assert res.heading_source == "user" and abs(res.yaw_rad - D(30)) < 1e-12 and res.yaw_sigma_rad == D(2)
    # Magnetometer: field with 60° dip, declination 8° E; magnetic north at true 8°.
    dec, dip = D(8), D(60)
    m_n = np.array([math.cos(dip) * math.cos(dec), math.cos(dip) * math.sin(dec), math.sin(dip)])
    C_bn = euler_to_dcm(D(5), D(-4), D(100))
    mag = Magnetometer(m_b=C_bn.T @ m_n, declination_rad=dec, heading_sigma_rad=D(3))
    res = align_static(b, ADIS, D(40), yaw_sigma_limit_rad=LIMIT, magnetometer=mag)
    assert res.heading_source == "magnetometer"
    # Tilt compensation with the levelled roll/pitch (errors ~0.2° from the 8 mg turn-on bias)
    # and a 60° dip: the yaw error stays below tan(dip)·tilt error ≈ 0.5°.
    assert abs(math.degrees(wrap_pi(res.yaw_rad - D(100)))) < 0.6
    res = align_static(b, ADIS, None, yaw_sigma_limit_rad=LIMIT, gnss_available=False)
    assert res.heading_source == "none" and res.yaw_rad is None and "latitude unknown" in res.verdict


# --- refusing a moving window ---------------------------------------------------------------
def test_moving_window_refused_and_located():
    rng = np.random.default_rng(11)
    fs = 100.0
    b = sim_batch(ADIS, 0.0, 0.0, 0.0, D(45), 60.0, fs, rng)
    t_rel = b.t_s - (b.t_s[0] - 1 / fs)
    burst = (t_rel > 40.0) & (t_rel < 43.0)  # someone bumps the table: 2 Hz rocking, 5°/s, 0.5 m/s²
    b.omega_ib_b_rps[burst, 0] += D(5.0) * np.sin(2 * np.pi * 2.0 * t_rel[burst])
    b.f_ib_b_mps2[burst, 1] += 0.5 * np.sin(2 * np.pi * 2.0 * t_rel[burst])
    res = align_static(b, ADIS, D(45), yaw_sigma_limit_rad=LIMIT)
    assert not res.stationary and res.yaw_rad is None
    assert res.verdict.startswith("refused") and "39.8" in res.verdict
    (a, c), = [(s - b.t_s[0], e - b.t_s[0]) for s, e in res.motion]
    # Located to within the half window (0.25 s) plus the sine's zero crossings at the edges.
    assert 39.6 < a < 40.3 and 42.7 < c < 43.4, (a, c)


def test_smooth_rotation_refused_by_mean_rate():
    rng = np.random.default_rng(12)
    b = sim_batch(ADIS, 0.0, 0.0, 0.0, D(45), 30.0, 100.0, rng, turn_on_bias=False)
    b.omega_ib_b_rps[:, 2] += D(1.0)  # a turntable at 1 °/s: no variance, only a mean
    res = align_static(b, ADIS, D(45), yaw_sigma_limit_rad=LIMIT)
    assert not res.stationary and "mean rotation rate 1.0" in res.verdict


def test_empty_and_unusable_windows_are_clear_errors():
    with pytest.raises(InputError, match="IMU sample"):
        align_static(ImuBatch.empty(), ADIS, None, yaw_sigma_limit_rad=LIMIT)
    b = sim_batch(ADIS, 0.0, 0.0, 0.0, 0.0, 1.0, 100.0, np.random.default_rng(0))
    b.f_ib_b_mps2[:] = np.nan
    with pytest.raises(InputError, match="no usable"):
        align_static(b, ADIS, None, yaw_sigma_limit_rad=LIMIT)


def test_zero_specific_force_is_refused_not_a_crash():
    # A dead accelerometer (all zeros) or free fall: |f| is 9.8 m/s² from gravity, so refused.
    b = sim_batch(ADIS, 0.0, 0.0, 0.0, D(45), 5.0, 100.0, np.random.default_rng(5))
    b.f_ib_b_mps2[:] = 0.0
    res = align_static(b, ADIS, D(45), yaw_sigma_limit_rad=LIMIT)
    assert not res.stationary and "differs from gravity" in res.verdict
    assert res.yaw_rad is None and res.pitch_sigma_rad > 1.0  # σ huge, not an exception


def test_accelerometer_in_g_gets_a_units_hint():
    b = sim_batch(ADIS, 0.0, 0.0, 0.0, D(45), 5.0, 100.0, np.random.default_rng(6))
    b.f_ib_b_mps2 /= 9.80665  # a CSV written in g
    res = align_static(b, ADIS, D(45), yaw_sigma_limit_rad=LIMIT)
    assert not res.stationary and "in g instead of m/s²" in res.verdict


@pytest.mark.parametrize("T_s", [60.0, 600.0])
def test_gyrocompass_arw_term_scales_with_window(T_s):
    """White gyro noise only (ARW 0.05 °/√h, no bias): σ_yaw = N/√T / (ω_e cos L), so the
    window-length term of the budget is tested on its own (0.66° at 600 s, 2.1° at 60 s)."""
    import dataclasses
    nm = dataclasses.replace(TACT, gyro_arw_rad_sqrt_s=np.full(3, D(0.05) / 60.0), gyro_bi_rps=np.zeros(3),
                             gyro_bias_sigma0_rps=np.zeros(3))
    rng = np.random.default_rng(int(T_s))
    e, s = _gc_runs(nm, D(45), 120, T_s, 2.0, rng, limit=D(30))
    expect = D(0.05) / 60.0 / math.sqrt(T_s) / (7.292115e-5 * math.cos(D(45)))
    assert abs(s.mean() / expect - 1) < 0.01  # the tilt term (accelerometer) adds < 1 %
    ratio = np.sqrt(np.mean(e**2)) / np.sqrt(np.mean(s**2))
    assert 0.8 < ratio < 1.2, ratio  # 120 runs: ±6.5 % on the std
