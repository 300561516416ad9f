"""`ins-allan` end to end: outputs (contract names and keys), CSV and MCAP input, sessions, and
every bad-input case named by file and row."""
import json
import math

import numpy as np
import pytest

from ins.cli.allan import main
from ins.config import NOISE_KEYS, load_profile, noise_model
from ins.imu_csv import write_imu_csv
from ins.sim.imu_errors import flicker, white
from ins.types import ImuBatch

D2R = math.pi / 180.0
FS = 50.0
N_G = 0.5 * D2R / 60  # rad/√s: a quiet gyro, so the floor shows well inside 30 min
B_G = 0.013 * D2R  # rad/s
N_A = 0.25 / 60  # m/s/√s
B_A = 0.3e-3 * 9.80665  # m/s²


def _record(n=90_000, seed=1, t0=1000.0):
    """30 min at 50 Hz, all six axes: white + flicker at the paper's levels, accel z at −g."""
    rng = np.random.default_rng(seed)
    g = white(n, FS, np.full(3, N_G), rng) + flicker(n, FS, np.full(3, B_G), rng)
    a = white(n, FS, np.full(3, N_A), rng) + flicker(n, FS, np.full(3, B_A), rng)
    a[:, 2] -= 9.80665
    t = t0 + np.arange(n) / FS
    return ImuBatch.from_rates(t, g, a)


@pytest.fixture(scope="module")
def csv_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("allan")
    p = d / "static.csv"
    write_imu_csv(p, _record())
    out = d / "out"
    assert main([str(p), "--out", str(out), "-q"]) == 0
    return p, out


def test_outputs_and_json_contract(csv_run):
    _, out = csv_run
    for f in ("allan.json", "noise.toml", "imu.yaml", "allan.png", "report.md"):
        assert (out / f).stat().st_size > 0, f
    j = json.loads((out / "allan.json").read_text())
    assert j["tau_cap_s"] == pytest.approx(180.0)  # T/10 of 30 min, stated in the output
    for c in ("gx", "gy", "gz", "ax", "ay", "az"):
        ch = j[c]
        n = len(ch["tau_s"])
        assert n > 30 and len(ch["adev"]) == len(ch["adev_lo"]) == len(ch["adev_hi"]) == n
        assert all(lo < a < hi for lo, a, hi in zip(ch["adev_lo"], ch["adev"], ch["adev_hi"]))
        fit = ch["fit"]
        for k in ("white", "bias_instability", "rate_random_walk", "quantization"):
            assert k in fit
    # SI values: gyro white within 5 % (it dominates only from the fit's 0.2 s start to ~1 s,
    # where the floor takes over), accel white 3 % (dominant to ~5 s, EDF ≥ 1e4), B within 15 %
    # (floor from ~2 s to 180 s, EDF 30–800).
    assert j["gx"]["fit"]["white"] == pytest.approx(N_G, rel=0.05)
    assert j["az"]["fit"]["white"] == pytest.approx(N_A, rel=0.03)
    assert j["gy"]["fit"]["bias_instability"] == pytest.approx(B_G, rel=0.15)
    assert j["gx"]["fit"]["rate_random_walk"] is None  # none simulated, 30 min: not identifiable


def test_noise_profile_feeds_the_filter(csv_run):
    _, out = csv_run
    prof = load_profile(out / "noise.toml", "imu")
    assert set(prof.data["noise"]) <= set(NOISE_KEYS)
    nm = noise_model(prof)  # exactly what the filter and the simulator read
    np.testing.assert_allclose(nm.gyro_arw_rad_sqrt_s, N_G, rtol=0.05)
    np.testing.assert_allclose(nm.accel_vrw_mps_sqrt_s, N_A, rtol=0.03)
    assert np.all(nm.gyro_bias_tau_s > 0) and np.all(nm.accel_bias_tau_s > 0)
    assert "1.89" in prof.get("noise.method") and "static.csv" in prof.get("noise.source")


