"""Faults between the devices and ``ins-run``, two runs at once (~30 s, more under load: each
run is ended when its status lines show it got what the test needs):

- corruption on both streams (bit flips, cut frames, garbage) and over-range shocks: only the
  damaged frames are lost, counted and reported; saturated samples are flagged, not fused;
- the GNSS port and then the IMU port unplugged and plugged back: both reconnect, the gaps are
  events in the log, navigation goes on INS-only while the receiver is away (that run also
  streams to rerun with ``--viewer save``).
"""
from __future__ import annotations

import ast
import json
import re
import signal

import numpy as np
import pytest

from ins.log import LogReader
from ins.types import FLAG_ALARM, FLAG_GAP_BEFORE, FLAG_SATURATED
from live_helpers import Emu, LineTail, finish, start_run, wait_for

# the emulator outlives any ins-run here (it is stopped by the test); --wait-host: its script
# (and the fault schedule) starts when ins-run first talks to it, however long start-up takes
STATIC = ["--sim", "static", "--duration", "300", "--imu-rate-hz", "100", "--wait-host", "120"]
# how long a run may take to reach its condition on a loaded 2-core host (seen: 5 s stalls)
WAIT_S = 240.0


def _status(lines: list[str]) -> list[tuple[int, str]]:
    """(IMU samples, line) of each status line: "[  12.3 s] ... | imu 1234 lost 0 ..."."""
    out = []
    for ln in list(lines):
        m = re.search(r"\| imu (\d+) lost", ln)
        if ln.startswith("[") and m:
            out.append((int(m.group(1)), ln))
    return out


def _corrupt_done(lines) -> bool:
    # 1 600 samples in (16 s at 100/s): ~64 damaged frames at 4 %, and 12 s navigating
    st = _status(lines)
    return bool(st) and st[-1][0] >= 1600


