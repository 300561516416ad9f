"""ADEV core against published references (Stable32, NIST SP 1065 NBS14, allantools), EDF
intervals, τ grid and sampling checks."""
import math

import numpy as np
import pytest

from conftest import shared_file
from ins.allan import (allan_deviation, check_sampling, confidence_interval, edf_overlapping,
                       phase_from_rate, spool_imu, spool_parts, tau_grid, combine_sums)
from ins.errors import InputError
from ins.types import ImuBatch


def _stable32(name):
    tab = np.loadtxt(shared_file(f"allan/ocxo/{name}"), comments="#")
    return tab[:, 0].astype(np.int64), tab[:, 2].astype(np.int64), tab[:, 5]


@pytest.fixture(scope="module")
def ocxo_y():
    f = np.loadtxt(shared_file("allan/ocxo/ocxo_frequency.txt"), comments="#")
    return (f - 1e7) / 1e7  # fractional frequency, the quantity Stable32 analysed


@pytest.mark.parametrize("table,overlapping", [("stable32_oadev_alltau.txt", True),
                                               ("stable32_adev_alltau.txt", False)])
def test_ocxo_equals_stable32_to_printed_digits(ocxo_y, table, overlapping):
    m, n_terms, sigma = _stable32(table)
    r = allan_deviation(ocxo_y, 1.0, m, overlapping=overlapping)
    # Stable32 prints 5 significant digits: ours, rounded the same way, must equal every row.
    rounded = np.array([float(f"{a:.4e}") for a in r.adev])
    assert np.array_equal(rounded, sigma), np.flatnonzero(rounded != sigma)
    assert np.array_equal(r.n_terms, n_terms)


# NIST SP 1065 §12.1/12.2 (Riley), as also used by Stable32's test suite.
NBS14_F = np.array([892.0, 809.0, 823.0, 798.0, 671.0, 644.0, 883.0, 903.0, 677.0])


def nbs14_1000():
    n = [1234567890]
    for _ in range(999):
        n.append((16807 * n[-1]) % 2147483647)
    assert n[1:4] == [395529916, 1209410747, 633705974]  # the first values SP 1065 prints
    return np.array(n) / 2147483647.0


@pytest.mark.parametrize("data,m,overlapping,ref", [
    (NBS14_F, [1, 2], False, [91.22945, 115.8082]),
    (NBS14_F, [1, 2], True, [91.22945, 85.95287]),
    (None, [1, 10, 100], False, [2.922319e-01, 9.965736e-02, 3.897804e-02]),
    (None, [1, 10, 100], True, [2.922319e-01, 9.159953e-02, 3.241343e-02]),
])
def test_nbs14_published_values(data, m, overlapping, ref):
    y = nbs14_1000() if data is None else data
    r = allan_deviation(y, 1.0, np.array(m), overlapping=overlapping)
    # Published to 7 digits (rounding ≤ 1.7e-7 relative): 1e-6 is the acceptance tolerance.
    np.testing.assert_allclose(r.adev, ref, rtol=1e-6)


def test_equals_allantools_oadev_to_1e12():
    allantools = pytest.importorskip("allantools")
    rng = np.random.default_rng(7)
    y = 9.8 + rng.standard_normal(200_000) * 1e-3 + np.cumsum(rng.standard_normal(200_000)) * 1e-6
    m = tau_grid(len(y), 0.01, per_decade=10)
    r = allan_deviation(y, 0.01, m)
    t2, ad, _, ns = allantools.oadev(y, rate=100.0, data_type="freq", taus=m * 0.01)
    assert np.array_equal(np.round(t2 / 0.01).astype(int), m)
    # Same phase construction (mean removed, cumsum); only the summation order differs: 1e-12.
    np.testing.assert_allclose(r.adev, ad, rtol=1e-12, atol=0)
    assert np.array_equal(r.n_terms, ns.astype(int))


def test_increments_equal_rates():
    rng = np.random.default_rng(3)
    y = rng.standard_normal(5000)
    m = np.array([1, 3, 10, 100])
    a = allan_deviation(y, 0.005, m).adev
    b = allan_deviation(y * 0.005, 0.005, m, kind="increment").adev
    np.testing.assert_allclose(a, b, rtol=1e-12)


def test_white_noise_level_and_ci_coverage():
    """68 % χ² interval from the EDF covers the true σ about 68 % of the time (white FM)."""
    rng = np.random.default_rng(11)
    reps, n = 2000, 2000
    y = rng.standard_normal((reps, n))
    x = np.concatenate([np.zeros((reps, 1)), np.cumsum(y, axis=1)], axis=1)
    for m in (10, 100):
        d = x[:, 2 * m:] - 2 * x[:, m:-m] + x[:, :-2 * m]
        adev = np.sqrt((d * d).mean(axis=1) / (2.0 * m * m))
        # the estimator on one row is the library's (checked against the reference sets above)
        assert adev[0] == pytest.approx(allan_deviation(y[0], 1.0, np.array([m])).adev[0], rel=1e-12)
        edf = edf_overlapping(n + 1, np.array([m]), np.array([0]))
        lo, hi = confidence_interval(adev, np.full(reps, edf[0]))
        true = 1.0 / math.sqrt(m)
        cov = np.mean((lo <= true) & (true <= hi))
        # Binomial σ of a 68 % rate over 2000 trials is 1 %; the EDF is an approximation: ±4 %.
        assert abs(cov - 0.683) < 0.04, (m, cov)
        assert np.median(adev) == pytest.approx(true, rel=0.03)  # white FM: σ = 1/√τ


