"""Navigator: alignment to navigation, push semantics, bad input, gating, long gaps, drills."""
import copy
import math

import numpy as np
import pytest

from gnss.geodesy import geodetic_to_ned
from ins.config import resolve_profile
from ins.pipeline import Navigator, PipelineConfig, run
from ins.types import FLAG_SATURATED, ImuBatch

IMU = resolve_profile("adis16354", "imu")
FILT = resolve_profile("filter", "filter")


@pytest.fixture(scope="module")
def sim():
    from ins.sim.trajectory import simulate_drive

    # 240 s car drive, 100 Hz ADIS16354-level noise, 1 Hz GNSS (1.5 m / 2.5 m / 0.1 m/s)
    return simulate_drive(240.0, 100.0, 1.0, seed=11, noise="adis16354", static_s=30.0)


@pytest.fixture(scope="module")
def clean(sim):
    return run(PipelineConfig(IMU, FILT, None), sim.imu, sim.fixes)


def _errors(sol, truth):
    idx = np.searchsorted(truth.t_s, sol.t_s - 1e-9)
    ok = (idx < len(truth.t_s)) & (np.abs(truth.t_s[np.minimum(idx, len(truth.t_s) - 1)] - sol.t_s) < 1e-6)
    sol, idx = sol[ok], idx[ok]
    t0 = truth
    e = geodetic_to_ned(sol.lat_rad, sol.lon_rad, sol.h_m, t0.lat_rad[0], t0.lon_rad[0], t0.h_m[0]) - \
        geodetic_to_ned(t0.lat_rad[idx], t0.lon_rad[idx], t0.h_m[idx], t0.lat_rad[0], t0.lon_rad[0], t0.h_m[0])
    dyaw = np.degrees(np.angle(np.exp(1j * (sol.rpy_rad[:, 2] - truth.rpy_rad[idx, 2]))))
    return sol.t_s, e, dyaw


def test_aligns_then_navigates_with_gnss(sim, clean):
    kinds = [e.kind for e in clean.events]
    assert "aligned" in kinds and "heading" in kinds  # levelling, then heading from the GNSS course
    t, e, dyaw = _errors(clean.solution, sim.truth)
    late = t > t[0] + 30.0
    # 1.5 m white GNSS noise at 1 Hz, smoothed by the INS: horizontal RMS well under the fix σ
    assert np.sqrt(np.mean(np.sum(e[late, :2] ** 2, 1))) < 1.0
    # heading observable through turns/accelerations: RMS below 1° once converged
    assert np.sqrt(np.mean(dyaw[late] ** 2)) < 1.0
    assert np.all(np.isfinite(clean.solution.sigma))


def test_small_pushes_and_late_fixes_give_the_same_solution(sim, clean):
    # Live use: IMU in ragged small batches (≤ 0.2 s), each fix delivered 0.05-0.25 s after its
    # time, so at most 0.45 s late (< hold_s = 0.5 s). The result must equal the replay's.
    rng = np.random.default_rng(0)
    nav = Navigator(PipelineConfig(IMU, FILT, None))
    imu = sim.imu[:9000]  # 30 s static, 60 s of driving: alignment, heading, ZUPT, turns
    fixes = [f for f in sim.fixes if f.t_s <= imu.t_s[-1]]
    delays = rng.uniform(0.05, 0.25, len(fixes))
    due = [f.t_s + d for f, d in zip(fixes, delays)]
    outs, i, j = [], 0, 0
    while i < len(imu):
        k = min(len(imu), i + int(rng.integers(1, 21)))
        outs.append(nav.push_imu(imu[i:k]))
        i = k
        while j < len(fixes) and due[j] <= imu.t_s[k - 1]:
            outs.append(nav.push_fix(fixes[j]))
            j += 1
    outs.append(nav.finish())
    from ins.pipeline import _merge
    live = _merge(outs).solution
    ref = run(PipelineConfig(IMU, FILT, None), imu, fixes).solution
    assert not any(e.kind == "fix_rejected" for e in _merge(outs).events)
    assert len(live) == len(ref)
    assert np.allclose(live.t_s, ref.t_s)
    assert np.allclose(live.lat_rad, ref.lat_rad, atol=1e-12)  # ~6 µm
    assert np.allclose(live.v_ned_mps, ref.v_ned_mps, atol=1e-7)


