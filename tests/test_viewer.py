"""rerun viewer sink, checked headless: write .rrd files and read them back with
rerun.chunk.RrdReader (entity paths, row counts, stored values) and `rerun rrd verify`."""
import datetime as dt
import math
import os
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from ins import viewer_blueprint as vb
from ins.errors import InputError, InsError
from ins.rotation import dcm_to_quat, euler_to_dcm
from ins.types import Event, GnssFix, Innovation, SolutionBatch
from gnss.gpstime import gps_s_to_utc_datetime
from ins.viewer import (RerunSink, TRACK_DT_S, blueprint, chi2_gate, rpy_to_quat_xyzw, split_by_windows,
                        write_rrd)
from ins.viewer_math import event_time_labels, lever_arm_ned

rrc = pytest.importorskip("rerun.chunk")

RATE_HZ = 50.0
N = 3000  # 60 s at 50 Hz
T0 = 1_400_000_000.0  # GPS s (2024)
LAT0, LON0, H0 = math.radians(39.9), math.radians(-105.1), 1600.0
RADIUS_M, SPEED_MPS = 100.0, 10.0


def circle_drive():
    """A 100 m-radius circle at 10 m/s: solution at 50 Hz, 1 Hz fixes on it, one gnss_pos
    innovation per fix (fix 7 rejected), a gnss_vel innovation every other fix, three events."""
    t = T0 + np.arange(N) / RATE_HZ
    ang = SPEED_MPS / RADIUS_M * (t - T0)
    n, e = RADIUS_M * np.sin(ang), RADIUS_M * (1.0 - np.cos(ang))
    r_n, r_e = 6378137.0, 6378137.0 * math.cos(LAT0)  # small-area flat Earth is fine for a plot
    lat, lon, h = LAT0 + n / r_n, LON0 + e / r_e, np.full(N, H0)
    v = np.stack([SPEED_MPS * np.cos(ang), SPEED_MPS * np.sin(ang), np.zeros(N)], -1)
    rpy = np.stack([np.full(N, 0.02), np.full(N, -0.01), (ang + math.pi) % (2 * math.pi) - math.pi], -1)
    sigma = np.tile(np.r_[[0.3] * 3, [0.05] * 3, [0.002] * 3, [0.01] * 3, [1e-4] * 3], (N, 1))
    sol = SolutionBatch(t, lat, lon, h, v, rpy, np.full((N, 3), 9.80665e-3), np.full((N, 3), math.radians(10) / 3600), sigma)
    idx = np.arange(0, N, int(RATE_HZ))
    fixes = [GnssFix(t_s=t[i], lat_rad=lat[i], lon_rad=lon[i], h_m=h[i], h_acc_m=0.02, v_acc_m=0.03, source="sim")
             for i in idx]
    fixes.append(GnssFix(t_s=t[25], lat_rad=lat[25], lon_rad=lon[25], h_m=H0, fix_type=2, valid=False))  # a 2D fix
    rng = np.random.default_rng(6)
    inn = [Innovation(t_s=t[i], kind="gnss_pos", z=rng.normal(0, 0.02, 3), S_diag=np.full(3, 4e-4),
                      nis=float(rng.chisquare(3)), accepted=True) for i in idx]
    inn[7].accepted, inn[7].nis = False, 55.0
    inn += [Innovation(t_s=t[i], kind="gnss_vel", z=rng.normal(0, 0.02, 3), S_diag=np.full(3, 4e-4),
                       nis=float(rng.chisquare(3)), accepted=True) for i in idx[::2]]
    ev = [Event(t[0], "aligned", "aligned: yaw 180.0°, σ 0.4°"),
          Event(t[int(7 * RATE_HZ)], "fix_rejected", "fix rejected: NIS 55.0 > 21.1", "warning"),
          Event(t[2000], "reconnect", "IMU port reopened", "error")]
    return sol, fixes, inn, ev


OUTAGE = (T0 + 20.0, T0 + 35.0)  # 15 s withheld


def read_rrd(path):
    """{entity: (rows of temporal chunks, rows of static chunks)} and the chunks themselves."""
    rows, static, chunks = Counter(), Counter(), {}
    for ch in rrc.RrdReader(str(path)).stream():
        (static if ch.is_static else rows)[ch.entity_path] += ch.num_rows
        chunks.setdefault((ch.entity_path, ch.is_static), []).append(ch)
    return rows, static, chunks


