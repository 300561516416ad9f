"""tools/bench_peers.py: the bundled drive in KF-GINS's input formats (no KF-GINS needed), and the
command's exits: a skipped KF-GINS side said loudly, a stand-in binary timed, bad arguments exit 2."""
import importlib.util
import json
import math
import os
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from gnss.gpstime import SECONDS_PER_WEEK
from ins.config import mounting, noise_model
from ins.replay import load_log

REPO = Path(__file__).resolve().parents[1]
LOG = REPO / "examples" / "drive-0708.mcap"
_spec = importlib.util.spec_from_file_location("bench_peers", REPO / "tools" / "bench_peers.py")
bench = importlib.util.module_from_spec(_spec)
sys.modules["bench_peers"] = bench  # its dataclass looks its module up by name
_spec.loader.exec_module(bench)

#: what KF-GINS's src/kf_gins.cpp reads with .as<...>() and ends the run without
KFGINS_KEYS = ["imupath", "gnsspath", "outputpath", "imudatalen", "imudatarate", "starttime", "endtime",
               "initpos", "initvel", "initatt", "initgyrbias", "initaccbias", "initgyrscale", "initaccscale",
               "initposstd", "initvelstd", "initattstd", "imunoise", "antlever"]
IMUNOISE_KEYS = ["arw", "vrw", "gbstd", "abstd", "gsstd", "asstd", "corrtime"]


# --- a tiny reader of the YAML subset the tool writes (scalars, flow lists, one level nested) ---
def _uncomment(line: str) -> str:
    q = False
    for i, c in enumerate(line):
        if c == '"' and (i == 0 or line[i - 1] != "\\"):
            q = not q
        elif c == "#" and not q and (i == 0 or line[i - 1] in " \t"):
            return line[:i]
    return line


def _scalar(s: str):
    s = s.strip()
    if s.startswith('"'):
        return json.loads(s)
    if s.startswith("["):
        inner = s.strip("[] ")
        return [_scalar(x) for x in inner.split(",")] if inner else []
    return int(s) if re.fullmatch(r"[-+]?\d+", s) else float(s)


def tiny_yaml(text: str) -> dict:
    out: dict = {}
    block = None
    for raw in text.splitlines():
        line = _uncomment(raw).rstrip()
        if not line.strip():
            continue
        key, sep, val = line.strip().partition(":")
        assert sep, f"not a key: value line: {raw!r}"
        if line[0] in " \t":
            assert block is not None, f"indented line outside a mapping: {raw!r}"
            block[key] = _scalar(val)
        elif val.strip():
            out[key], block = _scalar(val), None
        else:
            out[key] = block = {}
    return out


@pytest.fixture(scope="module")
def drive():
    return load_log(LOG)


@pytest.fixture(scope="module")
def conv(tmp_path_factory):
    return bench.convert(LOG, tmp_path_factory.mktemp("kfgins"))


def test_imu_and_gnss_files_hold_the_log(conv, drive):
    m = mounting(drive.profiles["mounting"])
    imu = np.loadtxt(conv.imu_path)
    gnss = np.loadtxt(conv.gnss_path)
    assert imu.shape == (len(drive.imu), 7) and conv.n_imu == len(drive.imu) == 54860
    usable = [f for f in drive.fixes if f.usable]
    assert gnss.shape == (len(usable), 7) and len(usable) == len(drive.fixes) == 2197
    sow = imu[:, 0]
    assert np.all(np.diff(sow) > 0) and np.all(np.diff(gnss[:, 0]) > 0)
    # GPS time: the IMU clock moved by the mounting's time offset (−0.25 s on this drive)
    assert m.imu_time_offset_s == -0.25
    assert abs(sow[0] - (drive.imu.t_s[0] + m.imu_time_offset_s) % SECONDS_PER_WEEK) < 1e-6
    assert abs(gnss[0, 0] - drive.fixes[0].t_s % SECONDS_PER_WEEK) < 1e-6
    # KF-GINS takes dt from consecutive rows: they are the log's intervals (1 µs printing)
    np.testing.assert_allclose(np.diff(sow), drive.imu.dt_s[1:], atol=2e-6)
    # the first second: increments / dt average to the log's rates rotated into body FRD
    k = drive.imu.t_s < drive.imu.t_s[0] + 1.0
    dt = drive.imu.dt_s[k][:, None]
    for cols, rate in ((slice(4, 7), drive.imu.f_ib_b_mps2), (slice(1, 4), drive.imu.omega_ib_b_rps)):
        got, want = np.mean(imu[k, cols] / dt, axis=0), np.mean(rate[k] @ m.C_b_imu.T, axis=0)
        assert np.linalg.norm(got - want) <= 1e-9 * np.linalg.norm(want)
    f0 = np.mean(imu[k, 4:7] / dt, axis=0)
    assert abs(np.linalg.norm(f0) - 9.8) < 0.2 and f0[2] < -9.7  # body down is down at rest (9.93: this MEMS)
    fx = drive.fixes[0]
    np.testing.assert_allclose(gnss[0, 1:4], [math.degrees(fx.lat_rad), math.degrees(fx.lon_rad), fx.h_m],
                               atol=1e-8)
    np.testing.assert_allclose(gnss[0, 4:7], np.sqrt(np.diag(fx.pos_cov())), atol=1e-4)