def test_bad_imu_samples_never_fused(sim, clean):
    imu = sim.imu[:]
    imu = ImuBatch.concat([imu])  # a copy
    n = len(imu)
    imu.f_ib_b_mps2[5000:5020] = np.nan  # NaN burst while driving
    imu.omega_ib_b_rps[7000:7010] = 50.0  # garbage flagged as saturated
    imu.flags[7000:7010] |= FLAG_SATURATED
    # 30 repeated rows and one backward stamp, as drive-0708 has
    dup = np.r_[np.arange(n), np.repeat(9000, 30)]
    dup.sort()
    imu = imu[dup]
    back = imu[12000:12001]
    back.t_s = back.t_s - 5.0
    imu = ImuBatch.concat([imu[:12001], back, imu[12001:]])
    # and a 1.5 s hole in the stream (a USB stall)
    keep = np.ones(len(imu), bool)
    keep[15000:15150] = False
    imu = imu[np.nonzero(keep)[0]]
    imu.dt_s[15000] = imu.t_s[15000] - imu.t_s[14999]
    out = run(PipelineConfig(IMU, FILT, None), imu, sim.fixes)
    assert sum(e.kind == "imu_bad" for e in out.events) >= 3
    assert any(e.kind == "imu_gap" for e in out.events)
    _, e_bad, _ = _errors(out.solution, sim.truth)
    _, e_ref, _ = _errors(clean.solution, sim.truth)
    assert np.all(np.isfinite(e_bad))
    # leaving out 0.2 s of flagged or NaN samples (crossed as a gap) costs centimetres, not metres
    assert np.max(np.linalg.norm(e_bad[:, :2], axis=1)) < np.max(np.linalg.norm(e_ref[:, :2], axis=1)) + 0.5


def test_fix_100m_off_is_gated_and_harmless(sim, clean):
    fixes = [copy.copy(f) for f in sim.fixes]
    k = 150
    fixes[k].lat_rad += 100.0 / 6.37e6  # 100 m north
    out = run(PipelineConfig(IMU, FILT, None), sim.imu, fixes)
    rej = [i for i in out.innovations if i.kind == "gnss_pos" and abs(i.t_s - fixes[k].t_s) < 1e-6]
    assert rej and not rej[0].accepted
    assert any(e.kind == "nis_gate" and abs(e.t_s - fixes[k].t_s) < 1e-6 for e in out.events)
    t, e, _ = _errors(out.solution, sim.truth)
    near = (t > fixes[k].t_s) & (t < fixes[k].t_s + 5)
    assert np.max(np.linalg.norm(e[near, :2], axis=1)) < 2.0


def test_withheld_window_not_fused_and_reported(sim):
    t0 = sim.fixes[120].t_s
    w = [(t0, t0 + 30.0)]
    out = run(PipelineConfig(IMU, FILT, None, withheld=w), sim.imu, sim.fixes)
    assert not any(w[0][0] <= i.t_s < w[0][1] for i in out.innovations if i.kind.startswith("gnss"))
    kinds = [e.kind for e in out.events]
    assert "outage_start" in kinds and "outage_end" in kinds
    sol = out.solution
    i_end = np.searchsorted(sol.t_s, w[0][1]) - 1
    i_start = np.searchsorted(sol.t_s, w[0][0])
    assert sol.sigma[i_end, 0] > 3 * sol.sigma[i_start, 0]  # σ grows during the outage


def test_output_rate_decimates(sim):
    out = run(PipelineConfig(IMU, FILT, None, output_rate_hz=10.0), sim.imu, sim.fixes)
    dt = np.diff(out.solution.t_s)
    assert np.allclose(np.median(dt), 0.1, atol=1e-6)


def test_ten_minute_gnss_gap_recovers():
    from ins.sim.trajectory import simulate_drive

    # 50 Hz to keep it cheap; 10 min without GNSS from 100 s on
    s = simulate_drive(800.0, 50.0, 1.0, seed=5, noise="adis16354", static_s=30.0)
    t_a = s.fixes[0].t_s + 99.5
    fixes = [f for f in s.fixes if not (t_a <= f.t_s < t_a + 600.0)]
    out = run(PipelineConfig(IMU, FILT, None), s.imu, fixes)
    sol = out.solution
    assert np.all(np.isfinite(sol.lat_rad)) and np.all(np.isfinite(sol.sigma))
    kinds = [e.kind for e in out.events]
    assert "fix_lost" in kinds and "fix_regained" in kinds
    assert not any(e.kind == "cov_failure" for e in out.events)
    t, e, _ = _errors(sol, s.truth)
    after = (t > t_a + 630.0) & (t < t_a + 690.0)
    # 30 s after GNSS returns the solution is back at GNSS level
    assert np.max(np.linalg.norm(e[after, :2], axis=1)) < 3.0