def test_edf_is_not_sigma_over_sqrt_n():
    # At τ = T/10 the overlapping estimate of flicker FM has 5N²/(4m(N+3m)) = 9.6 EDF, not ~N terms.
    e = edf_overlapping(100_001, np.array([10_000]), np.array([-1]))
    assert e[0] == pytest.approx(9.6155, rel=1e-4)
    lo, hi = confidence_interval(np.array([1.0]), e)
    assert hi[0] / lo[0] > 1.35  # a wide interval, as SP 1065 Table 5 gives


def test_tau_grid_cap_and_readoff_points():
    m = tau_grid(360_000, 0.01)  # 1 h at 100 Hz
    tau = m * 0.01
    assert tau[0] == pytest.approx(0.01) and tau[-1] == pytest.approx(360.0)  # T/10 cap
    assert 1.0 in np.round(tau, 9) and 3.0 in np.round(tau, 9)
    per_dec = (len(m) - 2) / math.log10(36_000)
    assert 9 <= per_dec <= 11


def test_tau_too_long_for_record_is_an_error_naming_the_file():
    with pytest.raises(InputError, match=r"rec\.csv: record of 100 s .* too short for τ = 3600 s"):
        tau_grid(10_000, 0.01, tau_max_s=3600.0, name="rec.csv")
    with pytest.raises(InputError, match="too short"):
        tau_grid(2, 0.01, name="x")


def test_check_sampling_finds_gap_repeat_backwards():
    t = np.arange(20) * 0.01
    t = np.delete(t, [5, 6, 7])  # a gap of 3 samples before index 5
    t = np.insert(t, 10, t[9])  # a repeat at index 10
    rep = check_sampling(t)
    assert rep.gaps == [(5, 3.0)]
    assert rep.repeats == [10]
    t2 = t.copy()
    t2[14] = t2[13] - 0.001
    assert check_sampling(t2).backwards == [14]
    assert "sample 5 (3 samples missing)" in rep.describe("x.csv")
    assert "line 7 (3 samples missing)" in rep.describe("x.csv", 2, label="line")


def _batch_chunks(t, y, chunk=1000):
    w = np.column_stack([y, y * 2, y * 3])
    b = ImuBatch.from_rates(t, w, w + 9.8)
    return [b[i:i + chunk] for i in range(0, len(b), chunk)]


def test_spool_gap_policies(tmp_path):
    rng = np.random.default_rng(5)
    n = 10_000
    t = np.arange(n) * 0.01
    y = rng.standard_normal(n)
    keep = np.ones(n, dtype=bool)
    keep[4000:4010] = False  # 10 lost samples
    tg, yg = t[keep], y[keep]
    with pytest.raises(InputError, match=r"log\.mcap: non-uniform sampling: 1 time gap.*sample 4000 \(10 samples "
                                         r"missing\).*--gaps split"):
        spool_imu(_batch_chunks(tg, yg), str(tmp_path), "log.mcap")
    sp = spool_imu(_batch_chunks(tg, yg, 777), str(tmp_path), "log.mcap", gaps="split")
    assert sp.segments == [(0, 4000), (4000, 9990)]
    m = np.array([1, 10, 100])
    parts = spool_parts(sp, 0, m)
    pooled = combine_sums(m, 0.01, parts, 1.0)
    # Pooling equals the sums over the two halves computed directly (no term straddles the gap).
    direct = [allan_deviation(s, 0.01, m) for s in (y[:4000], y[4010:])]
    s_direct = sum(d.sums for d in direct)
    np.testing.assert_allclose(pooled.sums, s_direct, rtol=1e-12)
    sp2 = spool_imu(_batch_chunks(tg, yg, 500), str(tmp_path), "log.mcap", gaps="fill")
    assert sp2.n == n and sp2.filled == 10 and sp2.segments == [(0, n)]
    buf = np.empty(n)
    sp2.read_channel(3, 0, n, buf)  # ax = y + 9.8, the filled rows interpolated linearly
    assert buf[4005] == pytest.approx(9.8 + y[3999] + (y[4010] - y[3999]) * 6 / 11)


def test_spool_nan_and_backwards_are_errors(tmp_path):
    t = np.arange(100) * 0.01
    y = np.zeros(100)
    y[42] = np.nan
    with pytest.raises(InputError, match="a.csv: sample 42: NaN"):
        spool_imu(_batch_chunks(t, y), str(tmp_path), "a.csv")
    y[42] = 0
    t[60] = t[58]
    with pytest.raises(InputError, match="backward"):
        spool_imu(_batch_chunks(t, y), str(tmp_path), "a.csv", gaps="split")


def test_phase_from_rate_removes_mean():
    x = phase_from_rate(np.full(10, 9.8) + np.arange(10) * 0.0, 0.01)
    assert x[0] == 0.0 and np.allclose(x, 0.0)
