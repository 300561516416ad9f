"""UBX epochs → GnssFix: the LEA-6T message set, NAV-PVT, validity, and the gpsd reference."""
import datetime as dt
import json
import math
from collections import defaultdict

import numpy as np
import pytest

from gnss.gpstime import SECONDS_PER_WEEK, gpst_datetime_to_gps_s
from gnss.ubx_decode import UbxEpochAssembler, decode_bytes, decode_file
from gnss.ubx_encode import LEA6_SET, encode_epoch
from gnss.ubx_framing import UbxFramer, ubx_frame
from ins.errors import InputError
from ins.types import FIX_2D, FIX_3D, GnssFix
from conftest import SHARED_DATA, shared_file

EARTH_R_M = 6.371e6
GPSD = sorted(p.name for p in (SHARED_DATA / "ubx" / "gpsd").glob("*.log")) if SHARED_DATA.exists() else []


def make_fix(t_s, valid=True, fix_type=FIX_3D, v=(1.5, -2.3, 0.12)):
    return GnssFix(t_s=t_s, lat_rad=math.radians(53.4506691), lon_rad=math.radians(-2.2402964), h_m=75.699,
                   v_ned_mps=np.array(v), h_acc_m=1.5, v_acc_m=2.5, s_acc_mps=0.35, fix_type=fix_type,
                   num_sv=9, valid=valid)


T0 = 2300 * SECONDS_PER_WEEK + 345600.25


def test_lea6_epoch_fields_in_si():
    fx, st = decode_bytes(encode_epoch(make_fix(T0)) + encode_epoch(make_fix(T0 + 1)))
    assert len(fx) == 2 and st["decode"]["parse_errors"] == 0
    f = fx[0]
    # on the wire: 1e-7 ° (≈ 1 cm), mm heights/accuracies, cm/s velocity: decode to that resolution
    assert f.lat_rad == pytest.approx(math.radians(53.4506691), abs=math.radians(0.6e-7))
    assert f.lon_rad == pytest.approx(math.radians(-2.2402964), abs=math.radians(0.6e-7))
    assert f.h_m == pytest.approx(75.699, abs=5e-4)
    np.testing.assert_allclose(f.v_ned_mps, [1.5, -2.3, 0.12], atol=5e-3)
    assert (f.h_acc_m, f.v_acc_m) == pytest.approx((1.5, 2.5), abs=5e-4)
    assert f.s_acc_mps == pytest.approx(0.35, abs=5e-3)
    assert f.gps_week == 2300 and f.tow_s == pytest.approx(345600.25, abs=1e-9)
    assert f.t_s == pytest.approx(T0, abs=1e-6) and f.num_sv == 9 and f.fix_type == FIX_3D
    assert f.valid and f.usable and f.source == "ubx"


def test_fix_from_nav_sol_alone_matches_posllh():
    """Without NAV-POSLLH/VELNED the ECEF position and velocity of NAV-SOL are converted: the
    same point to the cm rounding of the ECEF fields."""
    f_full = decode_bytes(encode_epoch(make_fix(T0)))[0][0]
    f_sol = decode_bytes(encode_epoch(make_fix(T0), messages=("NAV-SOL", "NAV-TIMEGPS")))[0][0]
    dn = (f_sol.lat_rad - f_full.lat_rad) * EARTH_R_M
    de = (f_sol.lon_rad - f_full.lon_rad) * EARTH_R_M * math.cos(f_full.lat_rad)
    assert math.hypot(dn, de) < 0.02 and abs(f_sol.h_m - f_full.h_m) < 0.02  # ECEF in cm: ≤ 1.5 cm
    np.testing.assert_allclose(f_sol.v_ned_mps, f_full.v_ned_mps, atol=0.015)


@pytest.mark.parametrize("fix_type,valid", [(FIX_2D, True), (FIX_3D, False), (0, False)])
def test_invalid_fixes_kept_but_not_usable(fix_type, valid):
    fx, st = decode_bytes(encode_epoch(make_fix(T0, valid=valid, fix_type=fix_type)))
    (f,) = fx
    assert not f.valid and not f.usable and f.fix_type == fix_type
    assert st["decode"]["invalid_fixes"] == 1