def static_instances(chunks, entity, name_suffix):
    """The instances of a static component (the last value sent wins, as in the viewer)."""
    return column(chunks, entity, True, name_suffix)[-1]


def column(chunks, entity, static, name_suffix):
    """One component column: a list with one entry per row, each the list of that row's instances."""
    out = []
    for ch in chunks[(entity, static)]:
        rb = ch.to_record_batch()
        names = [n for n in rb.schema.names if n.endswith(name_suffix)]
        if names:
            out.extend(rb.column(names[0]).to_pylist())
    return out


@pytest.fixture(scope="module")
def bulk(tmp_path_factory):
    sol, fixes, inn, ev = circle_drive()
    path = tmp_path_factory.mktemp("rrd") / "drive.rrd"
    assert write_rrd(path, sol, fixes, inn, ev, outages=[OUTAGE], truth=sol) == path
    return path, read_rrd(path), (sol, fixes, inn, ev)


def test_rrd_has_every_entity_with_one_row_per_epoch(bulk):
    _, (rows, static, _), (sol, fixes, inn, ev) = bulk
    n_pos = sum(1 for i in inn if i.kind == "gnss_pos")
    # One row per solution epoch on every per-epoch entity: nothing dropped, nothing duplicated.
    for ent in (vb.ATTITUDE + "/nav", vb.VELOCITY + "/nav", vb.BIAS_ACCEL, vb.BIAS_GYRO, vb.SIGMA_POS,
                vb.SIGMA_VEL, vb.SIGMA_ATT, vb.WORLD_BODY, vb.MAP_POSITION, vb.ATTITUDE + "/truth",
                vb.YAW + "/nav", vb.YAW + "/truth",
                vb.ERROR + "/horizontal_m", vb.ERROR + "/horizontal_3sigma_m"):
        assert rows["/" + ent] == N, ent
    assert rows["/plots/innovation/gnss_pos"] == n_pos
    assert rows["/plots/nis/gnss_pos/accepted"] == n_pos - 1
    assert rows["/plots/nis/gnss_pos/rejected"] == 1
    assert rows["/plots/nis/gnss_pos/gate"] == n_pos
    assert rows["/plots/innovation/gnss_vel"] == len(inn) - n_pos
    assert "/plots/nis/gnss_vel/rejected" not in rows
    for e in ev:  # one entity per kind, one row per event
        assert rows[f"/{vb.EVENTS}/{e.kind}"] == 1, e.kind
    assert rows[f"/{vb.EVENTS}/outage"] == 2  # "withheld" and "back"
    assert rows["/" + vb.OUTAGE] == 3  # 0 at the start, 1 at t0, 0 at t1
    for ent in (vb.WORLD, vb.WORLD_TRACK, vb.WORLD_TRUTH, vb.WORLD_GNSS, vb.WORLD_BODY_AXES,
                vb.MAP_TRACK, vb.MAP_TRUTH, vb.MAP_GNSS):
        assert static["/" + ent] == 1, ent  # sent once (bulk: only on close)