def test_yaml_has_what_kfgins_reads_in_its_units(conv, drive):
    text = conv.config_path.read_text()
    cfg = tiny_yaml(text)
    try:
        from ruamel.yaml import YAML  # the venv has it through rosbags (the test extra)
    except ImportError:
        pass
    else:
        assert YAML(typ="safe").load(text) == cfg
    assert list(bench.REQUIRED_KEYS) == KFGINS_KEYS and list(bench.IMUNOISE_KEYS) == IMUNOISE_KEYS
    assert set(KFGINS_KEYS) <= set(cfg) and set(IMUNOISE_KEYS) <= set(cfg["imunoise"])
    for k in KFGINS_KEYS:
        if k not in ("imupath", "gnsspath", "outputpath", "imudatalen", "imudatarate", "starttime",
                     "endtime", "imunoise"):
            assert len(cfg[k]) == 3 and all(math.isfinite(x) for x in cfg[k]), k
    assert Path(cfg["imupath"]) == conv.imu_path and Path(cfg["gnsspath"]) == conv.gnss_path
    assert Path(cfg["outputpath"]).is_dir()
    assert cfg["imudatalen"] == 7 and cfg["imudatarate"] == 100 and cfg["endtime"] == -1
    first_row = conv.imu_path.open().readline().split()
    assert cfg["starttime"] == float(first_row[0])  # KF-GINS refuses a start before its first row
    assert cfg["antlever"] == [0.0, -0.05, 0.0]
    # noise: the IMU profile's per-axis values seen on the body axes, in KF-GINS's units
    nm = noise_model(drive.profiles["imu"])
    C = mounting(drive.profiles["mounting"]).C_b_imu
    body = lambda s: np.sqrt(np.diag(C @ np.diag(np.asarray(s) ** 2) @ C.T))  # noqa: E731
    n = cfg["imunoise"]
    np.testing.assert_allclose(n["arw"], body(nm.gyro_arw_rad_sqrt_s) * 180 / math.pi * 60, rtol=1e-12)
    np.testing.assert_allclose(n["vrw"], body(nm.accel_vrw_mps_sqrt_s) * 60, rtol=1e-12)
    np.testing.assert_allclose(n["gbstd"], [10.0] * 3, rtol=1e-12)  # deg/h: the profile's 10 °/h
    np.testing.assert_allclose(n["abstd"], [0.2 * 980.665] * 3, rtol=1e-12)  # mGal: 0.2 mg
    assert n["corrtime"] == pytest.approx(300.0 / 3600.0) and n["gsstd"] == n["asstd"] == [0.0] * 3
    # initial state: the IMU point 5 cm from the first fix's antenna, level, at rest
    fx = drive.fixes[0]
    lat, lon, h = cfg["initpos"]
    d_n = math.radians(lat) - fx.lat_rad
    d_e = (math.radians(lon) - fx.lon_rad) * math.cos(fx.lat_rad)
    assert math.hypot(d_n, d_e) * 6.37e6 == pytest.approx(0.05, abs=0.01) and abs(h - fx.h_m) < 0.02
    assert np.linalg.norm(cfg["initvel"]) < 0.05
    roll, pitch, yaw = cfg["initatt"]
    assert abs(roll + 1.17) < 0.05 and abs(pitch + 0.04) < 0.05 and -180 <= yaw <= 180
    assert all(0 < s < 2.0 for s in cfg["initattstd"]) and all(s > 0 for s in cfg["initposstd"])


