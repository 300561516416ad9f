"""MCAP log: round trip of every topic, third-party readers, damage, crash safety."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from ins.config import config_path, load_profile
from ins.errors import InputError
from ins.log import LogReader, LogWriter
from ins.log.recover import recover
from ins.types import FLAG_SATURATED, Event, GnssFix, ImuBatch, Innovation, SolutionBatch

T0 = 1_400_000_000.0  # a GPS time in 2024


def _imu(n=500, seed=0):
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(n) / 100.0
    flags = np.zeros(n, np.uint16)
    flags[7] = FLAG_SATURATED
    return ImuBatch(t_s=t, dt_s=np.full(n, 0.01), omega_ib_b_rps=rng.normal(0, 0.1, (n, 3)),
                    f_ib_b_mps2=rng.normal([0, 0, -9.8], 0.1, (n, 3)), device_time_s=np.arange(n) * 0.01 + 3.0,
                    seq=np.arange(n) + 100, temp_c=rng.normal(30, 1, (n, 3)), flags=flags)


def _fix(k, cov=False):
    return GnssFix(t_s=T0 + k, lat_rad=0.7 + k * 1e-7, lon_rad=-1.8, h_m=1580.0 + k, v_ned_mps=np.array([1.0, -2.0, 0.1]),
                   h_acc_m=1.5, v_acc_m=2.5, s_acc_mps=0.2, fix_type=3, num_sv=9, gps_week=2314, tow_s=492800.0 + k,
                   valid=k != 2, carrier=2 if cov else 0,
                   pos_cov_ned_m2=np.diag([1e-4, 2e-4, 4e-4]) if cov else None, device_time_s=12.5 + k, source="test",
                   arrival_t_s=T0 + k + 0.25 if cov else np.nan)


def _sol(n=20):
    rng = np.random.default_rng(3)
    return SolutionBatch(t_s=T0 + np.arange(n) * 0.1, lat_rad=0.7 + rng.normal(0, 1e-7, n), lon_rad=np.full(n, -1.8),
                         h_m=np.full(n, 1580.0), v_ned_mps=rng.normal(0, 1, (n, 3)), rpy_rad=rng.normal(0, 1, (n, 3)),
                         b_a_mps2=rng.normal(0, 1e-3, (n, 3)), b_g_rps=rng.normal(0, 1e-4, (n, 3)),
                         sigma=np.abs(rng.normal(0, 1, (n, 15))))


@pytest.fixture
def full_log(tmp_path):
    p = tmp_path / "full.mcap"
    profiles = {"imu": load_profile(config_path("imu/adis16354.toml")),
                "mounting": load_profile(config_path("mounting/drive-0708.toml"))}
    with LogWriter(p, profiles=profiles, config={"rate_hz": "100"}, source="unit test") as w:
        w.write_imu(_imu())
        for k in range(5):
            w.write_fix(_fix(k, cov=k % 2 == 1))
            w.write_ubx_raw(T0 + k, b"\xb5\x62\x01\x06" + bytes([k]) * 10, host_time_s=100.0 + k)
            w.write_imu_raw(T0 + k, bytes(range(36)), host_time_s=100.0 + k)
        w.write_nav(_sol())
        w.write_truth(_sol(5))
        w.write_innovations([Innovation(T0 + 1, "gnss_pos", np.array([0.1, -0.2, 0.3]), np.array([1.0, 1.0, 2.0]), 0.07, True)])
        w.write_event(Event(T0 + 2, "fix_rejected", "NIS 250 > gate 21.1", "warning"))
    return p


def test_round_trip_every_topic(full_log):
    r = LogReader(full_log)
    assert r.complete and r.warning == ""
    a, b = _imu(), r.imu()
    # IMU values are float64 on the wire: exact; stamps exact through t_gps_s in /imu/meta
    for k in ("t_s", "dt_s", "omega_ib_b_rps", "f_ib_b_mps2", "device_time_s", "seq", "temp_c", "flags"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    fixes = r.fixes()
    assert len(fixes) == 5
    for k, f in enumerate(fixes):
        g = _fix(k, cov=k % 2 == 1)
        assert (f.t_s, f.lat_rad, f.lon_rad, f.h_m, f.valid, f.fix_type, f.num_sv, f.gps_week, f.source) == \
               (g.t_s, g.lat_rad, g.lon_rad, g.h_m, g.valid, g.fix_type, g.num_sv, g.gps_week, g.source)
        assert np.array_equal(f.v_ned_mps, g.v_ned_mps)
        assert f.arrival_t_s == g.arrival_t_s or (np.isnan(f.arrival_t_s) and np.isnan(g.arrival_t_s))
        assert (f.pos_cov_ned_m2 is None) == (g.pos_cov_ned_m2 is None)
        if g.pos_cov_ned_m2 is not None:
            assert np.array_equal(f.pos_cov_ned_m2, g.pos_cov_ned_m2)
    nav, s = r.nav(), _sol()
    for k in ("t_s", "lat_rad", "lon_rad", "h_m", "v_ned_mps", "rpy_rad", "b_a_mps2", "b_g_rps", "sigma"):
        assert np.array_equal(getattr(nav, k), getattr(s, k)), k
    assert len(r.truth()) == 5
    raws = list(r.raw("/gnss/ubx"))
    assert raws[3] == (T0 + 3, 103.0, b"\xb5\x62\x01\x06" + bytes([3]) * 10)
    assert [x[2] for x in r.raw("/imu/raw")] == [bytes(range(36))] * 5
    inn = r.innovations()[0]
    assert inn.kind == "gnss_pos" and np.array_equal(inn.z, [0.1, -0.2, 0.3]) and inn.accepted
    ev = r.events()[0]
    assert (ev.kind, ev.level, ev.text) == ("fix_rejected", "warning", "NIS 250 > gate 21.1")
    assert abs(ev.t_s - (T0 + 2)) < 1e-6
    assert r.profiles["imu"].name == "adis16354" and r.profiles["mounting"].name == "drive-0708"
    assert r.metadata["config"]["rate_hz"] == "100"
    assert r.metadata["software"]["name"] == "ins-gnss"


def test_gnss_solution_of_an_older_log_has_no_arrival_time():
    """/gnss/solution gained ``arrival_gps_s`` at its end: a message written with the schema
    before it (ending at ``source``) still decodes, its arrival unknown (NaN)."""
    from ins.log import schemas as S
    from ins.log.cdr import decode_gnss_solution, encoder

    name, msgdef = S.TOPICS["/gnss/solution"]
    old = "\n".join(ln for ln in msgdef.split("\n") if not ln.startswith("float64 arrival_gps_s"))
    assert old != msgdef
    f = _fix(1)
    new_msg = encoder(name, msgdef)
    m = {"header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "gnss_antenna"}, "t_gps_s": f.t_s,
         "gps_week": 2314, "tow_s": 1.0, "latitude_rad": f.lat_rad, "longitude_rad": f.lon_rad, "height_m": f.h_m,
         "v_ned_mps": [1.0, 2.0, 3.0], "h_acc_m": 1.5, "v_acc_m": 2.5, "s_acc_mps": 0.2, "fix_type": 3, "num_sv": 9,
         "valid": True, "carrier": 0, "has_pos_cov": False, "pos_cov_ned_m2": [0.0] * 9, "has_vel_cov": False,
         "vel_cov_ned_m2ps2": [0.0] * 9, "device_time_s": 12.5, "source": "ubx"}
    d_old = decode_gnss_solution(encoder(name, old)(m))
    d_new = decode_gnss_solution(new_msg({**m, "arrival_gps_s": f.t_s + 0.3}))
    assert np.isnan(d_old["arrival_gps_s"]) and d_old["source"] == "ubx" and d_old["device_time_s"] == 12.5
    assert d_new["arrival_gps_s"] == f.t_s + 0.3 and d_new["source"] == "ubx"


def test_plain_mcap_reader_decodes_every_topic(full_log):
    """The official mcap + mcap-ros2-support readers (what Foxglove-compatible tools use) read it."""
    counts = {}
    with open(full_log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, ros_msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/gnss/fix" and counts[channel.topic] == 1:
                assert ros_msg.latitude == pytest.approx(np.degrees(0.7), abs=1e-12)
            if channel.topic == "/imu" and counts[channel.topic] == 1:
                assert ros_msg.orientation_covariance[0] == -1.0  # orientation not provided (REP-145)
    assert counts["/imu"] == 500 and counts["/imu/meta"] == 500 and counts["/gnss/fix"] == 5
    assert counts["/gnss/velocity"] == 5 and counts["/nav/state"] == 20 and counts["/events"] == 1


def test_rerun_converts_the_log(full_log, tmp_path):
    rerun = os.path.join(os.path.dirname(sys.executable), "rerun")
    if not os.path.exists(rerun):
        pytest.skip("rerun CLI not installed")
    out = tmp_path / "log.rrd"
    env = dict(os.environ, RERUN_ANALYTICS="0")
    r = subprocess.run([rerun, "mcap", "convert", str(full_log), "-o", str(out)], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 1000
    v = subprocess.run([rerun, "rrd", "verify", str(out)], capture_output=True, text=True, timeout=120, env=env)
    assert v.returncode == 0, v.stderr


def test_truncated_log_reads_up_to_damage_and_recovers(full_log, tmp_path):
    data = full_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.warns(UserWarning, match=r"cut\.mcap: log damaged at byte \d+"):
        r = LogReader(cut)
    n_imu = len(r.imu())
    assert 0 < n_imu < 500 and not r.complete
    assert np.array_equal(r.imu().omega_ib_b_rps, _imu().omega_ib_b_rps[:n_imu])
    fixed = tmp_path / "fixed.mcap"
    rep = recover(cut, fixed)
    # recover keeps every complete message; the cut may fall between an /imu message and its
    # /imu/meta twin, so the joined batch can be one shorter than the /imu count
    assert rep.per_topic["/imu"] == r.count("/imu") and r.count("/imu") - n_imu in (0, 1)
    r2 = LogReader(fixed)
    assert r2.complete and len(r2.imu()) == n_imu
    with open(fixed, "rb") as f:  # a recovered file is a proper MCAP again: the indexed reader opens it
        assert sum(1 for _ in make_reader(f).iter_messages()) == rep.messages


def test_not_an_mcap_is_a_clear_error(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_bytes(b"hello world, not a log")
    with pytest.raises(InputError, match=r"x\.mcap: not an MCAP file"):
        LogReader(p)
    with pytest.raises(InputError, match=r"nothing to recover"):
        recover(p, tmp_path / "y.mcap")


def test_ins_log_info_and_recover_cli(full_log, tmp_path, capsys):
    from ins.cli.log import main

    assert main(["info", str(full_log)]) == 0
    out = capsys.readouterr().out
    assert "/imu " in out and "500" in out and "profiles: imu=adis16354, mounting=drive-0708" in out
    cut = tmp_path / "c.mcap"
    cut.write_bytes(full_log.read_bytes()[:20000])
    assert main(["info", str(cut)]) == 0
    assert "damaged at byte" in capsys.readouterr().out
    assert main(["recover", str(cut), str(tmp_path / "f.mcap")]) == 0
    assert main(["info", str(tmp_path / "missing.mcap")]) == 2
    assert "missing.mcap: cannot read log" in capsys.readouterr().err


RECORDER = textwrap.dedent("""
    import sys, time
    import numpy as np
    from ins.log import LogWriter
    from ins.types import ImuBatch
    w = LogWriter(sys.argv[1], source="sigkill test")
    k = 0
    t0 = time.monotonic()
    while True:  # 200 samples/s, each stamped with its own index; prints progress for the parent
        t = 1.4e9 + k * 0.005
        w.write_imu(ImuBatch(t_s=[t], dt_s=[0.005], omega_ib_b_rps=[[k, 0, 0]], f_ib_b_mps2=[[0, 0, -9.8]]))
        k += 1
        if k % 20 == 0:
            print(k, time.monotonic() - t0, flush=True)
        time.sleep(max(0.0, t0 + k * 0.005 - time.monotonic()))
