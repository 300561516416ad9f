"""Every GNSS fix is kept or dropped by its own latency (arrival − its time) against hold_s, so
the navigator fed as ins-run feeds it (IMU and fixes interleaved by arrival) and as a replay
feeds it (each fix before the samples after its time, ins.nav.feed.run) takes the same decision
on every fix and gives the same solution.

The end-to-end check (ins-emulate with late GNSS epochs, ins-run, ins-replay of its log) is
``test_live_session_and_its_replay_decide_alike``.
"""
from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from ins.config import resolve_profile
from ins.nav.feed import merge
from ins.pipeline import Navigator, PipelineConfig, run

IMU = resolve_profile("adis16354", "imu")
FILT = resolve_profile("filter", "filter")
HOLD_S = 0.5
#: the arrival of an IMU read after its newest sample (USB and scheduling, s)
IMU_TRANSPORT_S = 0.002


@pytest.fixture(scope="module")
def sim():
    from ins.sim.trajectory import simulate_drive

    # 30 s at rest (levelling), then 60 s of driving (heading from the course, GNSS updates)
    return simulate_drive(90.0, 100.0, 1.0, seed=5, noise="adis16354", static_s=30.0)


def _with_arrivals(fixes, t0, late: dict[float, float], seed=0):
    """The fixes with arrival times: 0.05-0.25 s after their time (a receiver and port within
    the hold), those at ``t0 + k`` (k in ``late``) ``late[k]`` s after theirs."""
    rng = np.random.default_rng(seed)
    out = []
    for f in fixes:
        d = next((v for k, v in late.items() if abs(f.t_s - (t0 + k)) < 1e-6), float(rng.uniform(0.05, 0.25)))
        out.append(dataclasses.replace(f, arrival_t_s=f.t_s + d))
    return out


def _live_style(cfg, imu, fixes, imu_ahead_s=0.0, seed=1):
    """IMU in ragged reads of 1-20 samples, each arriving IMU_TRANSPORT_S after its newest
    sample (``imu_ahead_s`` > 0: the time base puts samples that much after their arrival), the
    fixes pushed between them in arrival order, as ins-run's main loop hands them on."""
    rng = np.random.default_rng(seed)
    nav = Navigator(cfg)
    fx = sorted(fixes, key=lambda f: f.arrival_t_s if np.isfinite(f.arrival_t_s) else f.t_s + 0.1)
    outs, i, j = [], 0, 0
    while i < len(imu):
        k = min(len(imu), i + int(rng.integers(1, 21)))
        a = float(imu.t_s[k - 1]) + IMU_TRANSPORT_S - imu_ahead_s
        while j < len(fx) and (fx[j].arrival_t_s if np.isfinite(fx[j].arrival_t_s) else fx[j].t_s + 0.1) <= a:
            outs.append(nav.push_fix(fx[j]))
            j += 1
        outs.append(nav.push_imu(imu[i:k], a if np.isfinite(fx[0].arrival_t_s) else float("nan")))
        i = k
    outs += [nav.push_fix(f) for f in fx[j:]]
    outs.append(nav.finish())
    return merge(outs)


def _decisions(out):
    """(time, kind, accepted) of every GNSS update, and (time, text) of every dropped fix."""
    inn = [(round(i.t_s, 6), i.kind, bool(i.accepted)) for i in out.innovations if i.kind.startswith("gnss")]
    rej = [(round(e.t_s, 6), e.text) for e in out.events if e.kind == "fix_rejected"]
    return inn, rej


def _fused(out, t):
    return [i.accepted for i in out.innovations if i.kind == "gnss_pos" and abs(i.t_s - t) < 1e-6]


def _same_solution(a, b):
    assert len(a) == len(b) > 1000 and np.array_equal(a.t_s, b.t_s)
    # the same samples and measurements in other batches: the filter stops on sample ends and
    # splits samples at measurement times only, the same in both (seen: bit-identical). 1e-12
    # rad is 6 µm; a fix fused in one run and not in the other moves the track by cm, and the
    # horizon split inside samples at each push's end moved it by 2.4 mm here
    assert np.max(np.abs(a.lat_rad - b.lat_rad)) < 1e-12 and np.max(np.abs(a.lon_rad - b.lon_rad)) < 1e-12
    assert np.max(np.abs(a.v_ned_mps - b.v_ned_mps)) < 1e-7


