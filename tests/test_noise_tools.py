"""The noise tools' guards: units, shocks, the reference profile, poor fits, short records, the
turn-on bias and the `ins-allan` → `ins-align` chain on a real static ADIS16405, start-up."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from conftest import REPO, shared_file
from ins.cli.align import main as align_main
from ins.cli.allan import main
from ins.config import load_profile, noise_model, resolve_profile
from ins.imu_csv import write_imu_csv
from ins.sim.imu_errors import white
from ins.static_checks import accel_looks_like_g, cut_spans, turn_on_bias
from ins.types import ImuBatch

D2R = math.pi / 180.0
G0 = 9.80665
FS = 100.0
N_G = 2.0 * D2R / 60.0  # ADIS16405 datasheet ARW, rad/√s
N_A = 0.2 / 60.0  # ADIS16405 datasheet VRW, m/s/√s
BIAS_G = np.array([0.1, -0.2, 0.05]) * D2R  # rad/s: a MEMS turn-on bias


def _static(n=12_000, seed=4) -> ImuBatch:
    """2 min at 100 Hz: white noise at the ADIS16405's datasheet levels, a gyro bias, −g on z."""
    rng = np.random.default_rng(seed)
    g = white(n, FS, np.full(3, N_G), rng) + BIAS_G
    a = white(n, FS, np.full(3, N_A), rng)
    a[:, 2] -= G0
    return ImuBatch.from_rates(np.arange(n) / FS, g, a)


def _run(tmp_path, batch, *args, name="static.csv"):
    p = tmp_path / name
    write_imu_csv(p, batch)
    out = tmp_path / "out"
    return main([str(p), "--out", str(out), "-q", "--no-plot", *args]), out


# --- 1. units ------------------------------------------------------------------------------
def test_accel_in_g_is_refused_naming_column_unit_and_flag(tmp_path, capsys):
    b = _static()
    b.f_ib_b_mps2[:] /= G0
    rc, out = _run(tmp_path, b)
    err = capsys.readouterr().err
    assert rc == 2
    assert "column az" in err and "look like g" in err and "--accel-unit g" in err
    assert "Traceback" not in err and not (out / "noise.toml").exists()
    # the flag fixes it: VRW back at the simulated level (white noise over 2 min: the fit's
    # N has EDF ≥ 1e3 at short τ; 6 % covers it with the 3 digits the profile keeps)
    rc, out = _run(tmp_path, b, "--accel-unit", "g", "--no-kalibr")
    assert rc == 0
    nm = noise_model(load_profile(out / "noise.toml", "imu"))
    np.testing.assert_allclose(nm.accel_vrw_mps_sqrt_s, N_A, rtol=0.06)


def test_gyro_in_deg_per_s_is_refused_naming_column_unit_and_flag(tmp_path, capsys):
    b = _static()
    b.omega_ib_b_rps[:] /= D2R  # °/s written where rad/s belong: 57× the noise
    rc, _ = _run(tmp_path, b)
    err = capsys.readouterr().err
    assert rc == 2
    assert "column gx" in err and "look like °/s" in err and "--gyro-unit deg/s" in err
    rc, out = _run(tmp_path, b, "--gyro-unit", "deg/s", "--no-kalibr")
    assert rc == 0
    nm = noise_model(load_profile(out / "noise.toml", "imu"))
    np.testing.assert_allclose(nm.gyro_arw_rad_sqrt_s, N_G, rtol=0.06)  # as for the VRW above


def test_ins_align_check_is_the_shared_predicate():
    # |f̄| read as m/s²: 1.00 (a record in g) is flagged, gravity and 0.5 are not
    assert accel_looks_like_g(1.0) and accel_looks_like_g(0.95)
    assert not accel_looks_like_g(9.81) and not accel_looks_like_g(0.5)


# --- 2. shocks ------------------------------------------------------------------------------
def _shocked(t_shock_s=60.0, dur_s=0.3, k=40.0):
    b = _static()
    i0 = int(t_shock_s * FS)
    n = int(dur_s * FS)
    b.f_ib_b_mps2[i0:i0 + n, 2] += np.random.default_rng(9).standard_normal(n) * k * N_A * math.sqrt(FS)
    return b