def test_kalibr_yaml_units(csv_run):
    _, out = csv_run
    kv = {}
    for line in (out / "imu.yaml").read_text().splitlines():
        if line and not line.startswith("#"):
            k, v = line.split(":", 1)
            kv[k.strip()] = v.split("#")[0].strip()
    assert kv["rostopic"] == "/imu" and float(kv["update_rate"]) == pytest.approx(FS)
    # Kalibr wants continuous-time densities: rad/s/√Hz and m/s²/√Hz, i.e. N itself (worst axis).
    assert float(kv["gyroscope_noise_density"]) == pytest.approx(N_G, rel=0.06)
    assert float(kv["accelerometer_noise_density"]) == pytest.approx(N_A, rel=0.05)
    assert 0 < float(kv["gyroscope_random_walk"]) < 1e-3


def test_report_in_navigation_units(csv_run):
    _, out = csv_run
    md = (out / "report.md").read_text()
    assert "°/√h" in md and "m/s/√h" in md and "°/h" in md and "mg" in md
    assert "5.93" in md  # the paper's Table 1 X-gyro ARW beside ours
    row = next(l for l in md.splitlines() if l.startswith("| gx |"))
    arw = float(row.split("|")[2].split("±")[0])  # ARW fit, °/√h
    assert arw == pytest.approx(0.5, rel=0.05)



def test_report_accelerometer_rows(csv_run):
    """The accelerometer table (built by the same row function as the gyro one) in its own
    units: VRW m/s/√h, B mg, the paper's bias converted from m/s² to mg."""
    _, out = csv_run
    md = (out / "report.md").read_text()
    table = md.split("## Accelerometers", 1)[1].split("\n\n")[1]  # up to the blank line after it
    cells = {r.split("|")[1].strip(): [x.strip() for x in r.split("|")[2:-1]] for r in table.splitlines()[2:]}
    assert set(cells) == {"ax", "ay", "az"}
    for c, row in cells.items():
        assert len(row) == 11, c  # eleven columns after the axis name, as in the header
        # simulated N_A = 0.25 m/s/√h: 3 % as in test_outputs_and_json_contract, +1 % for 3 digits
        assert float(row[0].split("±")[0]) == pytest.approx(0.25, rel=0.04), c
        # simulated B_A = 0.3 mg: 15 % as for the gyro B
        assert float(row[4].split("±")[0]) == pytest.approx(0.3, rel=0.15), c
    # the paper's Table 2 X-accelerometer (profile adis16354: VRW 0.23 m/s/√h, bias 0.038 m/s² → 3.87 mg)
    assert cells["ax"][2] == "0.23" and cells["ax"][6] == "3.87"


def test_mcap_input_equals_library(tmp_path):
    from ins import log as log_mod
    rec = _record(20_000, seed=8)
    p = tmp_path / "static.mcap"
    with log_mod.LogWriter(p) as w:
        w.write_imu(rec)
    # 400 s: too short for imu.yaml (exit 1 without --no-kalibr, tests/test_noise_tools.py)
    assert main([str(p), "--out", str(tmp_path / "o"), "-q", "--no-plot", "--no-kalibr"]) == 0
    j = json.loads((tmp_path / "o" / "allan.json").read_text())
    from ins.allan import allan_deviation

    m = np.round(np.array(j["gx"]["tau_s"]) * FS).astype(int)
    ref = allan_deviation(rec.omega_ib_b_rps[:, 0], 1 / FS, m).adev
    # The log stores float64 SI samples: same numbers as the library on the array, up to the
    # summation order of the two paths.
    np.testing.assert_allclose(j["gx"]["adev"], ref, rtol=1e-9)


def test_sessions_analysed_alone_and_pooled(tmp_path):
    p1, p2 = tmp_path / "s1.csv", tmp_path / "s2.csv"
    write_imu_csv(p1, _record(45_000, seed=2))
    write_imu_csv(p2, _record(30_000, seed=3, t0=9e4))
    assert main([str(p1), str(p2), "--out", str(tmp_path / "o"), "-q", "--no-plot", "--no-kalibr"]) == 0
    j = json.loads((tmp_path / "o" / "allan.json").read_text())
    assert [s["inputs"] for s in j["sessions"]] == [[str(p1)], [str(p2)]]
    assert j["n_samples"] == 75_000
    assert j["sessions"][1]["tau_cap_s"] == pytest.approx(60.0)  # its own T/10
    # pooling adds terms: the pooled interval at 1 s is narrower than either session's
    i = j["gx"]["tau_s"].index(1.0)  # the read-off τ is on the grid exactly
    w = lambda d: d["gx"]["adev_hi"][i] / d["gx"]["adev_lo"][i]  # noqa: E731
    assert w(j) < min(w(s) for s in j["sessions"])


