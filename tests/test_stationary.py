"""Stationarity detector: false-alarm rate on pure noise, detection and location of motion, and
the real drive-0708 start (stationary with the engine idling, then the car drives off)."""
import math

import numpy as np
import pytest

from ins.align import align_static
from ins.config import NoiseModel, config_path, load_profile, mounting, noise_model
from ins.sim.imu_errors import apply_imu_errors
from ins.stationary import (chi2_ratio_quantile, detect_stationary, family_sigma, motion_segments,
                            moving_std, stationary_segments, thresholds)
from ins.types import ImuBatch
from tests.conftest import shared_file

D = math.radians
ADIS = noise_model(load_profile(config_path("imu/adis16354.toml")))


def still(n, fs, rng, noise=ADIS):
    w = np.tile([1e-5, 2e-5, -5e-5], (n, 1))
    f = np.tile([0.1, -0.2, -9.8], (n, 1))
    g, a, _ = apply_imu_errors(w, f, fs, noise, rng)
    return g, a


def test_moving_std_matches_direct_computation():
    x = np.random.default_rng(0).standard_normal((200, 3)) + 1e4  # offset: cumsum cancellation
    s = moving_std(x, 20)
    for i in (0, 5, 10, 100, 199):
        lo, hi = max(i - 10, 0), min(i + 10, 200)
        assert np.allclose(s[i], x[lo:hi].std(axis=0, ddof=1), rtol=1e-9)


def test_chi2_quantile_is_conservative_and_close():
    # Exact χ²_ν/ν quantiles at a 5σ tail (scipy): Wilson–Hilferty is within 6 % and above them.
    for nu, exact in [(9, 5.3035), (49, 2.3536), (400, 1.39438)]:
        q = chi2_ratio_quantile(5.0, nu)
        assert exact <= q < 1.06 * exact
    assert family_sigma(5.0, 1) == pytest.approx(5.0, abs=1e-9)
    assert 6.0 < family_sigma(5.0, 1e4) < 7.0  # 5σ tail / 10⁴ ≈ 6.6σ


def test_no_false_alarm_on_noise_at_rest():
    rng = np.random.default_rng(1)
    fs = 200.0
    g, a = still(int(120 * fs), fs, rng)
    mask = detect_stationary(g, a, 1 / fs, ADIS, window_s=0.5, threshold_sigma=5.0)
    # 2 min at 200 Hz is 6 axes × 240 independent windows: at a per-window 5σ tail (3e-7)
    # not one sample may be flagged.
    assert mask.all()


def test_thresholds_follow_the_profile():
    g_thr, a_thr = thresholds(ADIS, 100.0, 50, 5.0)
    # Per-sample σ of white noise = density·√fs: 5.93 °/√h → 0.988 °/s at 100 Hz; the 5σ χ²₄₉
    # quantile lifts the variance by 2.36 → std ×1.54.
    assert math.degrees(g_thr[0]) == pytest.approx(5.93 / 60 * 10 * math.sqrt(2.3642), rel=0.01)
    # The accelerometer's 0.3 mg bias instability adds its in-window wander (B²/π)·ln W·k².
    wander = ADIS.accel_bi_mps2[2] ** 2 / math.pi * math.log(50) * 25.0
    assert a_thr[2] == pytest.approx(math.sqrt((0.27 / 60 * 10) ** 2 * 2.3642 + wander), rel=0.01)
    g2, _ = thresholds(ADIS, 100.0, 50, 5.0, vibration_gyro_rps=D(2.0))
    assert g2[0] > 2.0 * g_thr[0]


def test_motion_located():
    rng = np.random.default_rng(2)
    fs = 100.0
    g, a = still(int(30 * fs), fs, rng)
    t = np.arange(len(g)) / fs
    m = (t >= 12.0) & (t < 14.0)  # a 2 s turn: rate ramps 0 → 20 °/s → 0, a lateral push
    g[m, 2] += D(20.0) * np.sin(np.pi * (t[m] - 12.0) / 2.0)
    a[m, 1] += 1.0 * np.sin(2 * np.pi * (t[m] - 12.0))
    mask = detect_stationary(g, a, np.full(len(t), 1 / fs), ADIS)
    (a0, a1), = motion_segments(t, mask)
    # Flagged from where the window (±0.25 s) first reaches the motion until it leaves it;
    # the sine edges start slowly, so the located span lies within 0.3 s of the true one.
    assert 11.7 < a0 < 12.3 and 13.7 < a1 < 14.3
    assert stationary_segments(t, mask, min_duration_s=5.0) == [(0.0, pytest.approx(a0 - 0.01)),
                                                                 (pytest.approx(a1 + 0.01), t[-1])]