def test_epoch_emitted_when_complete_not_one_epoch_late():
    """Live latency: with the configured message set known, a fix comes out with the epoch's
    last message, not when the next epoch begins."""
    asm = UbxEpochAssembler(expected=LEA6_SET)
    fr = UbxFramer()
    frames = fr.feed(encode_epoch(make_fix(T0)))
    out = [asm.feed(f, host_time_s=100.0 + i * 0.01) for i, f in enumerate(frames)]
    assert [len(o) for o in out] == [0, 0, 0, 0, 1]
    assert out[-1][0].device_time_s == 100.0  # host time of the epoch's first message
    # learnt, without being told: the second epoch is emitted on its own last message
    asm2 = UbxEpochAssembler()
    f2 = fr.feed(encode_epoch(make_fix(T0)) + encode_epoch(make_fix(T0 + 1)))
    counts = [len(asm2.feed(f)) for f in f2]
    assert counts == [0, 0, 0, 0, 0, 1, 0, 0, 0, 1]


def test_the_configured_set_told_after_construction_emits_the_first_epoch_complete():
    # ins-run learns the set from the receiver's CFG-MSG acknowledgements after it has opened
    # the port: the first epoch then comes out with its own last message, not a period later
    asm, fr = UbxEpochAssembler(), UbxFramer()
    asm.expect(LEA6_SET)
    counts = [len(asm.feed(f)) for f in fr.feed(encode_epoch(make_fix(T0)))]
    assert counts == [0, 0, 0, 0, 1]


def test_negative_ftow_at_week_start():
    # 0.2 ms before the week rollover, rounded to iTOW = 0 of the next week with fTOW < 0
    t = 2301 * SECONDS_PER_WEEK - 0.0002
    f = decode_bytes(encode_epoch(make_fix(t)))[0][0]
    assert f.t_s == pytest.approx(t, abs=1e-8)


def test_nav_pvt_epoch_and_week_from_utc():
    """MIXED.log (a u-blox M8/M9 sending both NAV-SOL and NAV-PVT): one fix per epoch, and the
    first PVT-only fixes of MIXED3 get their GPS week from the UTC date."""
    fx, st = decode_file(shared_file("ubx/pyubx2/pygpsdata-MIXED.log"))
    itows = [round(f.tow_s) for f in fx]
    assert len(itows) == len(set(itows)) == 39  # 38 s at 1 Hz: 39 epochs
    assert all(f.valid for f in fx) and all(f.gps_week == 2128 for f in fx)
    assert np.all(np.diff([f.t_s for f in fx]) == pytest.approx(1.0, abs=1e-3))
    fx3, _ = decode_file(shared_file("ubx/pyubx2/pygpsdata-MIXED3.log"))
    # 2022-01-18 08:02:47 UTC is GPS week 2193; iTOW gives the seconds
    assert [f.gps_week for f in fx3] == [2193] * 3
    assert fx3[0].t_s == pytest.approx(gpst_datetime_to_gps_s(dt.datetime(2022, 1, 18, 8, 2, 47)) + 18, abs=0.01)


def test_missing_file_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="nope.ubx"):
        decode_file(tmp_path / "nope.ubx")


def test_unparseable_payload_is_counted_not_raised():
    # a NAV-SOL frame with a good checksum but a payload pyubx2 cannot read (wrong size is caught
    # by the framer, so build a valid-length frame of a class pyubx2 maps differently)
    weird = ubx_frame(0x01, 0x06, bytes(52))  # all zero: week 0, iTOW 0: must not raise
    fx, st = decode_bytes(weird)
    assert st["decode"]["parse_errors"] == 0 and len(fx) == 1 and not fx[0].valid  # gpsFix 0


def _gpsd_tpv(path):
    tpv = defaultdict(list)
    for line in path.read_text(errors="replace").splitlines():
        if not line.startswith("{"):
            continue
        j = json.loads(line)
        if j.get("class") != "TPV" or "lat" not in j or "time" not in j:
            continue
        t = dt.datetime.fromisoformat(j["time"].replace("Z", "+00:00"))
        g = gpst_datetime_to_gps_s(t) + j.get("leapseconds", 18)
        tpv[round(g % SECONDS_PER_WEEK, 3)].append(j)
    return tpv