def test_a_fix_later_than_the_hold_is_dropped_live_and_in_replay_alike(sim):
    cfg = PipelineConfig(IMU, FILT, None, hold_s=HOLD_S)
    imu = sim.imu
    t0 = float(np.floor(imu.t_s[0]))  # the fixes are on whole seconds from here
    # 10 s: levelling; 60 s and 75 s: navigating. 0.6 s and 0.7 s are beyond the 0.5 s hold,
    # 0.45 s within it (a fix the filter would pass if it ran hold_s behind the IMU alone only
    # when the IMU ran ahead of the arrivals: see the next test)
    fixes = _with_arrivals(sim.fixes, t0, {10.0: 0.7, 60.0: 0.6, 75.0: 0.45})
    live, rep = _live_style(cfg, imu, fixes), run(cfg, imu, fixes)
    for out in (live, rep):
        inn, rej = _decisions(out)
        texts = [t for _, t in rej]
        assert "pos of fix 0.600 s late (arrival − its time), above hold_s = 0.5 s: not fused" in texts
        assert "vel of fix 0.600 s late (arrival − its time), above hold_s = 0.5 s: not fused" in texts
        assert "pos of fix 0.700 s late (arrival − its time), above hold_s = 0.5 s: not fused" in texts
        assert len(rej) == 4  # those three parts and the levelling fix's velocity: nothing else
        assert _fused(out, t0 + 60.0) == []
        assert _fused(out, t0 + 75.0) == [True]
    assert _decisions(live) == _decisions(rep)
    _same_solution(live.solution, rep.solution)


def test_a_fix_within_the_hold_is_fused_when_the_imu_runs_ahead_of_its_arrival(sim):
    """The filter stays hold_s behind the newest arrival, not only behind the newest sample: a
    time base that puts samples 30 ms after their arrival would otherwise run the filter past a
    fix that came 0.49 s after its time (within the hold), and drop it where a replay fuses it."""
    cfg = PipelineConfig(IMU, FILT, None, hold_s=HOLD_S)
    imu = sim.imu
    t0 = float(np.floor(imu.t_s[0]))  # the fixes are on whole seconds from here
    fixes = _with_arrivals(sim.fixes, t0, {60.0: 0.49})
    live, rep = _live_style(cfg, imu, fixes, imu_ahead_s=0.03), run(cfg, imu, fixes)
    assert _fused(live, t0 + 60.0) == _fused(rep, t0 + 60.0) == [True]
    assert _decisions(live) == _decisions(rep)
    assert not _decisions(live)[1]
    _same_solution(live.solution, rep.solution)


def test_without_arrival_times_a_passed_fix_is_dropped_with_its_latency_bound(sim):
    """Imported and simulated logs carry no arrival: a fix pushed after the filter passed its
    time is dropped as before, and the text's number (newest sample − its time) is a latency
    above the hold it names."""
    cfg = PipelineConfig(IMU, FILT, None, hold_s=HOLD_S)
    imu = sim.imu
    t0 = float(np.floor(imu.t_s[0]))  # the fixes are on whole seconds from here
    late = _with_arrivals(sim.fixes, t0, {60.0: 0.8})
    # pushed at those arrivals (after the read that brought the sample at it), but the fixes do
    # not say when they came
    nav, outs, j = Navigator(cfg), [], 0
    fx = [dataclasses.replace(f, arrival_t_s=float("nan")) for f in late]
    for i in range(0, len(imu), 10):
        b = imu[i:i + 10]
        outs.append(nav.push_imu(b))
        while j < len(fx) and late[j].arrival_t_s <= b.t_s[-1]:
            outs.append(nav.push_fix(fx[j]))
            j += 1
    outs.append(nav.finish())
    rej = [e.text for e in merge(outs).events if e.kind == "fix_rejected" and abs(e.t_s - (t0 + 60.0)) < 1e-6]
    assert len(rej) == 2 and rej[0].startswith("pos of fix at least ")
    lat = float(rej[0].split("at least ")[1].split(" s")[0])
    # pushed after the read that brought samples up to 0.8-0.9 s past its time (10-sample reads)
    assert 0.8 - 1e-6 <= lat < 0.9, rej
    assert "above hold_s = 0.5 s: not fused" in rej[0]


