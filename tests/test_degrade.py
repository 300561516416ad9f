"""Standalone-GNSS degrader (ins.sim.degrade, tools/degrade_gnss.py): the error statistics, the
epoch grid, the reported accuracies, the multipath jumps and a round trip through the tool.

Statistical tolerances are 4 standard errors of the estimate for the record used (so a correct
model fails about once in 15 000 seeds; every test is seeded and so deterministic anyway)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from ins.sim.degrade import (DegradeParams, degrade_fixes, gauss_markov, grid_indices, horizontal_error_m,
                             multipath_steps)
from ins.types import GnssFix

REPO = Path(__file__).resolve().parents[1]
T0_S = 1_400_000_000.0  # a GPS time on the whole-second grid
LAT0, LON0, H0 = math.radians(45.0), math.radians(7.0), 300.0


def rtk_fixes(n: int, rate_hz: float = 4.0, offset_s: float = 0.0, drop=()) -> list[GnssFix]:
    """A static RTK receiver: n fixes at rate_hz from T0_S + offset_s, indices ``drop`` removed."""
    t = T0_S + offset_s + np.arange(n) / rate_hz
    keep = np.ones(n, dtype=bool)
    keep[list(drop)] = False
    return [GnssFix(t_s=float(x), lat_rad=LAT0, lon_rad=LON0, h_m=H0, v_ned_mps=np.zeros(3), h_acc_m=0.014,
                    v_acc_m=0.01, s_acc_mps=0.05, num_sv=20, carrier=2, source="rtklib") for x in t[keep]]


def bartlett_sd(phi: float, lag: int, n: int) -> float:
    """Standard error of the lag-``lag`` sample autocorrelation of an AR(1) of coefficient φ
    (Bartlett's formula, Box & Jenkins 1976 eq. 2.1.15)."""
    p2 = phi**2
    return math.sqrt(((1 + p2) * (1 - phi ** (2 * lag)) / (1 - p2) - 2 * lag * phi ** (2 * lag)) / n)


def test_gauss_markov_std_and_correlation_time():
    tau, sigma, n = 30.0, 1.8, 200_000
    t = T0_S + np.arange(n, dtype=float)
    e = gauss_markov(t, sigma, tau, np.random.default_rng(1), axes=3)
    phi = math.exp(-1.0 / tau)
    # sample variance of an AR(1): relative standard error √(2(1+φ²)/((1−φ²) n)), 3 axes pooled
    rel_sd_var = math.sqrt(2 * (1 + phi**2) / (1 - phi**2) / (3 * n))
    assert np.std(e) == pytest.approx(sigma, rel=4 * rel_sd_var / 2)  # σ's error is half σ²'s
    lag = int(tau)
    rho = np.mean([np.corrcoef(e[:-lag, i], e[lag:, i])[0, 1] for i in range(3)])
    assert rho == pytest.approx(math.exp(-1.0), abs=4 * bartlett_sd(phi, lag, n) / math.sqrt(3))
    # starts stationary: the first sample of many independent runs has σ, not 0
    starts = gauss_markov(t[:2], sigma, tau, np.random.default_rng(2), axes=20_000)[0]
    assert np.std(starts) == pytest.approx(sigma, rel=4 / math.sqrt(2 * 20_000))


def test_gauss_markov_exact_over_a_gap():
    """Across a gap of Δt the correlation is exp(−Δt/τ), as the exact discretisation promises."""
    tau, m = 60.0, 40_000
    e = gauss_markov(T0_S + np.array([0.0, 1.0, 91.0]), 1.0, tau, np.random.default_rng(3), axes=m)
    rho = np.corrcoef(e[1], e[2])[0, 1]
    assert rho == pytest.approx(math.exp(-90.0 / tau), abs=4 * (1 - math.exp(-3.0) ** 2) / math.sqrt(m))


def degraded_static(n_s: int, **kw):
    p = DegradeParams(**{"acc_wander_ratio": 0.0, **kw})
    return p, degrade_fixes(rtk_fixes(n_s, 1.0), p, np.random.default_rng(4))


def test_white_part_vertical_ratio_and_velocity():
    """With GM off the position error is white with σ = white_m (down: ×vertical_ratio) and
    consecutive epochs are uncorrelated; velocity errors are white with sigma_vel_mps."""
    n = 20_000
    p, d = degraded_static(n, sigma_gm_m=0.0, white_m=0.5, vertical_ratio=2.0, sigma_vel_mps=0.07)
    e = d.err_ned_m
    tol = 4 / math.sqrt(2 * n)  # relative standard error of a σ estimated from n white samples
    assert np.std(e[:, :2]) == pytest.approx(0.5, rel=tol / math.sqrt(2))
    assert np.std(e[:, 2]) / np.std(e[:, :2]) == pytest.approx(2.0, rel=2 * tol)
    assert abs(np.corrcoef(e[:-1, 0], e[1:, 0])[0, 1]) < 4 / math.sqrt(n)
    dv = np.array([f.v_ned_mps for f in d.fixes])  # truth velocity is 0; quantised to 1 cm/s
    assert np.std(dv) == pytest.approx(0.07, rel=tol / math.sqrt(3) + 0.01)  # + quantisation (σ_q = 0.3 cm)


def test_combined_vertical_ratio_and_hacc_statistics():
    """GM 1.8 m + white 0.5 m: per-axis σ √(1.8² + 0.5²), down twice that, and |e_h| ≤ hAcc on
    1 − e⁻¹ of the epochs (hAcc is the horizontal RMS, the error is Rayleigh). τ = 15 s keeps
    the record short for the same number of independent samples; the statistics do not use τ."""
    n, tau = 30_000, 15.0
    p, d = degraded_static(n, tau_s=tau)
    sig = math.hypot(1.8, 0.5)
    n_eff = n / (2 * tau)  # independent samples of a GM record: T / 2τ
    e = d.err_ned_m
    assert np.std(e[:, :2]) == pytest.approx(sig, rel=4 / math.sqrt(2 * 2 * n_eff))
    assert np.std(e[:, 2]) / np.std(e[:, :2]) == pytest.approx(2.0, rel=4 / math.sqrt(n_eff))
    h_acc = np.array([f.h_acc_m for f in d.fixes])
    assert np.all(h_acc == pytest.approx(math.sqrt(2) * sig, abs=5e-4))  # no wander: constant, mm-rounded
    assert 2.0 <= h_acc[0] <= 4.0  # the open-sky range a u-blox 6 reports
    v_acc = np.array([f.v_acc_m for f in d.fixes])
    assert np.median(v_acc / h_acc) == pytest.approx(math.sqrt(2), rel=1e-3)
    frac = np.mean(horizontal_error_m(d.fixes, d.truth) <= h_acc)
    p_in = 1 - math.exp(-1)
    assert frac == pytest.approx(p_in, abs=4 * math.sqrt(p_in * (1 - p_in) / n_eff))


def test_accuracy_wander_keeps_the_mean():
    """The geometry wander moves hAcc about its nominal value with mean one (log-normal)."""
    n = 20_000
    p, d = degraded_static(n, acc_wander_ratio=0.15, acc_wander_tau_s=20.0)
    h_acc = np.array([f.h_acc_m for f in d.fixes])
    nominal = math.sqrt(2) * math.hypot(1.8, 0.5)
    n_eff = n / (2 * p.acc_wander_tau_s)
    assert np.mean(h_acc) == pytest.approx(nominal, rel=4 * 0.15 / math.sqrt(n_eff))
    assert np.std(np.log(h_acc)) == pytest.approx(0.15, rel=4 / math.sqrt(2 * n_eff))
    s_acc = np.array([f.s_acc_mps for f in d.fixes])
    assert 0.1 <= np.median(s_acc) <= 0.3  # u-blox 6 sAcc range (assumed, typical)


@pytest.mark.parametrize("rate_out, rate_in, offset", [(1.0, 4.0, 0.0), (1.0, 10.0, 0.03), (5.0, 10.0, 0.0),
                                                        (1.0, 1.0, 0.0)])
def test_grid_whole_seconds_no_gap_filling(rate_out, rate_in, offset):
    n = int(60 * rate_in)
    gap = range(int(20 * rate_in), math.ceil(30.5 * rate_in))  # fixes 20 s … 30.5 s from the start missing
    fixes = rtk_fixes(n, rate_in, offset, drop=gap)
    p = DegradeParams(rate_hz=rate_out, grid_tolerance_s=0.05)
    d = degrade_fixes(fixes, p, np.random.default_rng(0))
    t = np.array([f.t_s for f in d.fixes]) - T0_S
    epochs = np.round(t * rate_out) / rate_out
    assert np.all(np.abs(t - epochs) <= offset + 1e-6)  # each fix sits on its epoch (its own stamp)
    assert np.all(np.diff(epochs) > 0)  # one fix per epoch
    assert not np.any((epochs > 20.0 - 1e-9) & (epochs < 30.5))  # nothing invented in the gap
    t_in = np.array([f.t_s for f in fixes]) - T0_S
    expected = sum(np.min(np.abs(t_in - k / rate_out)) <= 0.05 for k in range(int(61 * rate_out)))  # brute force
    assert len(d.fixes) == expected
    assert [f.t_s for f in d.truth] == [f.t_s for f in d.fixes]


def test_grid_tolerance_drops_far_fixes():
    t = T0_S + np.array([0.0, 1.2, 2.04, 3.5])
    assert list(grid_indices(t, 1.0, 0.05)) == [0, 2]
    with pytest.raises(ValueError, match="half the epoch period"):
        DegradeParams(rate_hz=5.0, grid_tolerance_s=0.1)


def test_multipath_jumps():
    """Poisson count, step size and duration; switching jumps on changes nothing else."""
    n, rate = 36_000, 1.0 / 600.0
    t = T0_S + np.arange(n, dtype=float)
    off, jumps = multipath_steps(t, DegradeParams(jump_rate_hz=rate), np.random.default_rng(5))
    mean_count = n / (600.0 + 30.0)  # renewal process: gap 600 s + jump 30 s
    assert abs(len(jumps) - mean_count) <= 4 * math.sqrt(mean_count)
    for t0, t1, step in jumps:
        assert np.hypot(*step[:2]) == pytest.approx(4.0, abs=1e-12)
        assert 15.0 <= t1 - t0 <= 45.0
        inside = (t >= t0) & (t < t1)
        np.testing.assert_allclose(off[inside], np.broadcast_to(step, (inside.sum(), 3)), atol=1e-12)
    on = np.any(off != 0, axis=1)
    assert np.mean(on) == pytest.approx(30.0 / 630.0, abs=0.02)  # ≈ 4.8 % of the time in a jump
    fx = rtk_fixes(3000, 1.0)
    a = degrade_fixes(fx, DegradeParams(), np.random.default_rng(6))
    b = degrade_fixes(fx, DegradeParams(jump_rate_hz=rate), np.random.default_rng(6))
    assert len(b.jumps) > 0
    np.testing.assert_allclose(b.err_ned_m - a.err_ned_m, b.jump_ned_m, atol=1e-12)
    assert [f.h_acc_m for f in a.fixes] == [f.h_acc_m for f in b.fixes]  # the receiver does not notice


def test_from_profile_reads_degrade_section():
    from ins.config import loads_profile, resolve_profile

    lea = DegradeParams.from_profile(resolve_profile("lea-6t", "gnss"))
    assert (lea.sigma_gm_m, lea.tau_s, lea.white_m, lea.rate_hz) == (1.8, 120.0, 0.5, 1.0)
    prof = loads_profile('kind = "gnss"\nname = "x"\n[degrade]\ntau_s = 200.0\nrate_hz = 5.0\n'
                         'grid_tolerance_s = 0.05\n', "x.toml")
    p = DegradeParams.from_profile(prof, tau_s=90.0, white_m=None)
    assert (p.tau_s, p.rate_hz, p.white_m, p.grid_tolerance_s) == (90.0, 5.0, 0.5, 0.05)
    # no tolerance given: 0.1 s at 1 Hz, 0.4 of the period at 5 Hz (0.1 s would serve two epochs)
    assert lea.grid_tolerance_s == 0.1
    assert DegradeParams.from_profile(resolve_profile("lea-6t", "gnss"), rate_hz=5.0).grid_tolerance_s == pytest.approx(0.08)


# --- the tool ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rtk_log(tmp_path_factory):
    """A 100 s simulated drive at 50 Hz whose 4 Hz fixes are RTK-grade (2 cm), stored without
    /truth: the fixes are all the tool has, as in a real RTK log."""
    from ins.config import resolve_profile
    from ins.log import LogWriter
    from ins.sim.trajectory import simulate_drive

    r = simulate_drive(100.0, 50.0, 4.0, seed=3, gnss_sigma_h_m=0.02, gnss_sigma_v_m=0.03, gnss_sigma_vel_mps=0.02)
    path = tmp_path_factory.mktemp("degrade") / "rtk.mcap"
    prof = {"imu": resolve_profile("adis16354", "imu"), "gnss": resolve_profile("drive-0708-rtk", "gnss"),
            "mounting": resolve_profile("default", "mounting")}
    with LogWriter(path, profiles=prof, crash_safe=False) as w:
        w.write_imu(r.imu)
        for f in r.fixes:
            w.write_fix(f)
    return path, r.fixes


def tool(*args) -> int:
    sys.path.insert(0, str(REPO / "tools"))
    import degrade_gnss

    return degrade_gnss.main([str(a) for a in args])


def test_tool_round_trip(rtk_log, tmp_path, capsys):
    from ins.outage import reference_of
    from ins.replay import load_log

    src, rtk = rtk_log
    out = tmp_path / "lea.mcap"
    assert tool(src, "--out", out, "--seed", "1") == 0
    assert "horizontal error vs RTK" in capsys.readouterr().out
    loaded = load_log(out)
    assert loaded.profiles["gnss"].name == "lea-6t"
    assert loaded.profiles["gnss"].get("timing.velocity_lag_s") == 0.13  # carried from the RTK profile
    assert loaded.profiles["imu"].name == "adis16354"
    assert len(loaded.imu) == 5000
    t = np.array([f.t_s for f in loaded.fixes])
    assert np.allclose(t, np.round(t), atol=1e-6) and np.all(np.diff(t) == pytest.approx(1.0, abs=1e-6))
    ref = reference_of(loaded)
    assert ref.kind == "truth" and ref.antenna  # the withheld RTK, at the antenna
    np.testing.assert_array_equal(ref.t_s, [f.t_s for f in rtk])  # all of it, at its own 4 Hz
    np.testing.assert_array_equal(ref.lat_rad, [f.lat_rad for f in rtk])
    by_t = {f.t_s: f for f in rtk}
    e_h = horizontal_error_m(loaded.fixes, [by_t[x] for x in t])
    assert 0.1 < np.sqrt(np.mean(e_h**2)) < 10.0  # metres, not centimetres: degraded (100 s of GM)
    assert all(f.carrier == 0 and f.pos_cov_ned_m2 is None and 2.0 <= f.h_acc_m <= 4.0 for f in loaded.fixes)


def test_tool_bad_input(rtk_log, tmp_path, capsys):
    src, _ = rtk_log
    out = tmp_path / "o.mcap"
    out.write_bytes(b"keep")
    assert tool(src, "--out", out) == 2
    assert out.read_bytes() == b"keep"  # not overwritten without --force
    assert tool(tmp_path / "missing.mcap", "--out", tmp_path / "x.mcap") == 2
    assert tool(src, "--out", tmp_path / "y.mcap", "--rate", "10") == 2
    assert tool(src, "--out", tmp_path / "z.mcap", "--tau-s", "-1") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all("error:" in line and "Traceback" not in line for line in err)
    assert "exists" in err[0] and "missing.mcap" in err[1] and "5 Hz" in err[2] and "tau_s" in err[3]
    assert not (tmp_path / "z.mcap").exists() and not (tmp_path / "z.mcap.part").exists()