def test_user_heading_starts_navigation_at_the_first_fix_after_levelling(sim):
    yaw0 = math.degrees(sim.truth.rpy_rad[0, 2])
    out = run(PipelineConfig(IMU, FILT, None, heading_deg=yaw0), sim.imu, sim.fixes)
    t, e, dyaw = _errors(out.solution, sim.truth)
    # navigation starts right after the 30 s levelling (not when the car reaches 3 m/s)
    assert t[0] - sim.imu.t_s[0] < 32.0
    assert abs(dyaw[0]) < 1.0  # the given heading, within the levelling/propagation error
    assert np.sqrt(np.mean(np.sum(e[:, :2] ** 2, 1))) < 1.5


def test_many_events_per_batch_equal_one_event_per_batch(sim, monkeypatch):
    # One update path: the compiled batch applies whatever events are due, and stops wherever the
    # navigator's event logic must run. Handing it one event at a time (Navigator.MAX_EVENTS = 1)
    # must give the same solution, σ, innovations and events bit for bit (the same operations in
    # the same order; only where a batch stops differs). The input exercises every stop: a 100 m
    # outlier (NIS gate), a fix with a non-finite height, 5 s without fixes (fix lost /
    # regained), a drill window, a 10 Hz output rate.
    fixes = [copy.copy(f) for f in sim.fixes]
    for f in fixes:
        f.t_s += 0.0037  # between IMU samples: every update splits a sample (the compiled split)
    fixes[150].lat_rad += 100.0 / 6.37e6
    fixes[160].h_m = math.nan
    fixes = fixes[:170] + fixes[176:]
    t0 = sim.fixes[190].t_s
    cfg = PipelineConfig(IMU, FILT, None, withheld=[(t0, t0 + 12.0)], output_rate_hz=10.0)
    from ins.nav import filter as nav_filter
    from ins.nav import layout as L

    taken = []
    kernel = nav_filter.K.gnss_batch

    def counting(*args):
        kernel(*args)
        taken.append(int(args[-2][L.IO_N_EV]))

    monkeypatch.setattr(nav_filter.K, "gnss_batch", counting)
    outs = {}
    for m in (1, Navigator.MAX_EVENTS):
        monkeypatch.setattr(Navigator, "MAX_EVENTS", m)
        taken.clear()
        outs[m] = run(cfg, sim.imu, fixes)
        outs[m, "calls"] = (len(taken), sum(taken))
    a, b = outs[1], outs[Navigator.MAX_EVENTS]
    n_gnss = sum(i.kind.startswith("gnss") for i in b.innovations)
    assert outs[1, "calls"][1] == outs[Navigator.MAX_EVENTS, "calls"][1] >= n_gnss  # every event took that path
    assert outs[Navigator.MAX_EVENTS, "calls"][0] < 0.5 * outs[1, "calls"][0]  # and many events per call
    kinds = {e.kind for e in b.events}
    assert {"nis_gate", "fix_lost", "fix_regained", "outage_start", "outage_end"} <= kinds, kinds
    assert any("non-finite" in e.text for e in b.events)
    for k in ("t_s", "lat_rad", "lon_rad", "h_m", "v_ned_mps", "rpy_rad", "b_a_mps2", "b_g_rps", "sigma"):
        assert np.array_equal(getattr(a.solution, k), getattr(b.solution, k)), k
    assert [(i.t_s, i.kind, i.accepted) for i in a.innovations] == [(i.t_s, i.kind, i.accepted) for i in b.innovations]
    assert all(np.array_equal(x.z, y.z) and x.nis == y.nis and np.array_equal(x.S_diag, y.S_diag)
               for x, y in zip(a.innovations, b.innovations))
    assert [(e.t_s, e.kind, e.text) for e in a.events] == [(e.t_s, e.kind, e.text) for e in b.events]