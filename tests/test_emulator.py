"""The device emulator's parts, without processes: the bridge's commands and frames, the
receiver's answers and NAV epochs (decoded by the project's own drivers), faults, CLI errors."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from drivers import adis16354 as adis
from drivers.emulator import AdisEmulator, Emulator, FaultInjector, Faults, PtyEndpoint, UbloxEmulator
from drivers.ublox import cfg_msg, cfg_rate, mon_ver_poll, parse_mon_ver
from gnss.ubx_decode import UbxEpochAssembler
from gnss.ubx_framing import UbxFramer
from ins.config import resolve_profile
from ins.sim.emulation import static_script

IMU = resolve_profile("adis16354", "imu")


def test_bridge_commands_like_the_firmware():
    emu = AdisEmulator(IMU, rate_hz=819.2)
    dec = adis.AdisDecoder(IMU)
    # SMPL_PRD write changes the rate (t_s = 0.61035 ms × (N+1)), read answers with 0x02
    out = emu.handle(adis.encode_write(adis.REG_SMPL_PRD, 7) + adis.encode_read(adis.REG_SMPL_PRD))
    assert emu.rate_hz == pytest.approx(1000.0 / (0.61035 * 8), rel=1e-4)
    dec.feed(b"".join(out))
    assert list(dec.replies)[0][:2] == (adis.REG_SMPL_PRD, 7)
    emu.handle(adis.encode_command(adis.CMD_STOP))
    assert not emu.streaming
    # a command split over two reads, after garbage, still parses
    cmd = adis.encode_command(adis.CMD_START)
    emu.handle(b"\x00\x13" + cmd[:3])
    emu.handle(cmd[3:])
    assert emu.streaming and len(emu.counts.sessions) == 1


def test_frames_round_trip_through_the_decoder():
    emu = AdisEmulator(IMU, rate_hz=100.0, bridge_clock_start_s=4294.9, bridge_drift_ppm=50.0)
    n = 50
    t = np.arange(n) * 0.01
    rng = np.random.default_rng(1)
    om = rng.normal(0, 0.5, (n, 3))
    f = rng.normal(0, 3.0, (n, 3))
    f[10] = [0.0, 0.0, -4.0 * 9.80665]  # over-range
    fr = emu.frames(t, om, f, np.full((n, 3), 30.0))
    dec = adis.AdisDecoder(IMU)
    frames = dec.feed(b"".join(b for b, _ in fr), 0.0)
    b = adis.frames_to_batch(frames, IMU)
    assert len(b) == n and dec.stats.samples_lost == 0
    sc = adis.scaling(IMU)
    ok = np.ones(n, dtype=bool)
    ok[10] = False
    # within half an LSB: the words are the rounded SI values (0.07326 °/s, 0.4672 mg)
    assert np.all(np.abs(b.omega_ib_b_rps[ok] - om[ok]) <= 0.5 * sc.gyro_rps_per_lsb + 1e-12)
    assert np.all(np.abs(b.f_ib_b_mps2[ok] - f[ok]) <= 0.5 * sc.accel_mps2_per_lsb + 1e-12)
    assert b.flags[10] & adis.FLAG_SATURATED and b.flags[10] & adis.FLAG_ALARM
    assert b.usable.sum() == n - 1
    # the clock wrapped at 4294.967 s and was unwrapped; 50 ppm fast
    assert np.allclose(np.diff(b.device_time_s), 0.01 * (1 + 50e-6), atol=1.5e-6)


def test_receiver_answers_cfg_and_mon_ver():
    emu = UbloxEmulator(rate_hz=1.0)
    fr = UbxFramer()
    out = emu.handle(cfg_msg(0x01, 0x06, 0, 3) + cfg_rate(5.0) + mon_ver_poll())
    frames = fr.feed(b"".join(out))
    acks = [f for f in frames if (f.msg_class, f.msg_id) == (0x05, 0x01)]
    assert [(f.payload[0], f.payload[1]) for f in acks] == [(0x06, 0x01), (0x06, 0x08)]
    mv = [f for f in frames if (f.msg_class, f.msg_id) == (0x0A, 0x04)]
    info = parse_mon_ver(mv[0].payload)
    assert "7.03 (45969)" in info["firmware"] and "00040007" in info["firmware"]
    assert emu.rate_hz == 5.0 and emu.enabled["NAV-SOL"] == 0  # CFG-MSG rate 0 disabled it


def test_epoch_decodes_to_the_fix_it_was_built_from():
    emu = UbloxEmulator(rate_hz=1.0)
    lat, lon, h = math.radians(53.7784), math.radians(20.4801), 130.25
    v = np.array([3.2, -1.1, 0.05])
    t = 1_400_000_000.0
    asm = UbxEpochAssembler()
    fr = UbxFramer()
    fixes = []
    for k in range(3):  # the assembler learns an epoch's message set from the first one
        for m in emu.epoch(t + k, (lat, lon, h), v, (1.5, 2.5, 0.1), 9, 3, True, 30.0):
            for f in fr.feed(m):
                fixes += asm.feed(f, 0.0)
    fx = fixes[0]
    assert fx.t_s == pytest.approx(t, abs=1e-6)
    # UBX resolution: 1e-7° (1 cm) in lat/lon, 1 mm in height, 1 cm/s in velocity
    assert fx.lat_rad == pytest.approx(lat, abs=math.radians(1.5e-7))
    assert fx.lon_rad == pytest.approx(lon, abs=math.radians(1.5e-7))
    assert fx.h_m == pytest.approx(h, abs=2e-3)
    assert np.allclose(fx.v_ned_mps, v, atol=0.011)
    assert fx.h_acc_m == pytest.approx(1.5) and fx.num_sv == 9 and fx.usable


def test_faults_damage_only_what_they_count():
    inj = FaultInjector(Faults(bitflip_rate=0.05, cut_rate=0.05, garbage_rate=0.1, seed=9), 1)
    emu = AdisEmulator(IMU, rate_hz=100.0)
    n = 2000
    fr = emu.frames(np.arange(n) * 0.01, np.zeros((n, 3)), np.tile([0, 0, -9.8], (n, 1)), np.full((n, 3), 25.0))
    kinds = []
    stream = b""
    for b, _ in fr:
        d, k = inj.apply(b)
        kinds.append(k)
        stream += d
    damaged = sum(k in ("bitflip", "cut") for k in kinds)
    dec = adis.AdisDecoder(IMU)
    got = dec.feed(stream, 0.0)
    assert damaged > 100 and kinds.count("garbage") > 100
    assert len(got) == n - damaged  # garbage costs nothing, a damaged frame exactly itself
    assert dec.stats.samples_lost == damaged - (kinds[-1] in ("bitflip", "cut"))


def test_pty_carries_bytes_both_ways():
    p = PtyEndpoint("imu")
    try:
        fd = os.open(p.path, os.O_RDWR | os.O_NOCTTY)
        p.write(b"\xa5\x5a\x01")
        assert os.read(fd, 16) == b"\xa5\x5a\x01"
        os.write(fd, b"cmd")
        import time

        time.sleep(0.05)
        assert p.read() == b"cmd"
        os.close(fd)
    finally:
        p.close()


def test_unplug_counts_the_frames_the_host_never_read():
    # 100 /s; the IMU unplugged at 0.05 s for 0.1 s. The host reads one frame and a half of the
    # three sent: two are in flight and go with the cable. The replugged bridge then streams
    # before the host's START: none of that reaches a host (its open flushes them, or it drops
    # them while configuring), and none of it belongs to the host's session
    emu = Emulator(static_script(1.0, IMU, seed=1, noise=False), IMU, imu_rate_hz=100.0,
                   faults=Faults(reopen=[(0.05, "imu")], reopen_gap_s=0.1))
    fd = -1
    try:
        emu.adis.handle(adis.encode_command(adis.CMD_START))
        fd = os.open(emu.imu_port.path, os.O_RDONLY | os.O_NOCTTY)
        plans = emu._unplug_plans()
        emu._send_imu(0.025, 0.0)  # samples at 0, 10, 20 ms
        assert len(os.read(fd, adis.DATA_FRAME_LEN + 10)) == adis.DATA_FRAME_LEN + 10
        emu.adis.handle(adis.encode_write(adis.REG_SMPL_PRD, 7))  # the host's rate, lost at power-off
        emu._unplug_step(plans, 0.05)
        c = emu.adis.counts
        assert c.unplugs == [{"t_s": 0.05, "in_flight": 2, "before_start": 0}]
        assert c.sessions[0]["sent"] == 3 and c.sessions[0]["in_flight"] == 2
        emu._send_imu(0.15, 0.0)  # unplugged: no frames
        assert c.frames_sent == 3
        emu._unplug_step(plans, 0.155)  # replugged: power-on registers, streaming
        assert emu.adis.rate_hz == pytest.approx(100.0, rel=0.03)
        emu._send_imu(0.2, 0.0)
        emu._update_report(0.2)
        n_before = c.unplugs[0]["before_start"]
        assert n_before >= 4 and c.sessions[0]["sent"] == 3 and c.never_read == 2 + n_before
        emu.adis.handle(adis.encode_command(adis.CMD_START))
        emu._send_imu(0.25, 0.0)
        assert c.sessions[1]["sent"] >= 4 and c.unplugs[0]["before_start"] == n_before
    finally:
        if fd >= 0:
            os.close(fd)
        emu.close()


def test_unplugged_port_takes_its_link_away(tmp_path):
    # as udev removes a USB device's names: a host retrying the link while the device is away
    # must not open whatever took over the freed pty number
    link = str(tmp_path / "imu")
    p = PtyEndpoint("imu", link)
    try:
        assert os.readlink(link) == p.path
        p.close()
        assert not os.path.lexists(link)
        p.open()
        assert os.readlink(link) == p.path
    finally:
        p.close()


def test_static_script_is_at_rest_with_earth_rate():
    s = static_script(2.0, IMU, seed=1, noise=False)
    g = np.linalg.norm(s.f_imu_mps2, axis=1)
    assert np.allclose(g, 9.8137, atol=2e-3)  # Somigliana gravity at 53.8° N, 130 m
    assert np.allclose(np.linalg.norm(s.omega_imu_rps, axis=1), 7.292115e-5, rtol=1e-6)


@pytest.mark.parametrize("args, msg", [
    (["--sim", "static", "--fault-bitflip-rate", "2"], "probability in [0, 1]"),
    (["--log", "/nonexistent/x.mcap"], "/nonexistent/x.mcap"),
    (["--sim", "static", "--fault-reopen-at", "soon"], "--fault-reopen-at"),
    (["--sim", "static", "--imu-rate-hz", "0"], "--imu-rate-hz"),
])
def test_emulate_bad_input_is_one_clear_error(args, msg, capsys):
    from ins.cli.emulate import main

    assert main(args) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err


@pytest.mark.parametrize("args, msg", [
    (["--imu", "/dev/nonexistent-imu", "--gps", "/dev/nonexistent-gps", "--record", "{tmp}/x.mcap"],
     ": cannot open serial port"),  # whichever reader tries first: both ports are missing
    (["--imu", "a", "--gps", "b", "--viewer", "bogus"], "--viewer: unknown mode"),
    (["--imu", "a", "--gps", "b", "--duration", "-1"], "--duration must be > 0"),
])
def test_run_bad_input_is_one_clear_error(tmp_path, args, msg, capsys):
    from ins.cli.run import main

    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err


def test_run_port_that_cannot_be_opened_is_a_clear_error(tmp_path, capsys):
    """A path that exists but is no serial port ends the run with one message naming it, and no
    log: it is made only once both devices answered (a failed start-up leaves nothing behind)."""
    from ins.cli.run import main

    bogus = tmp_path / "not-a-tty"
    bogus.write_text("x")
    assert main(["--imu", str(bogus), "--gps", str(bogus), "--record", str(tmp_path / "x.mcap"),
                 "--duration", "5", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not-a-tty" in err and "Traceback" not in err
    assert not (tmp_path / "x.mcap").exists()


def test_emulate_creates_a_missing_link_dir(tmp_path):
    from ins.cli.emulate import _make_link_dir
    from ins.errors import InputError

    d = tmp_path / "a" / "dev"
    _make_link_dir(str(d))
    assert d.is_dir()
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(InputError, match="not a folder|cannot create"):
        _make_link_dir(str(f))


def test_plays_a_log_at_real_rate_on_the_grid(tmp_path):
    """--log: a recorded log's samples and fixes come out at real rate, shifted by whole
    seconds to now (fixes stay on the GPS-second grid)."""
    import threading
    import time

    from drivers.emulator import Emulator
    from ins.sim.emulation import log_script
    from ins.log import LogWriter
    from ins.types import GnssFix, ImuBatch

    n, rate = 400, 100.0
    t = 1_300_000_000.25 + np.arange(n) / rate
    b = ImuBatch.from_rates(t, np.tile([0.01, -0.02, 0.03], (n, 1)), np.tile([0.1, 0.2, -9.8], (n, 1)))
    path = tmp_path / "in.mcap"
    with LogWriter(path) as w:
        w.write_imu(b)
        for k in range(1, 4):
            w.write_fix(GnssFix(t_s=1_300_000_000.0 + k, lat_rad=0.9, lon_rad=0.3, h_m=50.0,
                                v_ned_mps=np.zeros(3), h_acc_m=1.0, v_acc_m=2.0, s_acc_mps=0.1, num_sv=8))
    s = log_script(str(path))
    assert s.t0_gps_s == pytest.approx(t[0]) and len(s.fix_t_s) == 3
    emu = Emulator(s, IMU, imu_rate_hz=rate, gnss_rate_hz=1.0, duration_s=3.0)
    fd = os.open(emu.imu_port.path, os.O_RDWR | os.O_NOCTTY)
    gfd = os.open(emu.gps_port.path, os.O_RDWR | os.O_NOCTTY)
    th = threading.Thread(target=emu.run)
    th.start()
    dec, fr, asm = adis.AdisDecoder(IMU), UbxFramer(), UbxEpochAssembler()
    frames, fixes = [], []
    os.set_blocking(fd, False)
    os.set_blocking(gfd, False)
    t_end = time.monotonic() + 3.5
    while time.monotonic() < t_end:
        for f, sink in ((fd, "imu"), (gfd, "gps")):
            try:
                data = os.read(f, 65536)
            except BlockingIOError:
                continue
            if sink == "imu":
                frames += dec.feed(data, time.monotonic())
            else:
                for u in fr.feed(data):
                    fixes += asm.feed(u, 0.0)
        time.sleep(0.01)
    th.join()
    os.close(fd)
    os.close(gfd)
    emu.close()
    # 3 s at 100 /s, played in real time (± the 0.2-1.2 s start-up phase alignment)
    assert 180 <= len(frames) <= 301
    host = np.array([f.host_time_s for f in frames])
    assert (host[-1] - host[0]) == pytest.approx((len(frames) - 1) / rate, abs=0.1)
    rates = adis.frames_to_batch(frames, IMU).omega_ib_b_rps
    assert np.allclose(rates.mean(axis=0), [0.01, -0.02, 0.03], atol=1.3e-3)  # one LSB is 1.28e-3 rad/s
    assert fixes and all(abs(f.t_s - round(f.t_s)) < 1e-6 for f in fixes)
    assert abs(emu.report.script_shift_s - (emu.report.t_start_gps_s)) < 1e-9


@pytest.mark.parametrize("utc,leap", [("2010-06-01T12:00:00", 15), ("2025-07-08T10:00:00", 18)])
def test_emulated_timegps_says_the_leap_seconds_of_its_date(utc, leap):
    import datetime as dt

    from gnss.leapseconds import unix_s_to_gps_s

    t = float(unix_s_to_gps_s(dt.datetime.fromisoformat(utc).replace(tzinfo=dt.timezone.utc).timestamp()))
    asm, fr = UbxEpochAssembler(), UbxFramer()
    for m in UbloxEmulator(rate_hz=1.0).epoch(t, (0.9, 0.35, 130.0), np.zeros(3), (1.5, 2.5, 0.1), 9, 3, True, 30.0):
        asm.feed_many(fr.feed(m))
    assert asm.leap_s == leap