def _fake_self(monkeypatch):
    """This project's side made cheap: a trivial child for the replay, a fixed filter time."""
    monkeypatch.setattr(bench, "self_command", lambda log, out: ([sys.executable, "-c", "pass"], None))
    monkeypatch.setattr(bench, "time_filter", lambda log, repeat: {"filter_cpu": 0.3, "filter_wall": 0.3,
                                                                    "n_imu": 54860})


def test_without_kfgins_the_skip_is_loud_and_exit_0(tmp_path, monkeypatch, capsys):
    _fake_self(monkeypatch)
    for extra, why in (([], "no --kfgins PATH given"), (["--kfgins", str(tmp_path / "nope")], "no such file")):
        out = tmp_path / f"o{len(extra)}"
        assert bench.main(["--out", str(out), *extra]) == 0
        o, e = capsys.readouterr()
        assert "KF-GINS SIDE SKIPPED" in e and why in e
        assert "KF-GINS SIDE SKIPPED" in o and "KF-GINS SIDE SKIPPED" in (out / "report.txt").read_text()
        assert "git clone" in bench.__doc__ and "cmake" in bench.__doc__ and "make" in bench.__doc__
        assert "this project, whole process" in o and "filter only" in o
        assert (out / "imu.txt").is_file() and (out / "gnss.txt").is_file() and (out / "kf-gins.yaml").is_file()


def test_a_kfgins_binary_is_timed_beside_this_project(tmp_path, monkeypatch, capsys):
    _fake_self(monkeypatch)
    fake = tmp_path / "KF-GINS"
    fake.write_text("#!/bin/sh\n"
                    "out=$(sed -n 's/^outputpath: \"\\(.*\\)\".*/\\1/p' \"$1\")\n"
                    "printf '0 1\\n0 2\\n' > \"$out/KF_GINS_Navresult.nav\"\n"
                    "echo 'Cost 0.0421 s in total'\n")
    fake.chmod(0o755)
    assert bench.main(["--out", str(tmp_path / "o"), "--kfgins", str(fake)]) == 0
    o, e = capsys.readouterr()
    assert "SKIPPED" not in o + e
    assert "KF-GINS, whole process" in o and "(2 epochs in its result)" in o
    assert re.search(r"ratio, whole processes: this project / KF-GINS = [0-9.]+×", o)
    assert 'prints "Cost 0.0421 s in total"' in o and "cannot be split out" in o
    assert f"$ {fake} {tmp_path / 'o' / 'kf-gins.yaml'}" in o and "load average before" in o


def test_bad_arguments_exit_2_in_one_sentence(tmp_path, capsys):
    plain = tmp_path / "not-exec"
    plain.write_text("")
    for argv in ([str(tmp_path / "none.mcap")], ["--kfgins", str(plain)], ["--kfgins", str(tmp_path)],
                 ["--repeat", "2"]):
        assert bench.main(["--out", str(tmp_path / "o"), *argv]) == 2, argv
        e = capsys.readouterr().err.strip()
        assert e.startswith("bench_peers: ") and e.endswith(".") and "\n" not in e, e
    assert not (tmp_path / "o").exists()  # nothing written before the arguments are checked


def test_a_truth_with_attitude_gives_the_initial_state(drive):
    from dataclasses import replace

    from ins.types import SolutionBatch

    m = mounting(drive.profiles["mounting"])
    imu_g = bench._imu_on_gps_time(drive.imu, m.imu_time_offset_s, [])
    t0 = float(imu_g.t_s[0])
    rpy = np.radians([[0.0, 0.0, 0.0], [1.5, -2.0, 123.0], [0.0, 0.0, 0.0]])
    truth = SolutionBatch(t_s=np.array([t0 - 1.0, t0 + 0.004, t0 + 1.0]), lat_rad=np.full(3, 0.7),
                          lon_rad=np.full(3, -1.8), h_m=np.full(3, 1600.0), v_ned_mps=np.ones((3, 3)), rpy_rad=rpy)
    init = bench.initial_state(replace(drive, truth=truth), m, imu_g, noise_model(drive.profiles["imu"]), None)
    assert init["lat_rad"] == 0.7 and init["lon_rad"] == -1.8 and init["h_m"] == 1600.0
    np.testing.assert_allclose(init["rpy_rad"], rpy[1], atol=1e-12)
    np.testing.assert_allclose(init["v_ned_mps"], [1.0, 1.0, 1.0])
    assert any("/truth" in n for n in init["notes"]) and np.all(init["att_sigma_rad"] > 0)
