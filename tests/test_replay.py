"""ins-replay on the first 100 s of the bundled drive-0708 log (no ../shared needed)."""
import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from gnss.geodesy import geodetic_to_ned
from ins.cli.replay import main as replay_main
from ins.log import LogReader, LogWriter
from ins.replay import TRAJECTORY_COLUMNS, decimate, feed, load_log, pipeline_config

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "drive-0708.mcap"
SPAN_S = 100.0  # 38 s static start (alignment) + about 60 s of driving


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    """The first 100 s of the example as an uncompressed (crash-safe layout) log, IMU and
    fixes interleaved second by second as a live recording writes them."""
    r = LogReader(EXAMPLE)
    imu, fixes = r.imu(), r.fixes()
    t_end = imu.t_s[0] + SPAN_S
    p = tmp_path_factory.mktemp("replay") / "short.mcap"
    ft = np.array([f.t_s for f in fixes])
    with LogWriter(p, profiles=r.profiles, source="test") as w:
        for t in np.arange(imu.t_s[0] - 5, t_end, 1.0):
            a, b = np.searchsorted(imu.t_s, [t, min(t + 1, t_end)])
            if b > a:
                w.write_imu(imu[a:b])
            for k in np.nonzero((ft >= t) & (ft < min(t + 1, t_end)))[0]:
                w.write_fix(fixes[k])
    return p


def test_feed_is_pipeline_run(short_log):
    """Replay (with its progress hook) is the pipeline's own run(): identical numbers."""
    from ins.pipeline import run

    L = load_log(short_log)
    cfg = pipeline_config(L.profiles)
    seen = []
    a = feed(cfg, L.imu, L.fixes, progress=seen.append)
    b = run(cfg, L.imu, L.fixes)
    assert sum(seen) == len(L.imu)
    assert len(a.solution) == len(b.solution) > 1000
    for k in ("t_s", "lat_rad", "lon_rad", "h_m", "v_ned_mps", "rpy_rad", "sigma"):
        np.testing.assert_array_equal(getattr(a.solution, k), getattr(b.solution, k))
    assert [i.nis for i in a.innovations] == [i.nis for i in b.innovations]


def test_replay_cli_outputs_and_determinism(short_log, tmp_path, capsys, monkeypatch):
    d1, d2 = tmp_path / "r1", tmp_path / "r2"
    rrd = tmp_path / "r.rrd"
    assert replay_main([str(short_log), "--out", str(d1), "--rrd", str(rrd)]) == 0
    out = capsys.readouterr().out
    assert "GNSS fixes:" in out and "final 1σ" in out and "× the filter alone" in out
    # --viewer hands the whole run to the viewer's send_run("spawn", ...) (no GUI in tests)
    import ins.viewer

    sent = []
    monkeypatch.setattr(ins.viewer, "send_run", lambda mode, target, sol, fixes, *a, **k: sent.append((mode, len(sol), len(fixes))))
    assert replay_main([str(short_log), "--out", str(d2), "--no-mcap", "--viewer"]) == 0
    assert sent and sent[0][0] == "spawn" and sent[0][1] > 1000
    # same log, same profiles → byte-identical trajectory
    assert (d1 / "trajectory.csv").read_bytes() == (d2 / "trajectory.csv").read_bytes()
    lines = (d1 / "trajectory.csv").read_text().splitlines()
    assert lines[0].split(",") == TRAJECTORY_COLUMNS
    M = np.loadtxt(d1 / "trajectory.csv", delimiter=",", skiprows=1)
    s = json.loads((d1 / "summary.json").read_text())
    L = load_log(short_log)
    assert s["solution_epochs"] == len(M) and s["fixes"] == len(L.fixes) > 400  # 4 Hz
    # RTK-fixed positions (1-2 cm) are fused: most updates pass the gate
    assert s["fixes_used"] > 0.8 * (s["fixes"] - 38 * 4)
    # the navigated track stays on the RTK fixes: at fix times after alignment the IMU-point
    # solution is within 0.5 m horizontally (the 5 cm lever arm + filter lag at ≤ 6 m/s)
    ft = np.array([f.t_s for f in L.fixes])
    sel = (ft > M[0, 0] + 5) & (ft < M[-1, 0])
    lat = np.interp(ft[sel], M[:, 0], M[:, 1])
    lon = np.interp(ft[sel], M[:, 0], M[:, 2])
    ned = geodetic_to_ned(np.radians(lat), np.radians(lon), np.zeros(sel.sum()), 0, 0, 0)
    ref = geodetic_to_ned(np.array([f.lat_rad for f in L.fixes])[sel], np.array([f.lon_rad for f in L.fixes])[sel],
                          np.zeros(sel.sum()), 0, 0, 0)
    horiz = np.hypot(*(ned - ref)[:, :2].T)
    assert np.percentile(horiz, 95) < 0.5, np.percentile(horiz, [50, 95, 100])
    # /nav/* written back at 5 Hz
    r = LogReader(d1 / "nav.mcap")
    nav = r.nav()
    assert len(nav) == pytest.approx(5 * (M[-1, 0] - M[0, 0]), abs=3)
    assert r.count("/nav/innovation") > 0 and r.count("/events") > 0
    assert r.metadata["config"]["source_log"] == str(short_log)
    # the rerun recording exists and holds the track and the fixes
    import rerun.chunk as rrc

    ents = Counter(ch.entity_path for ch in rrc.RrdReader(str(rrd)).stream())
    assert any("gnss" in e for e in ents) and len(ents) > 5


