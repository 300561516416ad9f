"""IMU unplugs during a simulated drive, live (~75 s: one emulator session of 57.5 s):

- every IMU frame the emulator sent to the host is either in the log or in the host's lost
  count, cause by cause (a sequence restarting at a replug is a gap, not a reset);
- the end-of-run line and the ``--stats`` JSON say the lost count per cause;
- the solution stays within 3σ of the emulator's truth through each unplug and 20 s after.

The script (``--sim drive --seed 3 --sim-static-s 10``, built for 68.5 s): at rest to 11.8 s,
accelerates to 9 m/s, brakes from 25.8 s (1.3–2.3 m/s² over 27–30 s) to rest at 31.8 s, then
rests, heading constant. Unplugs of 3 s: both ports at 7 s (at rest), the IMU at 27 s (braking),
the IMU at 34 s (at rest). The windows "unplug to 20 s after the replug" overlap (a 60 s session cannot hold
three 23 s windows apart); each is judged on its own epochs.
"""
from __future__ import annotations

import json
import math
import re
import signal

import numpy as np
import pytest

from ins.log import LogReader
from ins.states import POS
from live_helpers import Emu, LineTail, finish, start_run, wait_for

SEED, STATIC_S, GAP_S = 3, 10.0, 3.0
UNPLUGS = [(7.0, "both", "at rest, both ports"), (27.0, "imu", "braking"), (34.0, "imu", "at rest")]
AFTER_S = 20.0  # the window: from the unplug to this long after the replug
END_S = 57.5  # emulator time at which ins-run is stopped (past the last window's end)
WAIT_S = 240.0  # start-up (numba cache load) and a 57.5 s session on a loaded 2-core host
EARTH_R_M = 6.371e6  # horizontal error from Δlat, Δlon: a sphere is enough for metres (<0.5 %)


def _yaw0_deg() -> float:
    """The drive's initial heading, from the same seeded trajectory the emulator plays (its truth
    file is written only when the script starts, after ins-run has been started)."""
    from ins.sim.trajectory import Trajectory

    # ins-emulate builds the script for --duration + 1 s (ins/cli/emulate.py)
    traj = Trajectory.drive(END_S + 10.0 + 1.0, SEED, static_s=STATIC_S)
    return math.degrees(float(traj.truth(np.array([traj.t0_s])).rpy_rad[0, 2]))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("unplug")
    reopen = [x for t, w, _ in UNPLUGS for x in ("--fault-reopen-at", f"{t:g}:{w}" if w != "both" else f"{t:g}")]
    # the script outlasts END_S (ins-run is stopped first, so every frame sent was for it);
    # --wait-host: the script (and the unplugs) start when ins-run first talks to the devices
    emu = Emu(d, "--sim", "drive", "--seed", str(SEED), "--sim-static-s", str(STATIC_S), "--duration",
              str(END_S + 10.0), "--imu-rate-hz", "100", "--wait-host", "120", "--fault-reopen-gap", str(GAP_S),
              *reopen)
    # the heading given (2° 1σ): the filter navigates at rest from its 4 s levelling, so the first
    # unplug, before the car moves, is navigated through
    proc = start_run(d, emu, f"--heading={_yaw0_deg():.2f},2", duration=None)  # "=": it may be negative
    tail = LineTail(proc)

    def at_end() -> bool:
        try:
            return emu.report()["duration_s"] >= END_S
        except (OSError, ValueError):  # not written yet, or being written
            return False

    ok = wait_for(lambda: at_end() or proc.poll() is not None, timeout=WAIT_S)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)  # ins-run sends STOP and drains: the emulator sends no more
    rc, out, err = finish(proc, tail=tail)
    rep = emu.stop()
    assert ok and rc == 0, (out[-3000:], err[-3000:])
    return dict(d=d, out=out, rep=rep, stats=json.loads((d / "run.json").read_text()),
                log=LogReader(d / "run.mcap"), truth=np.load(d / "truth.npz"))


