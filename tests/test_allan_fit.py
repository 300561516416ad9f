"""IEEE-952 fit on synthetic data from ins.sim.imu_errors (which this also verifies) and on a
real ADIS16405 record."""
import math

import numpy as np
import pytest

from conftest import shared_file
from ins.allan import allan_deviation
from ins.noisefit import FLICKER_FLOOR, fit_noise
from ins.sim.imu_errors import flicker, gauss_markov, quantize_rate, random_walk, white

D2R = math.pi / 180.0
FS = 100.0


def _one_axis(v):
    return np.array([v, 0.0, 0.0])


@pytest.fixture(scope="module")
def day_record():
    """24 h at 100 Hz (8.64 M samples), one gyro axis at the paper's levels plus a RRW."""
    n = 8_640_000
    N = 5.8 * D2R / 60.0  # ARW 5.8 °/√h → rad/√s
    B = 0.013 * D2R  # bias instability 0.013 °/s = 46.8 °/h
    K = 45.0 * D2R / 3600.0 / 60.0  # RRW 45 °/h/√h: crosses the floor near T/10
    rng = np.random.default_rng(20150101)
    y = white(n, FS, _one_axis(N), rng)[:, 0]
    y += flicker(n, FS, _one_axis(B), rng)[:, 0]
    y += random_walk(n, FS, _one_axis(K), rng)[:, 0]
    return y, N, B, K


def test_day_record_fit_recovers_paper_levels(day_record):
    y, N, B, K = day_record
    r = allan_deviation(y, 1.0 / FS)
    assert r.tau_s[-1] == pytest.approx(8640.0)  # T/10 cap
    f = fit_noise(r)
    # N: ~8 million samples pin the white level to ≪ 1 %; ±2 % is the acceptance tolerance.
    assert f.coef("white") == pytest.approx(N, rel=0.02)
    # B: the flicker floor spans 100–3000 s, where the EDF is 50–1000. A study over 6 seeds
    # (tools/bench_allan.py --study 6) put the fitted B at +0.6…+9.2 % (rms 4.4 %; high when K
    # is not identified and its rise goes into B). This seed gives +4.8 %: ±10 % acceptance.
    assert f.coef("bias_instability") == pytest.approx(B, rel=0.10)
    # K is seen only in the last ~half decade (EDF 7–30): within a factor 2, or not identifiable.
    k = f.coef("rate_random_walk")
    assert k is None or 0.5 * K <= k <= 2.0 * K
    assert f.readoffs["white"].value == pytest.approx(N, rel=0.02)  # σ(1 s) read-off
    # GM correlation time: τ at the minimum / 1.89 (the model's if K is identified, else the data's)
    if k is None:
        assert f.corr_time_s * 1.89 == pytest.approx(r.tau_s[np.argmin(r.adev)])
    else:
        tt = np.logspace(1, np.log10(r.tau_s[-1]), 400)
        assert f.corr_time_s * 1.89 == pytest.approx(tt[np.argmin(f.model_adev(tt))], rel=0.03)
    # The confidence interval at 1 s is narrow (EDF ~1e5) and brackets the fitted model.
    i1 = int(np.argmin(np.abs(r.tau_s - 1.0)))
    assert r.adev_lo[i1] < r.adev[i1] < r.adev_hi[i1] and r.adev_hi[i1] / r.adev_lo[i1] < 1.01


def test_short_record_reports_rrw_not_identifiable():
    """One hour of white + flicker + the same RRW: K's +½ slope never shows; K must be null."""
    n = 360_000
    N, B, K = 5.8 * D2R / 60, 0.013 * D2R, 45.0 * D2R / 3600 / 60
    rng = np.random.default_rng(4)
    y = (white(n, FS, _one_axis(N), rng) + flicker(n, FS, _one_axis(B), rng)
         + random_walk(n, FS, _one_axis(K), rng))[:, 0]
    f = fit_noise(allan_deviation(y, 1.0 / FS))
    assert f.coef("rate_random_walk") is None
    assert f.as_dict()["rate_random_walk"] is None
    assert f.readoffs["rate_random_walk"].value is None
    assert f.upper[3] > 0  # an upper bound is still given
    assert f.coef("white") == pytest.approx(N, rel=0.02)