class _UnplugDone:
    """Both ports were reopened by the emulator (its report, written every second) and ins-run
    then logged 400 more samples (4 s at 100/s) with both ports up: the replug is behind it."""

    def __init__(self, emu: Emu) -> None:
        self.emu = emu
        self.n_at_reopen: int | None = None

    def __call__(self, lines) -> bool:
        st = _status(lines)
        if not st:
            return False
        if self.n_at_reopen is None:
            try:
                rep = self.emu.report()
            except (OSError, ValueError):  # not written yet, or being written
                return False
            if rep["imu"]["reopens"] >= 1 and rep["gps"]["reopens"] >= 1:
                self.n_at_reopen = st[-1][0]
            return False
        return st[-1][0] >= self.n_at_reopen + 400 and "DOWN" not in st[-1][1]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Both runs at once; each is ended (SIGINT, as Ctrl-C) when its condition is met in its
    status lines, not after a fixed time: how far a run gets in N seconds depends on the load."""
    d1 = tmp_path_factory.mktemp("corrupt")
    d2 = tmp_path_factory.mktemp("unplug")
    emu1 = Emu(d1, *STATIC, "--seed", "5", "--fault-bitflip-rate", "0.02", "--fault-cut-rate", "0.02",
               "--fault-garbage-rate", "0.02", "--fault-saturate-rate", "0.005")
    emu2 = Emu(d2, *STATIC, "--seed", "6", "--fault-reopen-at", "7:gps", "--fault-reopen-at", "11:imu",
               "--fault-reopen-gap", "2")
    # heading given: a static run navigates after its 4 s levelling
    run1 = start_run(d1, emu1, "--heading-deg", "30", duration=None)
    run2 = start_run(d2, emu2, "--heading-deg", "30", "--viewer", "save", str(d2 / "live.rrd"), duration=None)
    tails = {"corrupt": LineTail(run1), "unplug": LineTail(run2)}
    done = {"corrupt": _corrupt_done, "unplug": _UnplugDone(emu2)}
    ok = {}
    for k, run in (("corrupt", run1), ("unplug", run2)):
        ok[k] = wait_for(lambda: done[k](tails[k].lines) or run.poll() is not None, timeout=WAIT_S)
        if run.poll() is None:
            run.send_signal(signal.SIGINT)
    res = {}
    for k, (d, run, emu) in {"corrupt": (d1, run1, emu1), "unplug": (d2, run2, emu2)}.items():
        rc, out, err = finish(run, tail=tails[k])
        assert ok[k], (k, out[-3000:], err[-3000:])  # the condition was met before the SIGINT
        rep = emu.stop()
        res[k] = dict(d=d, rc=rc, out=out, err=err, rep=rep, stats=json.loads((d / "run.json").read_text()),
                      log=LogReader(d / "run.mcap"))
    return res


def test_corruption_loses_only_damaged_frames(runs):
    r = runs["corrupt"]
    assert r["rc"] == 0, r["err"]
    log, rep, st = r["log"], r["rep"], r["stats"]
    imu = log.imu()
    ses = rep["imu"]["sessions"]
    assert len(ses) == 1
    damaged = ses[0]["damaged"]
    assert damaged >= 20  # 4 % of ~1600 frames: the faults did happen
    # exactly the intact frames are in the log, no more, no fewer
    assert len(imu) == ses[0]["sent"] - damaged
    assert log.count("/imu/raw") == len(imu)
    # each damaged frame is one sequence gap the decoder counted (a damaged last frame has no
    # successor to reveal it)
    assert damaged - 1 <= st["imu_lost"] <= damaged
    assert st["imu_crc_errors"] > 0
    # the holes in the logged sequence are exactly the damaged frames, and each hole is flagged
    holes = np.diff(imu.seq) % 65536 - 1
    assert damaged - 1 <= holes.sum() <= damaged
    assert np.count_nonzero(imu.flags & FLAG_GAP_BEFORE) == np.count_nonzero(holes)
    # garbage bursts cost no frame: they were sent, and the count above already holds
    assert rep["imu"]["garbage_bursts"] > 0


def test_corrupt_gnss_loses_only_damaged_messages(runs):
    r = runs["corrupt"]
    log, rep = r["log"], r["rep"]
    raw_t = np.array([t for t, _h, _b in log.raw("/gnss/ubx")])
    assert len(raw_t) > 40
    # the emulator's epochs whose messages went out while ins-run listened: those from the first
    # to the last logged fix, by the receiver's own epoch times (as tests/test_live_e2e.py counts
    # them). A window on the messages' arrival times missed an epoch read > 0.5 s after its time
    # at start-up on a loaded host (86 logged against 81 counted).
    fixes = log.fixes()
    t_lo, t_hi = fixes[0].t_s - 1e-3, fixes[-1].t_s + 1e-3
    ep = [(t, n, d) for t, n, d in rep["gps_epochs"] if t_lo <= t <= t_hi]
    expected = sum(n - d for t, n, d in ep)
    assert sum(d for _t, _n, d in ep) >= 1  # some UBX message was damaged
    assert len(raw_t) == expected
    # each damaged message is one rejection the framer counts (a bad checksum, a cut frame given
    # up, an impossible header), except when the damage hit its two sync bytes (a flip there, or
    # a cut to one byte: it is then skipped as garbage, uncounted). Of the messages damaged while
    # ins-run listened, that is 2 bytes of 24-60 per flip and 1 cut length in 23-59: under 10 %;
    # the bound allows 25 % (and 2 messages) so a seeded run on another schedule still passes.
    # The framer also saw the start-up and the last epochs (outside ep): at most all damaged.
    fr = ast.literal_eval(log.metadata["live_summary"]["ubx_framer"])
    rejected = fr["checksum_errors"] + fr["cut_frames"] + fr["bad_headers"] + fr["oversize"]
    d_listen = sum(d for _t, _n, d in ep)
    assert d_listen - max(2, 0.25 * d_listen) <= rejected <= rep["gps"]["frames_damaged"]
    assert r["stats"]["ubx_checksum_errors"] == fr["checksum_errors"]
    # an epoch with one damaged message still yields its fix from the others
    assert len(log.fixes()) >= len(ep) - 1


def test_saturated_samples_flagged_not_fused(runs):
    r = runs["corrupt"]
    log, rep = r["log"], r["rep"]
    imu = log.imu()
    sat = np.count_nonzero((imu.flags & FLAG_SATURATED) != 0)
    assert sat == rep["imu"]["saturated"] > 0
    # EA was set on every word of those frames, and DIAG_STAT said over-range
    assert np.all(imu.flags[(imu.flags & FLAG_SATURATED) != 0] & FLAG_ALARM)
    assert r["stats"]["imu_flagged"] == sat
    # not fused: a −4 g knock integrated for 10 ms would kick the velocity by 0.4 m/s; left
    # out, the static solution stays within the ZUPT's few cm/s
    sol = log.nav()
    assert sol is not None and len(sol) > 50
    assert np.max(np.linalg.norm(sol.v_ned_mps, axis=1)) < 0.1
    ev = [e for e in log.events() if e.kind == "imu_bad"]
    assert ev and "not fused" in ev[0].text


def test_unplugged_ports_reconnect_and_navigation_continues(runs):
    r = runs["unplug"]
    assert r["rc"] == 0, r["err"]
    log, st = r["log"], r["stats"]
    assert st["gps_reconnects"] == 1 and st["imu_reconnects"] == 1
    ev = log.events()
    lost = [e for e in ev if e.kind == "port_lost"]
    back = [e for e in ev if e.kind == "reconnect"]
    assert {e.text.split()[0] for e in lost} == {"gps", "imu"}
    assert {e.text.split()[0] for e in back} == {"gps", "imu"}
    fixes = log.fixes()
    t_fix = np.array([f.t_s for f in fixes])
    gap = np.diff(t_fix)
    assert gap.max() >= 2.0  # the receiver was away ≥ 2 s ...
    i = int(np.argmax(gap))
    sol = log.nav()
    inside = (sol.t_s > t_fix[i] + 0.2) & (sol.t_s < t_fix[i + 1] - 0.2)
    # ... and the navigator kept going on the IMU alone (10 Hz output through the gap)
    assert np.count_nonzero(inside) >= 10 * (gap.max() - 1.5)
    # fixes again after the reconnect, and IMU samples after the bridge came back
    assert len(t_fix) > i + 2
    imu = log.imu()
    assert np.any(np.diff(imu.seq) < 0)  # the bridge restarted its sequence (power cycled)
    # the restart is a gap, not 65 000 lost samples: the frames the replugged bridge sent before
    # the host's START (read it or not) exactly, those in flight at the unplug ±1 (an estimate:
    # tests/test_live_unplug.py); nothing else was lost
    unp = r["rep"]["imu"]["unplugs"]
    assert len(unp) == 1
    assert st["imu_lost_replug_unread"] + st["imu_lost_replug_discarded"] == unp[0]["before_start"]
    assert abs(st["imu_lost_unplug_in_flight_estimated"] - unp[0]["in_flight"]) <= 1
    assert st["imu_lost_sequence_gaps"] == 0
    t_imu_back = [e.t_s for e in back if e.text.startswith("imu")][0]
    assert np.count_nonzero(imu.t_s > t_imu_back) > 200  # ≥ 2 s of samples after the replug
    assert np.all(np.diff(imu.t_s) > 0)  # one monotonic GPS time line across the restart


def test_viewer_stream_saved_alongside(runs):
    # the same run streamed to rerun (--viewer save): the recording exists and holds the track
    rrd = runs["unplug"]["d"] / "live.rrd"
    assert rrd.exists() and rrd.stat().st_size > 20_000