def test_replay_truncated_log_runs_up_to_the_damage(short_log, tmp_path, capsys):
    data = short_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7) + 13])  # mid-record
    d = tmp_path / "rc"
    assert replay_main([str(cut), "--out", str(d), "--no-mcap"]) == 1  # outputs written, yet not a whole result
    err = capsys.readouterr().err
    assert "the log is damaged" in err and "damaged at byte" in err
    M = np.loadtxt(d / "trajectory.csv", delimiter=",", skiprows=1)
    full = load_log(short_log).imu
    # IMU and fixes interleave in the file, so 70 % of the bytes is about 70 % of the time
    frac = (M[-1, 0] - full.t_s[0]) / (full.t_s[-1] - full.t_s[0])
    assert 0.55 < frac < 0.8
    assert json.loads((d / "summary.json").read_text())["warning"]


def test_replay_bad_inputs_are_one_line_errors(tmp_path, capsys):
    assert replay_main([str(tmp_path / "nope.mcap"), "--out", str(tmp_path / "o")]) == 2
    assert "no such log file" in capsys.readouterr().err
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an mcap file at all" * 10)
    assert replay_main([str(junk), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "junk.mcap" in err and "Traceback" not in err


def test_decimate_keeps_first_epoch_of_each_bin():
    from ins.types import SolutionBatch

    t = 100.0 + np.arange(0, 1.0, 0.01)
    z = np.zeros(len(t))
    sol = SolutionBatch(t, z, z, z, np.zeros((len(t), 3)), np.zeros((len(t), 3)))
    d = decimate(sol, 10.0)
    assert len(d) == 10 and d.t_s == pytest.approx(100.0 + 0.1 * np.arange(10), abs=1e-9)
    assert len(decimate(sol, None)) == len(t)


def test_fast_nav_encoders_are_byte_identical_to_the_generic_ones():
    """The vectorized /nav/state and /nav/fix encoders write the bytes mcap-ros2-support's public
    Writer writes for the same messages (tests/cdr_reference.py)."""
    from cdr_reference import reference_cdr
    from ins.log import schemas as S
    from ins.log.writer import _clean, stamp_of
    from ins.replay import encode_nav_fix, encode_nav_state
    from ins.types import SolutionBatch

    rng = np.random.default_rng(5)
    n = 7
    sig = np.abs(rng.normal(size=(n, 15)))
    sig[3, 1] = np.nan  # unknown σ: covariance type 0, NaN written as 0 like the writer does
    sol = SolutionBatch(1.436e9 + rng.uniform(0, 500, n), rng.uniform(0.6, 0.8, n), rng.uniform(-1.9, -1.8, n),
                        rng.uniform(1500, 1600, n), rng.normal(size=(n, 3)), rng.normal(size=(n, 3)),
                        rng.normal(size=(n, 3)) * 1e-3, rng.normal(size=(n, 3)) * 1e-5, sig)
    ns, st = encode_nav_state(sol)
    _, fx = encode_nav_fix(sol)
    def es(m):
        return reference_cdr(*S.TOPICS["/nav/state"], [m])[0]

    def ef(m):
        return reference_cdr(*S.TOPICS["/nav/fix"], [m])[0]

    for k in range(n):
        sec, nsec, lns = stamp_of(sol.t_s[k])
        assert ns[k] == lns
        hdr = {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "ned"}
        ref = es({"header": hdr, "t_gps_s": float(sol.t_s[k]), "latitude_rad": float(sol.lat_rad[k]),
                  "longitude_rad": float(sol.lon_rad[k]), "height_m": float(sol.h_m[k]),
                  "v_ned_mps": sol.v_ned_mps[k].tolist(), "rpy_rad": sol.rpy_rad[k].tolist(),
                  "accel_bias_mps2": sol.b_a_mps2[k].tolist(), "gyro_bias_rps": sol.b_g_rps[k].tolist(),
                  "sigma": sol.sigma[k].tolist()})
        assert st[k] == ref
        s = sol.sigma[k]
        cov = np.diag([s[1] ** 2, s[0] ** 2, s[2] ** 2])
        ref = ef({"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "imu"},
                  "status": {"status": 0, "service": 1}, "latitude": math.degrees(sol.lat_rad[k]),
                  "longitude": math.degrees(sol.lon_rad[k]), "altitude": float(sol.h_m[k]),
                  "position_covariance": _clean(cov.ravel()),
                  "position_covariance_type": 2 if np.all(np.isfinite(s[:3])) else 0})
        assert fx[k] == ref, k


def test_csv_formatter_reads_back_the_rounded_values():
    # ins.replay._csv_rows writes each value rounded to its column's decimals as the shortest
    # text of that rounded value: parsed back it must equal np.round exactly (not to a
    # tolerance), for signs, zeros, halves, large and tiny values and non-finite ones
    import io

    from ins.replay import _csv_rows

    rng = np.random.default_rng(8)
    M = np.column_stack([rng.normal(0, 10.0 ** e, 4000) for e in (-8, -3, 0, 2, 5, 9)])
    M[:10] = [0.0, -0.0, 0.5, -0.5, 2.5e-5, 1e-9]
    M[10] = [np.nan, np.inf, -np.inf, 1.0, -1.0, 123456789.123]
    dec = np.array([10, 7, 5, 4, 6, 5], dtype=np.int64)
    buf = np.empty(M.size * 24 + 16, np.uint8)
    nb = _csv_rows(M, dec, buf)
    text = buf[:nb].tobytes().decode()
    assert text.count("\n") == len(M) and "e" not in text.replace("inf", "")  # no exponent form
    B = np.loadtxt(io.StringIO(text), delimiter=",")
    R = np.column_stack([np.round(M[:, k], d) for k, d in enumerate(dec)])
    assert np.array_equal(B, R, equal_nan=True)
    assert text.splitlines()[0] == "0,0,0.5,-0.5,0.000025,0"  # −0.0 and tiny values as plain zeros