def test_generator_terms_have_their_ieee_adev():
    """ins.sim.imu_errors: each term alone has the textbook Allan deviation."""
    rng = np.random.default_rng(9)
    n = 400_000
    m = np.array([1, 10, 100, 1000, 4000])
    tau = m / FS
    # white: σ = N/√τ. EDF ≥ 150 at the longest τ: ±10 %; ±2 % at the short ones.
    Nw = 1e-3
    r = allan_deviation(white(n, FS, _one_axis(Nw), rng)[:, 0], 1 / FS, m)
    np.testing.assert_allclose(r.adev[:3], Nw / np.sqrt(tau[:3]), rtol=0.02)
    np.testing.assert_allclose(r.adev[3:], Nw / np.sqrt(tau[3:]), rtol=0.10)
    # flicker: flat floor 0.664·B between 10 τ0 and T/100 (EDF ≥ 100): ±8 %.
    Bf = 1e-4
    r = allan_deviation(flicker(n, FS, _one_axis(Bf), rng)[:, 0], 1 / FS, m[1:4])
    np.testing.assert_allclose(r.adev, FLICKER_FLOOR * Bf, rtol=0.08)
    # random walk: σ = K·√(τ/3); RWFM EDF ~ N/m: ±8 % at τ = 1 s, ±25 % at 10 s.
    Kr = 1e-5
    r = allan_deviation(random_walk(n, FS, _one_axis(Kr), rng)[:, 0], 1 / FS, np.array([100, 1000]))
    expect = Kr * np.sqrt(np.array([1.0, 10.0]) / 3)
    assert r.adev[0] == pytest.approx(expect[0], rel=0.08)
    assert r.adev[1] == pytest.approx(expect[1], rel=0.25)
    # quantization of the integral with step q: σ = √3·Q/τ with Q = q/√12 (beyond m = 1,
    # where consecutive rounding errors of a slowly moving angle correlate): ±5 %.
    q = 1e-4
    rate = 0.0123 + rng.standard_normal((n, 3)) * 2e-2
    err = quantize_rate(rate, FS, np.full(3, q))[:, 0] - rate[:, 0]
    r = allan_deviation(err, 1 / FS, np.array([10, 100]))
    np.testing.assert_allclose(r.adev, math.sqrt(3) * (q / math.sqrt(12)) / np.array([0.1, 1.0]), rtol=0.05)


def test_gauss_markov_adev_peak():
    """First-order GM (σ, T): ADEV peaks near 1.89 T at 0.617 σ (IEEE 952 C.6)."""
    rng = np.random.default_rng(2)
    T = 5.0
    g = gauss_markov(1_000_000, FS, _one_axis(1.0), _one_axis(T), rng)[:, 0]  # 10 000 s = 2000 T
    r = allan_deviation(g, 1 / FS, np.array([int(1.89 * T * FS)]))
    # EDF at 1.89 T over 2000 T is ~700 (±4 % in σ): ±8 %.
    assert r.adev[0] == pytest.approx(0.617, rel=0.08)


@pytest.fixture(scope="module")
def adis16405():
    d = np.load(shared_file("allan/adis16405/adis_16405_imu1.npz"))
    return d["counts"], float(d["gyro_lsb_dps"]), float(d["fs_hz"])


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_real_adis16405_gyro_in_datasheet_neighbourhood(adis16405, axis):
    counts, lsb_dps, fs = adis16405
    y = counts[:, axis].astype(float) * lsb_dps * D2R
    r = allan_deviation(y, 1.0 / fs)
    f = fit_noise(r)
    arw = f.coef("white") / (D2R / 60)  # °/√h
    b = f.coef("bias_instability") / (D2R / 3600)  # °/h
    # Datasheet: 0.05 °/s/√Hz ≈ 3 °/√h, in-run bias stability 25 °/h; the neighbourhood.
    assert 2.0 <= arw <= 3.5
    assert 15.0 <= b <= 40.0
    # stated with intervals: the fit's σ and the read-off's χ² interval are finite and bracket.
    assert 0 < f.sigma[1] < 0.05 * f.value[1] and 0 < f.sigma[2] < 0.5 * f.value[2]
    ro = f.readoffs["white"]
    assert ro.lo < ro.value < ro.hi and 2.0 <= ro.value / (D2R / 60) <= 3.5
    # K is identified on this record, so τ_c comes from the model's minimum, inside the range
    assert f.identifiable[3] and 10.0 < 1.89 * f.corr_time_s < 1000.0