def test_rrd_values_are_in_the_documented_units(bulk):
    _, (_, _, chunks), (sol, _, _, _) = bulk
    att = np.array(column(chunks, "/" + vb.ATTITUDE + "/nav", False, "scalars"))
    np.testing.assert_allclose(att, np.degrees(sol.rpy_rad[:, :2]), atol=1e-9)  # float64 throughout
    yaw = np.array(column(chunks, "/" + vb.YAW + "/nav", False, "scalars")).ravel()
    # yaw alone, as a compass heading: the circle's (−180°, 180°] yaw lands in [0, 360) unchanged
    # modulo 360 (1e-9: float64 round-off of degrees and mod)
    assert np.min(yaw) >= 0.0 and np.max(yaw) < 360.0
    np.testing.assert_allclose(np.exp(1j * np.radians(yaw)), np.exp(1j * sol.rpy_rad[:, 2]), atol=1e-9)
    assert np.max(yaw) - np.min(yaw) > 300.0  # the circle goes all the way round: a wrap is really in the data
    ba = np.array(column(chunks, "/" + vb.BIAS_ACCEL, False, "scalars"))
    np.testing.assert_allclose(ba, 1.0, rtol=1e-12)  # 9.80665e-3 m/s² is exactly 1 mg
    bg = np.array(column(chunks, "/" + vb.BIAS_GYRO, False, "scalars"))
    np.testing.assert_allclose(bg, 10.0, rtol=1e-12)  # 10 °/h in, 10 °/h out
    herr = np.array(column(chunks, "/" + vb.ERROR + "/horizontal_m", False, "scalars")).ravel()
    assert np.max(np.abs(herr)) < 1e-6  # truth = solution: interpolation at its own epochs is exact
    h3s = np.array(column(chunks, "/" + vb.ERROR + "/horizontal_3sigma_m", False, "scalars")).ravel()
    np.testing.assert_allclose(h3s, 3 * 0.3, rtol=1e-12)  # per-axis: √((0.3² + 0.3²)/2), not their hypot
    gate = np.array(column(chunks, "/plots/nis/gnss_pos/gate", False, "scalars")).ravel()
    np.testing.assert_allclose(gate, 21.108, atol=5e-3)  # χ²₃ 0.9999 quantile (tables: 21.108)
    # The body pose: translation is NED about the first usable fix, rotation q_nb of C_bn.
    tr = np.array(column(chunks, "/" + vb.WORLD_BODY, False, "translation"))[:, 0, :]  # one per row
    assert np.max(np.abs(tr[0])) < 1e-6  # the first epoch is at the first fix
    i = N // 4  # a quarter of the way round: 15 s at 0.1 rad/s = 1.5 rad
    ang = 1.5
    # ~1 mm: the synthetic lat/lon came from a spherical small-area approximation, not WGS-84
    # radii (difference ≈ 0.3 % of 100 m = 0.3 m in N): 0.5 m tolerance is that, not sloppiness.
    np.testing.assert_allclose(tr[i, :2], [RADIUS_M * math.sin(ang), RADIUS_M * (1 - math.cos(ang))], atol=0.5)
    q = np.array(column(chunks, "/" + vb.WORLD_BODY, False, "quaternion"))[:, 0, :]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)  # stored as float32


def test_track_is_split_and_coloured_at_the_outage(bulk):
    _, (_, _, chunks), (sol, fixes, _, _) = bulk
    strips = static_instances(chunks, "/" + vb.WORLD_TRACK, "strips")
    assert len(strips) == 3  # before, inside (orange), after
    n_vertices = sum(len(s) for s in strips) - 2  # the runs share their boundary vertices
    assert n_vertices == int(round(N / RATE_HZ / TRACK_DT_S))  # decimated to 10 Hz
    colors = static_instances(chunks, "/" + vb.WORLD_TRACK, "colors")
    from ins.viewer import OUTAGE_COLOR, TRACK_COLOR
    rgba = lambda c: (c[0] << 24) | (c[1] << 16) | (c[2] << 8) | 255
    assert colors == [rgba(TRACK_COLOR), rgba(OUTAGE_COLOR), rgba(TRACK_COLOR)]
    # Inside run: 15 s of outage at 10 Hz = 151 vertices (both ends inclusive) + the vertex
    # after t1 that it shares with the next run (so the orange segment reaches the blue one).
    assert len(strips[1]) == 152
    # Fix colours: used green, withheld grey (the 16 fixes at 20..35 s), bad red (the rejected
    # one at 7 s and the 2D fix).
    from ins.viewer import FIX_BAD_COLOR, FIX_USED_COLOR, FIX_WITHHELD_COLOR
    fc = Counter(static_instances(chunks, "/" + vb.WORLD_GNSS, "colors"))
    assert fc[rgba(FIX_WITHHELD_COLOR)] == 16
    assert fc[rgba(FIX_BAD_COLOR)] == 2
    assert fc[rgba(FIX_USED_COLOR)] == len(fixes) - 18
    geo = static_instances(chunks, "/" + vb.MAP_TRACK, "line_strings")
    assert len(geo) == 3
    np.testing.assert_allclose(geo[0][0], [math.degrees(LAT0), math.degrees(LON0)], atol=1e-12)