def test_segments_helpers():
    t = np.arange(10.0)
    mask = np.array([1, 1, 0, 0, 1, 1, 1, 0, 1, 1], bool)
    assert stationary_segments(t, mask) == [(0.0, 1.0), (4.0, 6.0), (8.0, 9.0)]
    assert motion_segments(t, mask) == [(2.0, 3.0), (7.0, 7.0)]
    assert stationary_segments(t, mask, min_duration_s=1.5) == [(4.0, 6.0)]
    assert motion_segments(t, np.ones(10, bool)) == []


def test_bad_shapes_and_rate_are_clear_errors():
    with pytest.raises(ValueError, match=r"\(N,3\)"):
        detect_stationary(np.zeros((5, 2)), np.zeros((5, 3)), 0.01, ADIS)
    with pytest.raises(ValueError, match="dt_s"):
        detect_stationary(np.zeros((5, 3)), np.zeros((5, 3)), 0.0, ADIS)


# --- real data: drive-0708 --------------------------------------------------------------
def _drive_noise() -> NoiseModel:
    """Noise of drive-0708's unnamed IMU, from ../shared/data/README.md: 1 s Allan deviation of
    the static start 2.3/2.6/0.4 °/√h and 0.2/0.45/0.45 m/s/√h (IMU axes). Bias figures are
    MEMS-typical guesses (10 °/h, 0.05 mg in-run; 0.2 °/s, 20 mg turn-on): no datasheet."""
    z = np.zeros(3)
    return NoiseModel(
        gyro_arw_rad_sqrt_s=np.radians([2.3, 2.6, 0.4]) / 60.0, gyro_bi_rps=np.full(3, D(10.0) / 3600),
        gyro_bias_tau_s=np.full(3, 300.0), gyro_rrw_rps_sqrt_s=z, gyro_bias_sigma0_rps=np.full(3, D(0.2)),
        accel_vrw_mps_sqrt_s=np.array([0.2, 0.45, 0.45]) / 60.0, accel_bi_mps2=np.full(3, 0.5e-3),
        accel_bias_tau_s=np.full(3, 300.0), accel_rrw_mps2_sqrt_s=z, accel_bias_sigma0_mps2=np.full(3, 0.2))


@pytest.fixture(scope="module")
def drive():
    from ins.importers.rtklib import read_imu_csv

    csv = shared_file("drive-0708/imu_1934.csv")
    imu = read_imu_csv(csv, str(csv) + ".tag")
    mnt = mounting(load_profile(config_path("mounting/drive-0708.toml")))
    body = ImuBatch(t_s=imu.t_s, dt_s=imu.dt_s, omega_ib_b_rps=imu.omega_ib_b_rps @ mnt.C_b_imu.T,
                    f_ib_b_mps2=imu.f_ib_b_mps2 @ mnt.C_b_imu.T, flags=imu.flags)
    return body, mnt


def _window(body, a, c):
    t0 = body.t_s[0]
    return body[np.flatnonzero((body.t_s >= t0 + a) & (body.t_s < t0 + c))]


def test_drive0708_static_start_levels_stably(drive):
    body, mnt = drive
    res = align_static(_window(body, 0.0, 30.0), _drive_noise(), D(40.0966), yaw_sigma_limit_rad=D(5),
                       platform="wheeled", C_b_imu=mnt.C_b_imu)
    assert res.stationary, res.verdict
    # The README's mounting levels the start to −0.04° pitch; roll about −1.16° (the car's own).
    assert abs(math.degrees(res.pitch_rad) + 0.04) < 0.02
    assert -1.3 < math.degrees(res.roll_rad) < -1.0
    assert res.stats["blocks"] == 3
    # Block scatter: pitch 0.02°, roll 0.10° (people getting in shift the car's roll ~0.2°;
    # the one knock at 22.8 s is dropped). Both far below the 1° a filter would start with.
    assert res.stats["pitch"]["std_deg"] < 0.05 and res.stats["roll"]["std_deg"] < 0.2
    assert len(res.stats["transients_s"]) <= 2
    # MEMS gyro: no gyrocompass; heading from GNSS course once driving.
    assert not res.gyrocompass_feasible and res.heading_source == "gnss_cog"


def test_drive0708_window_across_start_of_motion_refused(drive):
    body, mnt = drive
    res = align_static(_window(body, 25.0, 45.0), _drive_noise(), D(40.0966), yaw_sigma_limit_rad=D(5),
                       platform="wheeled", C_b_imu=mnt.C_b_imu)
    assert not res.stationary and res.verdict.startswith("refused")
    # The car pulls away about 36 s after the first IMU sample (11 s into this window).
    first = res.motion[0][0] - body.t_s[0]
    assert 34.0 < first < 38.0, first
    assert sum(c - a for a, c in res.motion) > 4.0  # driving, not a knock