# --- end to end: ins-emulate, ins-run, ins-replay ----------------------------------------------

#: test_live_e2e's drive (6 s at rest for the 4 s alignment of live_helpers.FAST_FILTER, moving
#: from there) with late epochs: one in three, by up to 0.9 s (seed 3, seen: epochs 2, 4, 6 and
#: 21 s in by 0.46, 0.74, 0.30 and 0.63 s; the first epoch comes 1 s late anyway, the decoder
#: closing it when the second begins)
E2E_EMU = ["--sim", "drive", "--sim-static-s", "6", "--duration", "60", "--imu-rate-hz", "100", "--seed", "3",
           "--wait-host", "60", "--fault-gnss-late-rate", "0.35", "--fault-gnss-late-max-ms", "900"]


def _rows(sol):
    return {round(float(t), 4): k for k, t in enumerate(sol.t_s)}


def test_live_session_and_its_replay_decide_alike(tmp_path):
    from ins.log import LogReader
    from live_helpers import Emu, env, finish, start_run

    emu = Emu(tmp_path, *E2E_EMU)
    try:
        rc, out, err = finish(start_run(tmp_path, emu, duration=24.0), timeout=150.0)
    finally:
        emu.stop()
    assert rc == 0, err
    rep_dir = tmp_path / "replay"
    res = subprocess.run([sys.executable, "-m", "ins.cli.replay", str(tmp_path / "run.mcap"), "--out", str(rep_dir)],
                         capture_output=True, text=True, env=env(), timeout=120)
    assert res.returncode == 0, res.stderr
    live, rep = LogReader(tmp_path / "run.mcap"), LogReader(rep_dir / "nav.mcap")
    fixes = live.fixes()
    assert all(np.isfinite(f.arrival_t_s) for f in fixes)  # every fix was handed on, with its arrival
    lat = np.array([f.arrival_t_s - f.t_s for f in fixes])
    # the fault made some epochs later than the hold and some late but within it (0.2-0.5 s)
    assert np.any(lat > HOLD_S + 0.05) and np.any((lat > 0.2) & (lat < HOLD_S - 0.02)), lat

    def decisions(r):
        inn = sorted((round(i.t_s, 6), i.kind, bool(i.accepted)) for i in r.innovations() if i.kind.startswith("gnss"))
        rej = sorted((round(e.t_s, 6), e.text) for e in r.events() if e.kind == "fix_rejected")
        return inn, rej

    (inn_l, rej_l), (inn_r, rej_r) = decisions(live), decisions(rep)
    assert rej_l == rej_r and inn_l == inn_r
    late_nav = [t for t, x in zip([f.t_s for f in fixes], lat) if x > HOLD_S + 1e-6]
    assert rej_l and all(any(abs(t - t_r) < 1e-6 for t_r, _ in rej_l) for t in late_nav)
    assert any(a for _, k, a in inn_l if k == "gnss_pos")
    # the solutions where both have a row (live /nav/state at 10 Hz, the replay's nav.mcap at 5 Hz)
    a, b = live.nav(), rep.nav()
    ra, rb = _rows(a), _rows(b)
    common = sorted(set(ra) & set(rb))
    assert len(common) > 30  # ≥ 6 s navigating at 5 Hz
    ia, ib = [ra[t] for t in common], [rb[t] for t in common]
    dn = (a.lat_rad[ia] - b.lat_rad[ib]) * 6.37e6
    de = (a.lon_rad[ia] - b.lon_rad[ib]) * 6.37e6 * np.cos(a.lat_rad[ia])
    # the same samples and the same fixes at the same epochs: only the batching differs (µm)
    d = np.hypot(dn, de)
    print(json.dumps({"rows": len(common), "max_m": float(d.max()), "late_s": sorted(float(x) for x in lat if x > 0.2),
                      "rejected": len(rej_l), "gnss_updates": len(inn_l)}))
    assert d.max() < 1e-3, d.max()