def test_shock_is_refused_with_its_time_and_split_cuts_it(tmp_path, capsys):
    rc, _ = _run(tmp_path, _shocked())
    err = capsys.readouterr().err
    assert rc == 2 and "1 shock(s)" in err and "--gaps split" in err and "(az," in err
    # the span named contains the burst (60.0–60.3 s), widened by 0.5 s and the 0.1 s blocks
    span = err.split("at ", 1)[1].split(" (az")[0]
    a, z = (float(x.rstrip(" s")) for x in span.split("–"))
    assert 59.3 <= a <= 60.0 and 60.3 <= z <= 61.0
    rc, out = _run(tmp_path, _shocked(), "--gaps", "split", "--no-kalibr")
    assert rc == 0
    j = json.loads((out / "allan.json").read_text())
    assert any("shock" in n and "cut out" in n for n in j["notes"])  # reported, not silent
    # cut out, the white noise is the simulated one (6 % as above); kept in, the burst (40σ
    # over 0.3 s of 120 s: 5× the variance, as a bump around τ = 0.3 s) inflates it well beyond
    assert j["az"]["fit"]["white"] == pytest.approx(N_A, rel=0.06)
    rc, out = _run(tmp_path, _shocked(), "--shock-sigma", "0", "--no-kalibr")
    assert rc == 0
    assert json.loads((out / "allan.json").read_text())["az"]["fit"]["white"] > 1.3 * N_A


def test_clean_record_has_no_shock(tmp_path, capsys):
    rc, _ = _run(tmp_path, _static(), "--no-kalibr")
    assert rc == 0 and "shock" not in capsys.readouterr().err


def test_cut_spans_splits_segments():
    assert cut_spans([(0, 100), (150, 300)], [(40, 60), (140, 160), (290, 400)]) == \
        [(0, 40), (60, 100), (160, 290)]