def test_every_frame_sent_is_logged_or_counted_lost(run):
    rep, st, imu = run["rep"]["imu"], run["stats"], run["log"].imu()
    ses, unp = rep["sessions"], rep["unplugs"]
    assert len(unp) == 3 and len(ses) == 4  # three unplugs of the IMU; a START after each replug
    assert st["imu_reconnects"] == 3
    # the log holds exactly what reached the host: no frame was damaged, so every frame sent in
    # the host's sessions except those lost in flight at an unplug
    assert len(imu) == st["imu_samples"] == sum(s["sent"] - s["damaged"] - s["in_flight"] for s in ses)
    # the replugged bridge's frames before the host's START: exact (its sequence starts at 0)
    before = sum(u["before_start"] for u in unp)
    assert before >= 1  # the host's open came after the bridge's first frames at least once
    assert st["imu_lost_replug_unread"] + st["imu_lost_replug_discarded"] == before
    # in flight at the unplug: the host knows the time from its last frame to the port
    # vanishing, not whether a sample taken within its detection delay of the pull was sent:
    # ±1 per unplug
    in_flight = sum(u["in_flight"] for u in unp)
    assert abs(st["imu_lost_unplug_in_flight_estimated"] - in_flight) <= len(unp)
    assert st["imu_lost_sequence_gaps"] == 0  # no corruption: no gap within a session
    sent = sum(s["sent"] for s in ses) + before
    assert abs(len(imu) + st["imu_lost"] - sent) <= len(unp), (len(imu), st, rep["unplugs"])
    assert st["imu_lost"] == sum(v for k, v in st.items() if k.startswith("imu_lost_"))
    print(f"\nIMU frames: sent {sent} (before START after replugs {before}, in flight {in_flight}); "
          f"logged {len(imu)}; host lost {st['imu_lost']} "
          f"({ {k: v for k, v in st.items() if k.startswith('imu_lost_')} })")


def test_first_sample_after_a_replug_spans_the_gap(run):
    # the navigator integrates each sample over its dt_s: the first one after a replug must span
    # the unplug (from the last sample delivered, not from the frames dropped while
    # reconfiguring), and device time must run on across the bridge's restart
    imu = run["log"].imu()
    back = np.nonzero(np.diff(imu.t_s) > 1.0)[0] + 1
    assert len(back) == len(UNPLUGS)
    span = imu.t_s[back] - imu.t_s[back - 1]
    assert np.all(np.abs(span - GAP_S) < 0.2), span  # 3 s, and the time to reopen and configure
    # the restart is bridged by host receive times: good to their jitter (a loaded host's
    # reads, a few ms), far below the 3 s a hidden gap would lose
    assert np.all(np.abs(imu.dt_s[back] - span) < 0.05), (imu.dt_s[back], span)
    assert np.all(np.abs(np.diff(imu.device_time_s)[back - 1] - span) < 0.05)


def test_end_of_run_says_the_lost_count_per_cause(run):
    st, out = run["stats"], run["out"]
    m = re.search(r"IMU samples \((\d+) lost(: [^;]*)?;", out)
    assert m and int(m.group(1)) == st["imu_lost"], out[-2000:]
    if st["imu_lost_replug_unread"]:
        assert f"{st['imu_lost_replug_unread']} sent before the replugged port was read" in m.group(2)
    summ = run["log"].metadata["live_summary"]
    assert int(summ["imu_lost"]) == st["imu_lost"]
    assert int(summ["imu_lost_replug_unread"]) == st["imu_lost_replug_unread"]


def _horizontal(run):
    """(t GPS s, horizontal error m, horizontal 1σ m) of the /nav/state rows against the truth."""
    sol, tr = run["log"].nav(), run["truth"]
    lat = np.interp(sol.t_s, tr["t_s"], tr["lat_rad"])
    lon = np.interp(sol.t_s, tr["t_s"], tr["lon_rad"])
    e_n = (sol.lat_rad - lat) * EARTH_R_M
    e_e = (sol.lon_rad - lon) * EARTH_R_M * np.cos(lat)
    sig = np.linalg.norm(sol.sigma[:, POS][:, 0:2], axis=1)
    return sol.t_s, np.hypot(e_n, e_e), sig


def test_solution_within_3_sigma_through_each_unplug(run):
    t, err, sig = _horizontal(run)
    t0 = run["rep"]["t_start_gps_s"]  # GPS time of script time 0
    rows, bad = [], []
    for t_u, _w, what in UNPLUGS:
        win = (t >= t0 + t_u) & (t <= t0 + t_u + GAP_S + AFTER_S)
        # 10 Hz rows, none while the IMU is away (rows are at its samples; the first window
        # holds the second unplug): ≥ 14 s of them
        assert np.count_nonzero(win) >= 10 * (AFTER_S - GAP_S) - 30, what
        r = err[win] / sig[win]
        k = int(np.argmax(r))
        rows.append(f"{what:20s} at {t_u:4.1f} s: worst err/σ {r[k]:.2f} (err {err[win][k]:.2f} m, "
                    f"σ {sig[win][k]:.2f} m at +{t[win][k] - t0 - t_u:.1f} s); max err {err[win].max():.2f} m")
        if r[k] > 3.0:
            bad.append(what)
    print("\n" + "\n".join(rows))
    # 3σ at every epoch: a consistent filter exceeds it at 0.3 % of epochs per axis; the
    # horizontal norm against the norm of the two σ is looser still
    assert not bad, "\n".join(rows)
