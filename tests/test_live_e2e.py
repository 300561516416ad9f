"""End to end: ``ins-emulate --sim drive`` on two ptys, ``ins-run`` on them for 20 s.

Issue 5 acceptance: the log holds every sample the emulator sent (counted), the solution follows
the emulated trajectory within its σ, and a run killed with SIGKILL leaves a log that
``ins-log recover`` reads with at most 0.5 s lost. Both runs go at once (about 25 s of wall time).
"""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ins.log import LogReader
from ins.timebase import HostClock
from live_helpers import Emu, LineTail, env, finish, start_run, wait_for

# --wait-host: the script starts when ins-run first talks to the devices (its start-up takes
# seconds on a loaded machine), so the drive's 6 s at rest are there for the alignment
DRIVE = ["--sim", "drive", "--sim-static-s", "6", "--duration", "60", "--imu-rate-hz", "100", "--seed", "3",
         "--wait-host", "60"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d1 = tmp_path_factory.mktemp("e2e")
    d2 = tmp_path_factory.mktemp("kill")
    emu1 = Emu(d1, *DRIVE)
    emu2 = Emu(d2, "--sim", "static", "--duration", "60", "--imu-rate-hz", "100", "--seed", "4", "--wait-host", "60")
    run1 = start_run(d1, emu1, duration=20.0)
    run2 = start_run(d2, emu2, duration=None, name="killed")
    tail2 = LineTail(run2)
    # kill ins-run once it has logged on GPS time for a while (status line 8 s in, time base locked)
    ok = wait_for(lambda: any(ln.startswith("[") and "tb ±" in ln and float(ln[1:7]) >= 8.0
                              for ln in list(tail2.lines)), timeout=150.0)
    t_kill_gps = HostClock().now()
    run2.send_signal(signal.SIGKILL)
    rc2, _out2, err2 = finish(run2, tail=tail2)
    assert ok, (tail2.text(), err2)
    # the same devices, a new ins-run (the killed one left the bridge streaming), ended by Ctrl-C
    run3 = start_run(d2, emu2, duration=None, name="sigint")
    tail3 = LineTail(run3)
    ok3 = wait_for(lambda: any(ln.startswith("[") and float(ln[1:7]) >= 4.0 for ln in list(tail3.lines)), 150.0)
    run3.send_signal(signal.SIGINT)
    rc3, out3, err3 = finish(run3, tail=tail3)
    assert ok3, (tail3.text(), err3)
    rc1, out1, err1 = finish(run1)
    time.sleep(0.5)
    rep1 = emu1.stop()
    rep2 = emu2.stop()
    rec = subprocess.run([sys.executable, "-m", "ins.cli.log", "recover", str(d2 / "killed.mcap"),
                          str(d2 / "fixed.mcap")], capture_output=True, text=True, env=env())
    return dict(d1=d1, d2=d2, rc1=rc1, out1=out1, err1=err1, rep1=rep1, rep2=rep2, rc2=rc2,
                t_kill_gps=t_kill_gps, rec=rec, rc3=rc3, err3=err3, out3=out3, stats1=json.loads((d1 / "run.json").read_text()))


def test_run_exits_cleanly_with_status_lines(runs):
    assert runs["rc1"] == 0, runs["err1"]
    lines = [ln for ln in runs["out1"].splitlines() if ln.startswith("[")]
    # one status line a second over 20 s; a loaded test machine can stall the process for
    # seconds (seen: 5 s with load 7 on 2 cores), so some seconds may print none
    assert 12 <= len(lines) <= 22, runs["out1"]
    assert any("fix 3D" in ln for ln in lines)
    assert "lost 0" in lines[-1]
    assert "m/s hdg" in lines[-1], lines[-1]  # navigating by the end (moving from 6 s, heading from COG)


def test_log_holds_every_sample_sent(runs):
    r = LogReader(runs["d1"] / "run.mcap")
    assert r.complete and not r.warning
    imu = r.imu()
    ses = runs["rep1"]["imu"]["sessions"]
    assert len(ses) == 1, ses  # one START (ins-run's configure), STOP at its end
    sent = ses[0]["sent"] - ses[0]["damaged"]
    # exact: every frame the bridge sent between ins-run's START and STOP is in /imu and /imu/raw
    assert len(imu) == sent > 1900
    assert r.count("/imu/raw") == sent
    seq = imu.seq
    assert seq[0] == ses[0]["first_seq"]
    assert np.all(np.diff(seq) % 65536 == 1)  # contiguous: nothing lost in between
    assert runs["stats1"]["imu_lost"] == 0
    # a sample's first state comes out hold_s (0.5 s) after the sample arrived, once the later
    # samples that close the hold are in: never much earlier (0.45 s: a sample whose read was
    # stamped late by a stall), and under 1 s on a loaded 2-core host
    s1 = runs["stats1"]
    assert s1["state_latency_n"] > 50
    assert 450.0 <= s1["state_latency_p50_ms"] < 1000.0
    assert s1["latency_p50_ms"] < s1["state_latency_p50_ms"] - 400.0  # push returned long before
    # GNSS: every NAV message of every epoch up to the last one logged
    fixes = r.fixes()
    t_last = max(f.t_s for f in fixes)
    n_sent = sum(n - dmg for t, n, dmg in runs["rep1"]["gps_epochs"] if t <= t_last + 1e-3 and t >= fixes[0].t_s - 1e-3)
    assert r.count("/gnss/ubx") >= n_sent  # ≥: NAV frames that came in while configuring are kept too
    assert 18 <= len(fixes) <= 21  # 1 Hz for 20 s
    assert all(f.usable for f in fixes)


def test_real_time_state_is_logged_and_ahead_of_the_delayed_one(runs):
    """/nav/state_rt: the output predictor's state at each sample as it arrived (ins/predictor.py),
    at /nav/state's rows; the delayed state there came 0.5 s later, with the updates of that
    half second, so the two differ by those corrections only."""
    from ins.predictor import TOPIC

    r = LogReader(runs["d1"] / "run.mcap")
    rt, nav = r._solution(TOPIC), r.nav()
    assert rt is not None and len(rt) > 50
    common = np.intersect1d(rt.t_s, nav.t_s)
    assert len(common) > 0.9 * len(rt)  # the same 10 Hz rows (first sample of each 0.1 s bin)
    a, b = np.isin(rt.t_s, common), np.isin(nav.t_s, common)
    dn = (rt.lat_rad[a] - nav.lat_rad[b]) * 6.37e6
    de = (rt.lon_rad[a] - nav.lon_rad[b]) * 6.37e6 * np.cos(nav.lat_rad[b])
    # rows with no update in the 0.5 s after them agree to µm (seen: 1e-8-3e-6 m); the GNSS
    # updates (1 Hz, 1.5 m hAcc) of the first seconds after the heading is initialised from the
    # course move the delayed state by decimetres (seen: 0.44 m), never metres
    d = np.hypot(dn, de)
    assert np.any(d < 1e-4) and np.median(d) < 1.0 and np.max(d) < 3.0, d
    assert np.median(np.abs(rt.v_ned_mps[a] - nav.v_ned_mps[b])) < 0.3
    s1 = runs["stats1"]
    # the real-time state exists ms after a read (the bench measures p99 on a quiet host; a
    # loaded test host stalls processes by tens of ms), the delayed one 0.5 s after
    assert s1["rt_latency_n"] > 500
    assert s1["rt_latency_p50_ms"] < 50.0 and s1["rt_latency_p50_ms"] < s1["state_latency_p50_ms"] - 400.0


def test_imu_times_on_the_emulated_gps_time(runs):
    """The time base: /imu t_s against the emulator's own schedule (GPS time of each sequence)."""
    r = LogReader(runs["d1"] / "run.mcap")
    imu = r.imu()
    ses = runs["rep1"]["imu"]["sessions"][0]
    t_true = ses["t0_gps_s"] + (imu.seq - ses["first_seq"]) / ses["rate_hz"]
    err = imu.t_s - t_true
    # On a loaded 2-core test machine both processes are scheduled late by ms to seconds: the
    # envelope of 1 Hz fixes then sits ms off (tests/test_timebase.py shows < 1 ms for a quiet
    # path). 25 ms is 0.4 m at the 16 m/s of this drive, under the fix's 1.5 m σ; a wrong sign,
    # a missed transport delay or a second's offset would fail by far.
    assert np.median(np.abs(err[len(err) // 2:])) < 25e-3, np.median(np.abs(err))
    assert np.max(np.abs(err[imu.t_s > imu.t_s[0] + 3.0])) < 100e-3, np.max(np.abs(err))


def test_solution_follows_trajectory_within_sigma(runs):
    r = LogReader(runs["d1"] / "run.mcap")
    sol = r.nav()
    assert sol is not None and len(sol) > 50
    tr = np.load(runs["d1"] / "truth.npz")
    # truth was written before the run; navigation epochs after the heading fix
    m = (sol.t_s > sol.t_s[0] + 1.0) & (sol.t_s < tr["t_s"][-1])
    t = sol.t_s[m]
    lat = np.interp(t, tr["t_s"], tr["lat_rad"])
    lon = np.interp(t, tr["t_s"], tr["lon_rad"])
    from ins.earth import radii

    R_N, R_E = radii(lat)
    dn = (sol.lat_rad[m] - lat) * (R_N + tr["h_m"][0])
    de = (sol.lon_rad[m] - lon) * (R_E + tr["h_m"][0]) * np.cos(lat)
    sig_n, sig_e = sol.sigma[m, 0], sol.sigma[m, 1]
    speed = np.hypot(*[np.interp(t, tr["t_s"], tr["v_ned_mps"][:, k]) for k in range(2)])
    assert speed.max() > 5.0  # the drive did move during the run
    # within 3σ at ≥ 95 % of the epochs (a Gaussian error would be 99.7 %; the first seconds after
    # the heading initialisation are the margin), and never absurdly far
    z = np.maximum(np.abs(dn) / sig_n, np.abs(de) / sig_e)
    assert np.mean(z < 3.0) > 0.95, (np.percentile(z, [50, 95, 100]), np.hypot(dn, de).max())
    assert np.hypot(dn, de).max() < 5.0  # metres: 1 Hz fixes of 1.5 m hAcc


def test_sigkill_recovers_all_but_half_a_second(runs):
    assert runs["rc2"] == -signal.SIGKILL
    assert runs["rec"].returncode == 0, runs["rec"].stderr
    r = LogReader(runs["d2"] / "fixed.mcap")
    # The raw bridge frames are the log's source of truth: the reader thread writes each one as
    # it arrives, so they carry the crash-safety guarantee (flush every 0.5 s, plus ms of
    # queueing). Decoded /imu is written by the main loop, which on a loaded machine can run
    # seconds behind the port; what it had not written yet is re-decodable from /imu/raw.
    raw = list(r.raw("/imu/raw"))
    assert len(raw) > 500  # killed about 8 s into the run, 100 samples/s
    lost_s = runs["t_kill_gps"] - raw[-1][0]
    assert lost_s <= 0.55, lost_s
    imu = r.imu()
    assert len(imu) > 0
    assert np.all(np.diff(imu.seq) % 65536 == 1)  # what is there is contiguous
    assert len(raw) >= len(imu)
    # every decoded sample is one of the raw frames (same sequence counters, same order)
    raw_seq = np.array([int.from_bytes(b[4:6], "little") for _, _, b in raw])
    assert np.array_equal(imu.seq % 65536, raw_seq[np.searchsorted(raw_seq, imu.seq[0] % 65536):][:len(imu)])


def test_replay_of_the_live_log_gives_the_live_solution(runs):
    """One code path: the navigator run over the recorded log (as ins-replay does) reproduces
    what ins-run computed live, to the difference batching makes."""
    from ins.pipeline import PipelineConfig, run

    r = LogReader(runs["d1"] / "run.mcap")
    p = r.profiles
    out = run(PipelineConfig(p["imu"], p["filter"], p["mounting"], p["gnss"], output_rate_hz=10.0),
              r.imu(), r.fixes())
    live, rep = r.nav(), out.solution
    t = np.intersect1d(np.round(live.t_s, 3), np.round(rep.t_s, 3))
    assert len(t) > 50
    ia = np.isin(np.round(live.t_s, 3), t)
    ib = np.isin(np.round(rep.t_s, 3), t)
    dn = (live.lat_rad[ia] - rep.lat_rad[ib]) * 6.37e6
    de = (live.lon_rad[ia] - rep.lon_rad[ib]) * 6.37e6 * np.cos(live.lat_rad[ia])
    # live pushes arrive in other batch sizes than a replay's; the same samples and fixes must
    # still give the same track to well under the fixes' 1.5 m
    assert np.max(np.hypot(dn, de)) < 0.5
    assert np.max(np.abs(live.v_ned_mps[ia] - rep.v_ned_mps[ib])) < 0.2


def test_ctrl_c_ends_cleanly_with_the_log_finished(runs):
    assert runs["rc3"] == 0, runs["err3"]
    assert "log finished" in runs["out3"]
    r = LogReader(runs["d2"] / "sigint.mcap")
    assert r.complete and not r.warning
    assert "live_summary" in r.metadata
    imu = r.imu()
    assert len(imu) > 200 and np.all(np.diff(imu.seq) % 65536 == 1)