def test_rerun_cli_verifies_the_file(bulk):
    path = bulk[0]
    exe = Path(sys.executable).with_name("rerun")
    if not exe.exists():
        pytest.skip("rerun CLI not beside the interpreter")
    env = dict(os.environ, RERUN_ANALYTICS="0")
    r = subprocess.run([str(exe), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "verified without error" in (r.stdout + r.stderr)


def test_incremental_sink_gives_the_same_rows_as_the_bulk_write(tmp_path, bulk):
    sol, fixes, inn, ev = circle_drive()
    path = tmp_path / "live.rrd"
    with RerunSink("save", str(path), t0_s=T0) as sink:
        sink.log_fixes(fixes[:10])
        for k in range(0, N, 700):  # uneven batches, as the pipeline emits them
            sink.log_solution(sol[k:k + 700])
            sink.log_innovations([i for i in inn if sol.t_s[k] <= i.t_s < sol.t_s[min(k + 700, N - 1)]])
        sink.log_fixes(fixes[10:])
        sink.log_events(ev)
        sink.mark_outage(*OUTAGE)
    rows, static, chunks = read_rrd(path)
    brows = bulk[1][0]
    for ent in ("/" + vb.ATTITUDE + "/nav", "/" + vb.WORLD_BODY, "/plots/nis/gnss_pos/accepted", "/events/aligned",
                "/events/outage"):
        assert rows[ent] == brows[ent], ent
    # The 10 Hz decimation continues across batch edges: same track vertices as the bulk file.
    strips = static_instances(chunks, "/" + vb.WORLD_TRACK, "strips")
    assert sum(len(s) for s in strips) == sum(len(s) for s in static_instances(bulk[1][2], "/" + vb.WORLD_TRACK, "strips"))


def test_epochs_without_position_are_plotted_but_not_placed(tmp_path):
    sol, fixes, _, _ = circle_drive()
    sol = sol[:100]
    sol.lat_rad = sol.lat_rad.copy()
    sol.lat_rad[:40] = np.nan  # still aligning: no position yet
    path = write_rrd(tmp_path / "nan.rrd", sol, [], [], [])
    rows, static, chunks = read_rrd(path)
    assert rows["/" + vb.ATTITUDE + "/nav"] == 100
    assert rows["/" + vb.WORLD_BODY] == 60
    strips = static_instances(chunks, "/" + vb.WORLD_TRACK, "strips")
    assert np.all(np.isfinite(np.concatenate([np.array(s) for s in strips])))
    # Origin falls back to the first placed epoch when there are no fixes.
    assert np.max(np.abs(strips[0][0])) < 1e-6


def test_rpy_to_quat_matches_the_dcm_convention():
    rng = np.random.default_rng(3)
    rpy = rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi], size=(200, 3))
    q = rpy_to_quat_xyzw(rpy)
    for k in range(len(rpy)):
        w, x, y, z = dcm_to_quat(euler_to_dcm(*rpy[k]))  # scalar-first q_nb of C_bn
        ref = np.array([x, y, z, w])
        # q and −q are the same rotation; 1e-12 is float64 round-off of a few trig products.
        assert min(np.max(np.abs(q[k] - ref)), np.max(np.abs(q[k] + ref))) < 1e-12


def test_split_by_windows():
    t = np.arange(10.0)
    assert split_by_windows(t, []) == [(0, 9, False)]
    assert split_by_windows(t, [(3.0, 5.0)]) == [(0, 3, False), (3, 6, True), (6, 9, False)]
    assert split_by_windows(t, [(-1.0, 2.0), (8.5, 20.0)]) == [(0, 3, True), (3, 9, False), (9, 9, True)]
    assert split_by_windows(np.zeros(0), [(0, 1)]) == []


def test_chi2_gate_matches_tables():
    # χ² quantiles from standard tables (Abramowitz & Stegun 26.4): 0.9999 → 15.137 (1 dof)...
    np.testing.assert_allclose(chi2_gate(np.array([1, 2, 3]), 0.9999), [15.137, 18.421, 21.108], atol=5e-3)
    np.testing.assert_allclose(chi2_gate(np.array([3]), 0.99), [11.345], atol=5e-3)
    assert np.isnan(chi2_gate(np.array([0]), 0.99)[0])