def test_compiled_window_masks_equal_the_detector():
    # the navigator's per-push pass (ins.stationary.window_masks, running sums over just the new
    # rows) must give the masks of stationary_test/moving_std (cumulative sums over the whole
    # array), for rows at the ends and inside, at rest, moving and at the threshold's edge
    from ins.config import noise_model, resolve_profile
    from ins.stationary import stationary_test, thresholds, window_masks

    nm = noise_model(resolve_profile("adis16354", "imu"))
    rng = np.random.default_rng(5)
    n, dt = 3000, 0.01
    sig_w = np.asarray(nm.gyro_arw_rad_sqrt_s) / np.sqrt(dt)
    sig_f = np.asarray(nm.accel_vrw_mps_sqrt_s) / np.sqrt(dt)
    w = rng.normal(0, 1, (n, 3)) * sig_w
    f = rng.normal(0, 1, (n, 3)) * sig_f + [0.0, 0.0, -9.8]
    w[1000:1600] += rng.normal(0, 0.3, (600, 3))  # moving
    f[2000:2400] *= 1.0 + 0.02 * np.sin(np.arange(400) / 7.0)[:, None]  # a marginal stretch
    st = stationary_test(w, f, dt, nm, 0.5, 3.0)
    g2, a2 = thresholds(nm, 1 / dt, st.window_samples, 5.0)
    ma_ref = np.all(st.gyro_std_rps <= g2, 1) & np.all(st.accel_std_mps2 <= a2, 1)
    assert 0.1 < st.mask.mean() < 0.9  # both outcomes present
    for lo, hi in ((0, n), (0, 7), (990, 1010), (1500, 2500), (n - 30, n)):
        mz = np.empty(hi - lo, bool)
        ma = np.empty(hi - lo, bool)
        window_masks(w, f, st.window_samples, st.gyro_threshold_rps, st.accel_threshold_mps2, g2, a2, lo, hi, mz, ma)
        assert np.array_equal(mz, st.mask[lo:hi]), (lo, hi)
        assert np.array_equal(ma, ma_ref[lo:hi]), (lo, hi)


def test_compiled_moving_mean_rows():
    from ins.nav.rest import moving_mean_rows as _moving_mean_rows

    rng = np.random.default_rng(6)
    x = rng.normal(0, 1, (500, 3)) + [0.1, -9.8, 3.0]
    for w in (3, 10, 51):
        i = np.arange(len(x))
        lo = np.clip(i - w // 2, 0, len(x))
        hi = np.clip(i - w // 2 + w, 0, len(x))
        ref = np.array([x[a:b].mean(0) for a, b in zip(lo, hi)])
        for r0, r1 in ((0, 500), (0, 4), (200, 260), (480, 500)):
            assert np.allclose(_moving_mean_rows(x, w, r0, r1), ref[r0:r1], atol=1e-12, rtol=0)


def test_rest_reference_rearms_at_a_stop_reached_while_braking():
    # The ZUPT mask's rest reference (ins.nav.rest.rest_reference). Braking into a stop: the
    # variance test says "rest" 0.3 s before the car stands (window-mean f_x still −1 m/s²), the
    # reference is taken there and breaks when the mean settles at 0. It must re-arm once the
    # means have held for REST_REARM_S, and stay on for the rest of the stop.
    from ins.nav.rest import RestDetector, rest_reference

    dt, n = 0.01, 500
    mf = np.tile([0.0, 0.0, -9.8], (n, 1))
    mf[:30, 0] = -1.0  # still braking for 0.3 s
    mw = np.zeros((n, 3))
    z = np.ones(n, dtype=bool)
    st, off = np.zeros(16), np.array([np.inf])
    rest_reference(z, mf, mw, 0.07, 0.006, dt, RestDetector.REST_RESET_S, RestDetector.REST_REARM_S, st, off)
    on = np.nonzero(z[30:])[0]
    assert not z[30] and len(on) and z[30 + on[0]:].all()
    # re-armed after the 1 s hold (±1 sample), not before
    assert abs(on[0] * dt - RestDetector.REST_REARM_S) <= dt + 1e-9
    # A smooth start from rest (f_x ramps 0 → 0.5 m/s² over 1 s, no variance): the mask breaks and
    # stays off while the mean moves. (Held at a constant 0.5 m/s² for 1 s more it would re-arm:
    # the variance test's blind spot, which in a car road vibration closes within the first
    # metres, and a GNSS velocity saying "moving" vetoes.)
    mf2 = np.tile([0.0, 0.0, -9.8], (n, 1))
    mf2[100:, 0] = np.minimum(np.arange(n - 100) * 0.01 * 0.5, 0.5)
    z2 = np.ones(n, dtype=bool)
    st2, off2 = np.zeros(16), np.array([np.inf])
    rest_reference(z2, mf2, mw, 0.07, 0.006, dt, RestDetector.REST_RESET_S, RestDetector.REST_REARM_S, st2, off2)
    k = int(np.argmin(z2))
    assert 100 < k < 130 and not z2[k:200].any()