def test_real_adis16405_start_shocks_found(tmp_path, adis16405_csv, capsys):
    """The first minute of the real record has two knocks (az, about 10σ at 3.3 s and 6.7 s:
    `ins-align` drops the same two as transients)."""
    p = adis16405_csv(0.0, 60.0)
    assert main([str(p), "--out", str(tmp_path / "o"), "-q", "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "2 shock(s)" in err
    spans = [s.split(" (")[0] for s in err.split("at ", 1)[1].split("; ")[:2]]
    bounds = [tuple(float(x.rstrip(" s")) for x in s.split("–")) for s in spans]
    assert bounds[0][0] < 3.3 < bounds[0][1] and bounds[1][0] < 6.7 < bounds[1][1]


# --- 3. the reference comes from the profile ----------------------------------------------------
def test_adis16405_profile_and_report_reference(tmp_path):
    prof = resolve_profile("adis16405", "imu")
    nm = noise_model(prof)
    # datasheet Rev. B Table 1: ARW 2 °/√h, in-run bias stability 0.007 °/s = 25.2 °/h, 0.2 mg
    assert nm.gyro_arw_rad_sqrt_s[0] == pytest.approx(N_G, rel=1e-12)
    assert nm.gyro_bi_rps[0] == pytest.approx(0.007 * D2R, rel=1e-12)
    assert nm.accel_bi_mps2[0] == pytest.approx(0.2e-3 * G0, rel=1e-12)
    rc, out = _run(tmp_path, _static(), "--imu-profile", "adis16405", "--no-kalibr")
    assert rc == 0
    md = (out / "report.md").read_text()
    assert "ADIS16405 datasheet Rev. B" in md and "ADIS16354" not in md
    gx = next(l for l in md.splitlines() if l.startswith("| gx |")).split("|")
    assert gx[5].strip() == "2" and gx[9].strip() == "25.2"  # datasheet ARW, bias stability °/h
    ax = next(l for l in md.splitlines() if l.startswith("| ax |")).split("|")
    assert ax[5].strip() == "0.2" and ax[9].strip() == "0.2"  # datasheet VRW m/s/√h, bias mg
    # the base's datasheet turn-on spread (±3 °/s) exceeds this record's bias: it is kept
    nm = noise_model(load_profile(out / "noise.toml", "imu"))
    np.testing.assert_allclose(nm.gyro_bias_sigma0_rps, 3.0 * D2R, rtol=1e-6)


# --- 4. poor fits ---------------------------------------------------------------------------
def test_poor_fit_is_flagged_on_the_console(tmp_path, capsys):
    b = _static(n=60_000)  # 10 min
    t = b.t_s
    # a 30 s temperature-control cycle of 20 σ_ADEV(30 s): a bump no IEEE-952 term has
    b.omega_ib_b_rps[:, 0] += 5.0 * N_G * np.sin(2 * np.pi * t / 30.0)
    rc, out = _run(tmp_path, b, "--no-kalibr")
    assert rc == 0
    err = capsys.readouterr().err
    line = next(l for l in err.splitlines() if "channel gx: poor fit" in l)
    chi2 = float(line.split("χ² = ")[1].split()[0])
    j = json.loads((out / "allan.json").read_text())
    assert chi2 > 5 and chi2 == pytest.approx(j["gx"]["fit"]["chi2_reduced"], rel=1e-2)  # 3 digits
    assert "channel gy: poor fit" not in err  # white noise only: χ² ≈ 1


# --- 5. short records ------------------------------------------------------------------------
def test_three_second_record_gets_no_kalibr_file(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "imu.yaml").write_text("stale\n")
    rc, out = _run(tmp_path, _static(n=300))
    err = capsys.readouterr().err
    assert rc == 1 and "imu.yaml not written" in err and "30 min" in err
    assert not (out / "imu.yaml").exists()  # the stale one is gone too
    assert (out / "noise.toml").exists() and (out / "allan.json").exists()


# --- 6. turn-on bias and the chain on real data -------------------------------------------------
def test_turn_on_bias_from_the_mean():
    mean = np.array([0.01, -0.02, 0.0, 0.0, 0.0, -1.01 * G0])
    g, a = turn_on_bias(mean)
    assert g == pytest.approx([0.01 / D2R * 3600, 0.02 / D2R * 3600, 0.0], rel=1e-3)  # 4 digits kept
    assert a == pytest.approx([0.0, 0.0, 10.0], rel=1e-3)  # 1 % of g along gravity = 10 mg


@pytest.fixture(scope="module")
def adis16405_npz():
    d = np.load(shared_file("allan/adis16405/adis_16405_imu1.npz"))
    c = d["counts"].astype(float)
    w = np.radians(c[:, :3] * float(d["gyro_lsb_dps"]))
    f = c[:, 3:] * float(d["accel_lsb_g"]) * G0
    return w, f, float(d["fs_hz"])


@pytest.fixture
def adis16405_csv(adis16405_npz, tmp_path):
    def make(t0_s, t1_s):
        w, f, fs = adis16405_npz
        i0, i1 = int(t0_s * fs), int(t1_s * fs)
        p = tmp_path / "adis16405.csv"
        write_imu_csv(p, ImuBatch.from_rates(np.arange(i0, i1) / fs, w[i0:i1], f[i0:i1]))
        return p
    return make


def test_allan_then_align_on_real_adis16405(tmp_path, adis16405_csv, adis16405_npz, capsys):
    """ins-allan static.csv --out D → ins-align --imu-profile D/noise.toml static.csv, on 10
    quiet minutes (100–700 s) of the real record; the gyro biases (0.3–0.4 °/s) are far beyond
    the tactical profile's 0.3 °/h turn-on σ, which ins-align refuses with the advice to do this."""
    p = adis16405_csv(100.0, 700.0)
    d = tmp_path / "D"
    assert main([str(p), "--out", str(d), "-q", "--no-plot", "--no-kalibr"]) == 0
    prof = load_profile(d / "noise.toml", "imu")
    w, f, fs = adis16405_npz
    mean_dph = np.abs(w[10_000:70_000].mean(axis=0)) / D2R * 3600
    # the profile keeps 4 digits; the CSV 17
    np.testing.assert_allclose(prof.get("noise.gyro_bias_turn_on_deg_h"), mean_dph, rtol=1e-3)
    capsys.readouterr()
    assert align_main([str(p), "--imu-profile", "tactical", "--out", str(tmp_path / "a0"), "--lat", "51.08"]) == 2
    assert "--imu-profile D/noise.toml" in capsys.readouterr().err
    assert align_main([str(p), "--imu-profile", str(d / "noise.toml"), "--out", str(tmp_path / "a1"),
                       "--lat", "51.08"]) == 0
    assert align_main([str(p), "--imu", str(d / "noise.toml"), "--out", str(tmp_path / "a2"),
                       "--lat", "51.08"]) == 0  # the old flag name still works
    r1 = json.loads((tmp_path / "a1" / "alignment.json").read_text())
    r2 = json.loads((tmp_path / "a2" / "alignment.json").read_text())
    assert r1["stationary"] and r1["roll_deg"] == r2["roll_deg"]


# --- 7. start-up ---------------------------------------------------------------------------------
def test_cli_import_is_light():
    """Importing ins-allan loads none of numba, scipy.optimize, matplotlib (≈ 1.5 s between them):
    they are imported where used, numba only for records long enough to need its kernel."""
    code = ("import sys, ins.cli.allan; "
            "print(sorted(m for m in ('numba', 'scipy.optimize', 'matplotlib', 'rerun') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO,
                       env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_small_nnls_equals_lawson_hanson():
    optimize = pytest.importorskip("scipy.optimize")
    from ins.noisefit import nnls_small

    rng = np.random.default_rng(3)
    for _ in range(200):
        A = rng.standard_normal((40, 5)) * np.exp(rng.standard_normal(5))
        b = rng.standard_normal(40)
        ref = optimize.nnls(A, b)[0]
        # both are exact NNLS solutions: equal to rounding of a well-conditioned 40×5 problem
        np.testing.assert_allclose(nnls_small(A, b), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