""")


def test_sigkill_loses_at_most_half_a_second(tmp_path):
    """The recorder is killed mid-stream; every sample written > 0.5 s before the kill survives."""
    log = tmp_path / "killed.mcap"
    env = dict(os.environ, PYTHONPATH=os.getcwd())
    p = subprocess.Popen([sys.executable, "-c", RECORDER, str(log)], stdout=subprocess.PIPE, text=True, env=env)
    last = (0, 0.0)
    t_start = time.monotonic()
    for line in p.stdout:
        k, el = line.split()
        last = (int(k), float(el))
        if time.monotonic() - t_start > 3.0 and last[0] > 400:
            break
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    n_written = last[0]  # samples the child had written when it last reported (just before the kill)
    fixed = tmp_path / "fixed.mcap"
    rep = recover(log, fixed)
    got = LogReader(fixed).imu()
    # samples are 200/s: 0.5 s is 100 samples; ids must be contiguous from 0 (nothing lost in between)
    assert np.array_equal(got.omega_ib_b_rps[:, 0], np.arange(len(got)))
    assert len(got) >= n_written - 100, (len(got), n_written, rep)


@pytest.mark.parametrize("crash_safe", [True, False])
def test_stream_imu_equals_reader_and_stops_at_damage(tmp_path, crash_safe):
    """The bounded-memory stream (ins-allan's path for 24 h logs) yields exactly the samples the
    in-memory reader does, in chunks, for unchunked and zstd-chunked files, and a cut file up to
    the damage with a warning."""
    from ins.log.stream import count_imu, stream_imu

    p = tmp_path / "s.mcap"
    a = _imu(3000, seed=5)
    with LogWriter(p, crash_safe=crash_safe) as w:
        for i in range(0, 3000, 700):
            w.write_imu(a[i:i + 700])
            w.write_fix(_fix(i // 700))
    parts = list(stream_imu(p, chunk_size=512))
    assert max(len(b) for b in parts) < 3000  # really chunked
    b = ImuBatch.concat(parts)
    for k in ("t_s", "dt_s", "omega_ib_b_rps", "f_ib_b_mps2", "device_time_s", "seq", "temp_c", "flags"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert count_imu(p) == 3000
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(p.read_bytes()[: p.stat().st_size * 2 // 3])
    with pytest.warns(UserWarning, match=r"cut\.mcap: log"):
        got = ImuBatch.concat(list(stream_imu(cut, chunk_size=512)))
    assert 0 < len(got) < 3000
    assert np.array_equal(got.omega_ib_b_rps, a.omega_ib_b_rps[: len(got)])


def test_fast_decoders_equal_the_generic_ros2_decoder(full_log):
    """The reader's fixed-layout decoders of /gnss/solution and /nav/state give exactly what
    mcap-ros2-support's generic decoder gives (so speed never changes what a log says)."""
    from ins.log import schemas as S
    from ins.log.cdr import decode_gnss_solution, decoder

    r = LogReader(full_log)
    gen = decoder(*S.TOPICS["/gnss/solution"])
    for data in r._payloads("/gnss/solution"):
        a, b = decode_gnss_solution(data), gen(data)
        for k, v in a.items():
            want = getattr(b, k)
            # NaN (an unknown arrival time) is the same NaN in both
            assert (list(v) == list(want)) if isinstance(v, tuple) else (v == want or (v != v and want != want)), k
    gen_ns = decoder(*S.TOPICS["/nav/state"])
    ms = [gen_ns(d) for d in r._payloads("/nav/state")]
    sol = r.nav()
    assert np.array_equal(sol.sigma, np.array([m.sigma for m in ms]))
    assert np.array_equal(sol.rpy_rad, np.array([m.rpy_rad for m in ms]))
    assert np.array_equal(sol.t_s, np.array([m.t_gps_s for m in ms]))


@pytest.mark.parametrize("z", [[0.1, -0.2, 0.3], [0.5], []])
def test_fast_innovation_encoder_is_byte_identical(z):
    """encode_innovation writes the bytes mcap-ros2-support's public Writer writes (tests/cdr_reference.py)."""
    from cdr_reference import reference_cdr
    from ins.log import schemas as S
    from ins.log.cdr import encode_innovation

    kinds = ("gnss_pos", "nhc", "zupt_x")
    msgs = [{"header": {"stamp": {"sec": 12, "nanosec": 34}, "frame_id": ""}, "t_gps_s": 1.5e9, "kind": kind,
             "z": z, "s_diag": [2.0] * len(z), "nis": 3.25, "accepted": kind != "nhc"} for kind in kinds]
    want = reference_cdr(*S.TOPICS["/nav/innovation"], msgs)
    for kind, ref in zip(kinds, want):
        assert encode_innovation(12, 34, 1.5e9, kind, z, [2.0] * len(z), 3.25, kind != "nhc") == ref


def test_innovations_in_bulk_are_the_single_encoder_in_order():
    """LogWriter.write_innovations builds its rows per (kind, rows) group: every message is the
    single encoder's (held to the reference above), in the input order, its stamp the writer's."""
    from cdr_reference import reference_cdr
    from ins.log import schemas as S
    from ins.log.cdr import encode_innovation
    from ins.log.writer import encode_innovations, stamp_of

    rng = np.random.default_rng(2)
    kinds = ["gnss_pos", "gnss_vel", "nhc", "gnss_pos", "zupt", "heading", "gnss_vel", "empty", "gnss_pos"]
    rows = {"nhc": 2, "heading": 1, "empty": 0}
    inns = [Innovation(1.436e9 + 0.1 * k + 0.0123456, kind, rng.normal(size=rows.get(kind, 3)),
                       np.abs(rng.normal(size=rows.get(kind, 3))), float(rng.uniform(0, 20)), bool(k % 3))
            for k, kind in enumerate(kinds)]
    ns, datas = encode_innovations(inns)
    for i, n_, d in zip(inns, ns, datas):
        sec, nsec, lns = stamp_of(i.t_s)
        assert n_ == lns
        assert d == encode_innovation(sec, nsec, i.t_s, i.kind, i.z, i.S_diag, i.nis, i.accepted)
    msgs = [{"header": {"stamp": {"sec": stamp_of(i.t_s)[0], "nanosec": stamp_of(i.t_s)[1]}, "frame_id": ""},
             "t_gps_s": i.t_s, "kind": i.kind, "z": i.z.tolist(), "s_diag": i.S_diag.tolist(), "nis": i.nis,
             "accepted": i.accepted} for i in inns]
    assert datas == reference_cdr(*S.TOPICS["/nav/innovation"], msgs)
    ns0, d0 = encode_innovations([])
    assert d0 == [] and len(ns0) == 0


def test_output_decimation_in_pieces_equals_one_pass():
    """Live decimates /nav/state_rt read by read (first_in_bins with the bin it last saw); the
    rows must be those one pass over the whole stream keeps: the first of each 0.1 s bin."""
    from ins.log.solution import first_in_bins

    t = 1000.0 + np.arange(0, 5.0, 1 / 819.2)
    whole, last = first_in_bins(t, 10.0, eps=1e-9)
    assert whole.sum() == 50 and last == 10049.0  # exact bin counts: 5 s at 10 Hz from 1000.0 s
    pieces, after = [], -np.inf
    for i in range(0, len(t), 37):  # reads of 37 samples straddle the bin edges
        m, after = first_in_bins(t[i:i + 37], 10.0, after, eps=1e-9)
        pieces.append(m)
    assert np.array_equal(np.concatenate(pieces), whole)
    # a time a rounding error below an edge counts in the next bin with eps, not without
    edge = np.array([0.3 - 1e-12, 0.31])
    assert first_in_bins(edge, 10.0, eps=1e-9)[0].tolist() == [True, False]
    assert first_in_bins(edge, 10.0)[0].tolist() == [True, True]


def test_vectorized_navsat_of_fixes_is_byte_identical_to_the_generic_encoder():
    """/gnss/fix of a replay's nav.mcap (LogWriter.write_navsatfix, numpy rows) carries the bytes
    mcap-ros2-support's Writer writes for the live path's dicts (_navsat): a fix with a full
    covariance, an RTK one, one with hAcc/vAcc only, one with unknown accuracy (NaN → 0, type 0),
    an invalid one (status −1); and no fixes at all."""
    from cdr_reference import reference_cdr
    from ins.log import schemas as S
    from ins.log.writer import _navsat, encode_navsat_fixes, stamp_of
    from ins.types import CARRIER_FIXED

    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, -0.02], [0.0, -0.02, 0.25]])
    t0 = 1.436e9 + 0.123456789
    fixes = [GnssFix(t0, 0.71, -1.87, 1550.0, pos_cov_ned_m2=cov),
             GnssFix(t0 + 1, 0.71, -1.87, 1551.0, carrier=CARRIER_FIXED, pos_cov_ned_m2=cov * 1e-4),
             GnssFix(t0 + 2, 0.7100001, -1.8700001, 1552.0, h_acc_m=2.5, v_acc_m=4.0),
             GnssFix(t0 + 3, 0.71, -1.87, 1553.0),
             GnssFix(t0 + 4, 0.71, -1.87, 1554.0, h_acc_m=2.5, v_acc_m=4.0, valid=False)]
    ns, datas = encode_navsat_fixes(fixes)
    ref = reference_cdr(*S.TOPICS["/gnss/fix"], [_navsat(f) for f in fixes])
    assert datas == ref
    assert list(ns) == [stamp_of(f.t_s)[2] for f in fixes]
    ns0, d0 = encode_navsat_fixes([])
    assert d0 == [] and len(ns0) == 0