@pytest.mark.parametrize("prob", [0.99, 0.9999, 0.999999])
def test_chi2_gate_is_the_filters_gate(prob):
    """The viewer's closed form (kept to avoid importing scipy.special) draws the very gate the
    filter applies (ins.stats.chi2_ppf): the bisection ends at float round-off, so 1e-9."""
    from ins.stats import chi2_ppf

    dof = np.arange(1, 10)
    np.testing.assert_allclose(chi2_gate(dof, prob), chi2_ppf(prob, dof), rtol=1e-9)


def test_none_mode_is_a_no_op(tmp_path):
    sol, fixes, inn, ev = circle_drive()
    with RerunSink("none") as sink:
        assert not sink.enabled
        sink.log_solution(sol)
        sink.log_fixes(fixes)
        sink.log_innovations(inn)
        sink.log_events(ev)
        sink.mark_outage(*OUTAGE)
    assert list(tmp_path.iterdir()) == []


def test_bad_arguments_are_clear_errors(tmp_path):
    with pytest.raises(InsError, match="unknown mode 'file'"):
        RerunSink("file", "x.rrd")
    with pytest.raises(InsError, match="needs a target"):
        RerunSink("save")
    missing = tmp_path / "no" / "such" / "dir" / "a.rrd"
    with pytest.raises(InputError, match="does not exist") as ei:
        write_rrd(missing, circle_drive()[0], [], [], [])
    assert str(missing) in str(ei.value)
    with RerunSink("save", str(tmp_path / "o.rrd")) as sink:
        with pytest.raises(InsError, match="not a finite, ordered interval"):
            sink.mark_outage(T0 + 5, T0 + 1)


def test_blueprint_builds_with_and_without_truth():
    import rerun.blueprint as rrb

    assert isinstance(blueprint(), rrb.Blueprint)
    assert isinstance(blueprint(has_truth=True), rrb.Blueprint)


def test_chatty_event_kinds_stay_in_the_file_but_out_of_the_default_view(tmp_path):
    from ins.viewer import EVENT_VIEW_MAX

    sol = circle_drive()[0]
    ev = [Event(sol.t_s[i], "imu_bad", f"{i} IMU sample(s) flagged", "warning") for i in range(EVENT_VIEW_MAX + 10)]
    ev.append(Event(sol.t_s[5], "aligned", "aligned"))
    rows, _, chunks = read_rrd(write_rrd(tmp_path / "ev.rrd", sol, [], [], ev))
    assert rows["/events/imu_bad"] == EVENT_VIEW_MAX + 10  # nothing dropped from the file
    assert rows["/events/aligned"] == 1
    note = column(chunks, "/events/viewer", False, "text")
    utc = gps_s_to_utc_datetime(T0).strftime("%H:%M:%S.%f")[:-3]  # the note sits at the run's start
    assert note == [[f"    0.000 s  {utc} UTC  left out of this view, still in the file under events/<kind>: "
                     f"imu_bad: {EVENT_VIEW_MAX + 10} events"]]


def test_event_rows_start_with_fixed_width_seconds_since_start_and_utc():
    t0 = T0 + 0.25
    t = np.array([t0, t0 + 123.4567, t0 + 86399.9996, np.nan])
    labels = event_time_labels(t, t0)
    # fixed width, so the texts after them line up in the monospace body column
    assert len({len(lab) for lab in labels}) == 1
    assert labels[1].startswith("  123.457 s  ")  # 3 decimals, rounded
    for lab, ti in zip(labels[:3], t[:3]):  # UTC against the datetime path of gnss.gpstime, to the ms
        d = gps_s_to_utc_datetime(float(np.round(ti, 3)))
        assert lab.endswith(d.strftime("%H:%M:%S.%f")[:-3] + " UTC"), lab
    assert labels[3].strip().startswith("? s")
    # UTC through the dated table: 15 s in 2010 (a constant 18 would read 3 s early), 17 s just
    # before the 2017-01-01 step
    from gnss.leapseconds import unix_s_to_gps_s
    for utc in ("2010-06-01T12:34:56.789", "2016-12-31T23:59:58.5"):
        u = dt.datetime.fromisoformat(utc).replace(tzinfo=dt.timezone.utc)
        lab = event_time_labels(np.array([float(unix_s_to_gps_s(u.timestamp()))]), t0)[0]
        assert lab.endswith(u.strftime("%H:%M:%S.%f")[:-3] + " UTC"), lab