#: Files whose TPV at some of our epochs is not the NAV solution we decode: gpsd reports the
#: 10 Hz HNR-PVT / sensor-fused output there (neo-m8u-hnr, neo-m8l), off by 9-13 cm.
KNOWN_OTHER_SOURCE = {"ublox-neo-m8u-hnr.log": 1, "ublox-neo-m8l.log": 1}


@pytest.mark.parametrize("name", GPSD)
def test_positions_equal_gpsd_tpv(name):
    """Where gpsd's .chk has a TPV at one of our fix times, one of its TPVs there equals our
    fix: horizontally within 2 cm (UBX 1e-7 ° ≈ 1.1 cm, NAV-SOL ECEF in cm), vertically within
    2 cm of a mm-resolution altHAE, or 10 cm where gpsd took it from NMEA (0.1 m altitude and 0.1 m
    geoid separation, each rounded)."""
    log = shared_file(f"ubx/gpsd/{name}")
    fx, _ = decode_file(log)
    tpv = _gpsd_tpv(log.with_name(log.name + ".chk"))
    matched = bad = 0
    for f in fx:
        cands = tpv.get(round(f.tow_s, 3))
        if not cands:
            continue
        matched += 1

        def err(j):
            dn = (math.radians(j["lat"]) - f.lat_rad) * EARTH_R_M
            de = (math.radians(j["lon"]) - f.lon_rad) * EARTH_R_M * math.cos(f.lat_rad)
            return math.hypot(dn, de)

        j = min(cands, key=err)
        alt = j.get("altHAE", j.get("alt"))
        coarse = alt is not None and abs(alt * 10 - round(alt * 10)) < 1e-6  # printed to 0.1 m: NMEA
        ok = err(j) <= 0.02 and (alt is None or abs(f.h_m - alt) <= (0.10 if coarse else 0.02))
        bad += not ok
    assert matched >= 1
    assert bad <= KNOWN_OTHER_SOURCE.get(name, 0), f"{bad} of {matched} epochs differ from gpsd"


def test_gpsd_reference_total():
    """Across the 19 gpsd captures at least 800 epochs are compared (836 on this data): not a
    vacuous pass."""
    total = 0
    for name in GPSD:
        log = shared_file(f"ubx/gpsd/{name}")
        fx, _ = decode_file(log)
        tpv = _gpsd_tpv(log.with_name(log.name + ".chk"))
        total += sum(1 for f in fx if round(f.tow_s, 3) in tpv)
    if not GPSD:
        pytest.skip("shared gpsd data absent")
    assert total >= 800


def test_not_a_ubx_file_is_an_input_error(tmp_path):
    txt = tmp_path / "notes.txt"
    txt.write_text("lat,lon\n53.1,-2.2\n" * 20)
    with pytest.raises(InputError, match=r"notes\.txt: no UBX frame found: none in its 360 bytes"):
        decode_file(txt)
    empty = tmp_path / "empty.ubx"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="empty.ubx: no UBX frame found: it is empty"):
        decode_file(empty)
    assert decode_file(empty, require_frames=False)[0] == []


def test_module_cli(tmp_path, capsys):
    from gnss.ubx_decode import main

    assert main([str(shared_file("ubx/pyubx2/pygpsdata-MIXED3BADCK.log"))]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["fixes"] == 1 and out["framing"]["checksum_errors"] == 1 and out["discards"][0][0] == 230
    bad = tmp_path / "x.txt"
    bad.write_text("hello")
    assert main([str(bad)]) == 2
    assert "x.txt: no UBX frame found" in capsys.readouterr().err


@pytest.mark.parametrize("utc,leap", [("2010-06-01T12:00:00", 15), ("2016-12-31T23:59:00", 17),
                                      ("2017-01-01T00:01:00", 18), ("2025-07-08T10:00:00", 18)])
def test_timegps_leap_seconds_follow_the_dated_table(utc, leap):
    """encode_epoch's NAV-TIMEGPS says GPS − UTC of the fix's date (gnss.leapseconds), not 18
    whatever the date: the decoder reads it back."""
    from gnss.leapseconds import unix_s_to_gps_s

    t = float(unix_s_to_gps_s(dt.datetime.fromisoformat(utc).replace(tzinfo=dt.timezone.utc).timestamp()))
    asm = UbxEpochAssembler()
    asm.feed_many(UbxFramer().feed(encode_epoch(make_fix(t))))
    assert asm.leap_s == leap