def _csv(tmp_path, rows, name="bad.csv"):
    p = tmp_path / name
    p.write_text("t,gx,gy,gz,ax,ay,az\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")
    return p


def test_bad_nan_row(tmp_path, capsys):
    rows = [[i * 0.01, 0, 0, 0, 0, 0, -9.8] for i in range(100)]
    rows[57][2] = "nan"
    assert main([str(_csv(tmp_path, rows)), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.csv: line 59: NaN" in err and "Traceback" not in err


def test_bad_unknown_column(tmp_path, capsys):
    p = tmp_path / "col.csv"
    p.write_text("t,gx,gy,gz,ax,ay,az,temp\n0,0,0,0,0,0,0,25\n")
    assert main([str(p), "--out", str(tmp_path / "o")]) == 2
    assert "col.csv: line 1: unknown column(s) 'temp'" in capsys.readouterr().err


def test_bad_time_gap_is_named_and_split_works(tmp_path, capsys):
    b = _record(20_000)
    keep = np.ones(len(b), dtype=bool)
    keep[12_000:12_050] = False
    p = tmp_path / "gap.csv"
    write_imu_csv(p, b[np.flatnonzero(keep)])
    assert main([str(p), "--out", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "gap.csv: non-uniform sampling: 1 time gap" in err and "line 12002 (50 samples missing)" in err
    assert "--gaps split" in err
    assert main([str(p), "--out", str(tmp_path / "o"), "-q", "--no-plot", "--gaps", "split", "--no-kalibr"]) == 0
    j = json.loads((tmp_path / "o" / "allan.json").read_text())
    assert j["sampling"][0]["segments"] == 2 and j["sampling"][0]["gaps"] == 1
    assert any("non-uniform" in n for n in j["notes"])  # the choice is reported, not silent


def test_bad_record_too_short_for_tau(tmp_path, capsys):
    p = tmp_path / "short.csv"
    write_imu_csv(p, _record(5_000))  # 100 s
    assert main([str(p), "--out", str(tmp_path / "o"), "--tau-max", "600", "-q"]) == 2
    err = capsys.readouterr().err
    assert "short.csv: record of 100 s" in err and "too short for τ = 600 s" in err


def test_missing_file(tmp_path, capsys):
    assert main([str(tmp_path / "nope.csv"), "--out", str(tmp_path / "o")]) == 2
    assert "nope.csv: no such file" in capsys.readouterr().err


def test_dead_channel_is_reported_not_a_traceback(tmp_path, capsys):
    b = _record(10_000)
    b.f_ib_b_mps2[:, 0] = 0.0  # a dead accelerometer axis
    b.f_ib_b_mps2[:, 2] = -9.80665  # and one stuck at a constant
    p = tmp_path / "dead.csv"
    write_imu_csv(p, b)
    assert main([str(p), "--out", str(tmp_path / "o"), "-q", "--no-kalibr"]) == 0
    err = capsys.readouterr().err
    assert "channel ax: fewer than 3 τ with a nonzero Allan deviation" in err and "channel az" in err
    j = json.loads((tmp_path / "o" / "allan.json").read_text())
    assert j["ax"]["fit"]["white"] is None and max(j["az"]["adev"]) == 0.0
    assert j["gx"]["fit"]["white"] == pytest.approx(N_G, rel=0.1)  # the live axes still fitted
    nm = noise_model(load_profile(tmp_path / "o" / "noise.toml", "imu"))
    assert nm.accel_vrw_mps_sqrt_s[0] == 0.0 and nm.accel_vrw_mps_sqrt_s[1] > 0