def test_unreachable_viewer_is_a_warning_not_a_crash():
    # Port 9 (discard) on loopback: nothing listens, nothing leaves the machine. rerun gives up
    # after its own ~6 s connect timeout plus 5 s at shutdown; the sink must return, not raise.
    sol, fixes, inn, ev = circle_drive()
    sink = RerunSink("connect", "rerun+http://127.0.0.1:9/proxy")
    sink.log_fixes(fixes[:5])
    sink.log_solution(sol[:200])
    sink.log_events(ev)
    sink.close()
    assert "unable to connect" in sink.warning and "127.0.0.1:9" in sink.warning
    sink.close()  # idempotent


def test_distance_to_gnss_fixes_shows_the_drift_in_an_outage(tmp_path):
    sol, fixes, _, _ = circle_drive()
    inside = (sol.t_s >= OUTAGE[0]) & (sol.t_s <= OUTAGE[1])
    sol.lon_rad = sol.lon_rad.copy()
    sol.lon_rad[inside] += 3.0 / (6378137.0 * math.cos(LAT0))  # the solution 3 m east while withheld
    rows, _, chunks = read_rrd(write_rrd(tmp_path / "drift.rrd", sol, fixes, [], [], outages=[OUTAGE]))
    usable = [f for f in fixes if f.usable]
    assert rows["/plots/error/gnss_horizontal_m"] == len(usable)
    d = np.array(column(chunks, "/plots/error/gnss_horizontal_m", False, "scalars")).ravel()
    t = np.array([f.t_s for f in usable])
    in_win = (t >= OUTAGE[0]) & (t <= OUTAGE[1])
    # 3 m east on a sphere of radius a vs WGS-84's prime-vertical radius (0.3 % larger at 40°N):
    # 1 cm. Outside the window the fixes lie on the solution epochs: interpolation is exact.
    np.testing.assert_allclose(d[in_win], 3.0, atol=0.02)
    assert np.max(d[~in_win]) < 1e-6
    s3 = np.array(column(chunks, "/plots/error/gnss_horizontal_3sigma_m", False, "scalars")).ravel()
    np.testing.assert_allclose(s3, 3 * 0.3, rtol=1e-9)  # per-axis horizontal σ, as ins.outage


def test_lever_arm_is_c_bn_times_l():
    rng = np.random.default_rng(3)
    rpy = rng.uniform([-0.5, -0.5, -math.pi], [0.5, 0.5, math.pi], size=(50, 3))
    lever = np.array([0.8, -0.3, -1.1])
    ref = np.array([euler_to_dcm(*a) @ lever for a in rpy])
    np.testing.assert_allclose(lever_arm_ned(rpy, lever), ref, atol=1e-14)  # the same products, round-off only


LEVER_B_M = np.array([1.2, 0.4, -1.5])  # antenna 1.2 m ahead, 0.4 m right, 1.5 m above the IMU


def lever_arm_drive(sigma_m: float = 0.3):
    """The circle drive with a fix at every epoch at the antenna (IMU + C_bn · LEVER_B_M), and a
    solution whose horizontal IMU position is off by N(0, σ²) per axis, σ being its stated σN = σE:
    a consistent filter."""
    from gnss.geodesy import geodetic_to_ned, ned_to_geodetic

    sol = circle_drive()[0]
    ned = geodetic_to_ned(sol.lat_rad, sol.lon_rad, sol.h_m, LAT0, LON0, H0)
    ant = ned_to_geodetic(ned + lever_arm_ned(sol.rpy_rad, LEVER_B_M), LAT0, LON0, H0)
    fixes = [GnssFix(t_s=t, lat_rad=a, lon_rad=o, h_m=h, h_acc_m=0.02, v_acc_m=0.03, source="sim")
             for t, a, o, h in zip(sol.t_s, *ant)]
    noisy = ned + np.c_[np.random.default_rng(11).normal(0.0, sigma_m, (N, 2)), np.zeros(N)]
    sol.lat_rad, sol.lon_rad, sol.h_m = ned_to_geodetic(noisy, LAT0, LON0, H0)
    return sol, fixes


def test_distance_to_gnss_fix_is_antenna_to_antenna_and_consistent(tmp_path):
    sol, fixes = lever_arm_drive()
    frac = {}
    for name, lever in (("imu point", None), ("antenna", LEVER_B_M)):
        _, _, chunks = read_rrd(write_rrd(tmp_path / f"{name}.rrd", sol, fixes, [], [], lever_arm_b_m=lever))
        d = np.array(column(chunks, "/plots/error/gnss_horizontal_m", False, "scalars")).ravel()
        s3 = np.array(column(chunks, "/plots/error/gnss_horizontal_3sigma_m", False, "scalars")).ravel()
        assert len(d) == N
        frac[name] = float(np.mean(d > s3))
    # IMU point vs antenna: the 1.26 m horizontal lever arm against a 3σ of 0.9 m puts (nearly)
    # every point above it, the overconfident-looking filter of the old plot.
    assert frac["imu point"] > 0.9
    # antenna vs antenna: a consistent filter's 2-D error is Rayleigh, P(|e_h| > 3σ) = exp(−4.5)
    # = 1.11 %; 3000 samples give a binomial σ of 0.19 %, the tolerance is 4 of it (0.8 %).
    # The old 3σ of √(σN² + σE²) would give exp(−9) = 0.01 % and fail the lower bound.
    assert abs(frac["antenna"] - math.exp(-4.5)) < 0.008, frac


def test_live_sink_resends_the_growing_track(tmp_path, monkeypatch):
    import ins.viewer as V

    monkeypatch.setitem(V.RELOG_INTERVAL_S, "save", 0.0)  # as spawn/connect, without the 1 s wait
    sol, fixes, _, _ = circle_drive()
    path = tmp_path / "grow.rrd"
    with RerunSink("save", str(path)) as sink:
        for k in range(0, 1500, 500):
            sink.log_solution(sol[k:k + 500])
    _, static, chunks = read_rrd(path)
    # three batches + close: the track sent 4 times, each time the whole track so far
    assert static["/" + vb.WORLD_TRACK] == 4
    sizes = [sum(len(s) for s in row) for row in column(chunks, "/" + vb.WORLD_TRACK, True, "strips")]
    assert sizes == [100, 200, 300, 300]  # 10 s of 50 Hz per batch at 10 Hz


def test_connect_mode_delivers_to_a_local_grpc_server():
    import socket
    import time

    exe = Path(sys.executable).with_name("rerun")
    if not exe.exists():
        pytest.skip("rerun CLI not beside the interpreter")
    with socket.socket() as s:  # a free loopback port, so parallel runs do not collide on 9876
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # Own session: .venv/bin/rerun is a Python launcher whose child is the real server; the
    # whole group is stopped at the end.
    server = subprocess.Popen([str(exe), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port)],
                              env=dict(os.environ, RERUN_ANALYTICS="0"), stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        for _ in range(100):  # up when it accepts a TCP connection
            try:
                socket.create_connection(("127.0.0.1", port), timeout=0.1).close()
                break
            except OSError:
                time.sleep(0.05)
        sol, fixes, inn, ev = circle_drive()
        sink = RerunSink("connect", f"rerun+http://127.0.0.1:{port}/proxy")
        sink.log_fixes(fixes)
        sink.log_solution(sol)
        sink.log_innovations(inn)
        sink.log_events(ev)
        t = time.perf_counter()
        sink.close()
        assert sink.warning == ""  # flushed to the server: no "unable to connect"
        assert time.perf_counter() - t < 5.0  # not the 6 s + 5 s give-up path
    finally:
        import signal

        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=10)


def test_screenshot_tool_says_in_one_sentence_what_is_missing(monkeypatch):
    import importlib.util
    import shutil

    spec = importlib.util.spec_from_file_location("screenshot_rerun", Path(__file__).parents[1] / "tools" / "screenshot_rerun.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    monkeypatch.setattr(shutil, "which", lambda exe: None)  # a machine without Xvfb
    with pytest.raises(SystemExit) as e:
        tool.main(["--rrd", "unused.rrd"])
    msg = str(e.value.code)  # a string code: printed to stderr, exit status 1
    assert "Xvfb is not installed" in msg and msg.count(". ") == 0 and msg.endswith(".")
