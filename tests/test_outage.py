"""GNSS-outage drills: JSON contract, lever-arm comparison, planning, and a small real drill."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gnss.geodesy import ned_to_geodetic
from ins.cli.outage import main as outage_main
from ins.log import LogReader, LogWriter
from ins.outage import (Reference, WindowRun, evaluate_window, format_table, motion_start_s, plan_starts,
                        plot_growth, results, summarize, write_json)
from ins.replay import LoadedLog, load_log
from ins.types import GnssFix, ImuBatch, SolutionBatch

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "drive-0708.mcap"
LAT0, LON0, H0 = math.radians(40.1), math.radians(-105.1), 1580.0


def _runs():
    t = np.arange(0, 60.01, 0.25)
    return [WindowRun(100.0, 1e9, t, 0.05 * t**1.5, 0.01 * t, 0.5 + 0.04 * t**1.5),  # inside 3σ
            WindowRun(190.0, 1e9 + 90, t, 0.3 * t**1.5, 0.02 * t, 0.5 + 0.02 * t**1.5)]  # 15× σ


def test_json_contract_exact_keys(tmp_path):
    rows = results(_runs(), [10, 30, 60])
    summ = summarize(rows, [10, 30, 60])
    write_json(tmp_path / "outages.json", rows, summ)
    d = json.loads((tmp_path / "outages.json").read_text())
    assert list(d) == ["outages", "summary"]
    assert set(d["outages"][0]) == {"start_s", "length_s", "horizontal_error_m", "vertical_error_m",
                                    "predicted_horizontal_sigma_m"}
    assert list(d["summary"]) == ["10", "30", "60"]
    # the original keys are the contract; the dense-drill statistics are added beside them
    assert set(d["summary"]["30"]) == {"mean_horizontal_m", "median_horizontal_m", "max_horizontal_m",
                                       "rms_horizontal_m", "within_3sigma_fraction", "windows",
                                       "p95_horizontal_m", "beyond_5sigma", "worst_error_over_sigma",
                                       "worst_start_s", "mean_predicted_sigma_m"}
    e1, e2 = 0.05 * 30**1.5, 0.3 * 30**1.5
    s = d["summary"]["30"]
    assert s["mean_horizontal_m"] == pytest.approx((e1 + e2) / 2, abs=1e-3)
    assert s["max_horizontal_m"] == pytest.approx(e2, abs=1e-3)
    assert s["rms_horizontal_m"] == pytest.approx(math.sqrt((e1**2 + e2**2) / 2), abs=1e-3)
    assert s["within_3sigma_fraction"] == 0.5  # the first window is within 3σ, the second is not
    assert s["windows"] == 2 and s["p95_horizontal_m"] == pytest.approx(e1 + 0.95 * (e2 - e1), abs=1e-3)
    assert s["worst_start_s"] == 190.0 and s["beyond_5sigma"] == 1  # the 15σ window
    assert d["outages"][1]["length_s"] == 30 and d["outages"][1]["start_s"] == 100.0
    txt = format_table(rows, summ, "fixes")
    assert "withheld fixes" in txt and txt.count("\n") == 1 + 6 + 1 + 3
    plot_growth(tmp_path / "p.png", _runs(), [10, 30, 60])
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "p.png").stat().st_size > 20_000


def _sol_ned(t, ned, yaw_rad):
    lat, lon, h = ned_to_geodetic(ned, LAT0, LON0, H0)
    n = len(t)
    sig = np.full((n, 15), 0.1)
    return SolutionBatch(t, lat, lon, h, np.zeros((n, 3)), np.column_stack([np.zeros(n), np.zeros(n), np.full(n, yaw_rad)]),
                         sigma=sig)


def test_lever_arm_moves_the_solution_to_the_antenna():
    """IMU heading east (yaw 90°) with the antenna 1 m forward: the antenna is 1 m east of it."""
    t = np.arange(0.0, 10.01, 0.01)
    imu_ned = np.column_stack([np.zeros_like(t), 2.0 * t, np.zeros_like(t)])  # 2 m/s east
    sol = _sol_ned(t, imu_ned, math.pi / 2)
    tr = np.arange(0.0, 10.01, 0.25)
    ant = np.column_stack([np.zeros_like(tr), 2.0 * tr + 1.0, np.full_like(tr, -0.5)])
    lat, lon, h = ned_to_geodetic(ant, LAT0, LON0, H0)
    ref = Reference(tr, lat, lon, h, antenna=True, kind="fixes")
    ct, ch, cv, cs = evaluate_window(sol, ref, 0.0, 10.0, np.array([1.0, 0.0, -0.5]))
    # first-order lever-arm shift and a flat local frame: exact to well under 1 mm over 21 m
    assert np.max(ch) < 1e-3 and np.max(cv) < 1e-3
    assert cs == pytest.approx(np.full(len(tr), 0.1))  # per-axis RMS of σN = σE = 0.1 m
    # without the lever arm the same comparison is 1 m off horizontally, 0.5 m vertically
    ct, ch, cv, cs = evaluate_window(sol, ref, 0.0, 10.0, np.zeros(3))
    assert ch == pytest.approx(np.ones(len(tr)), abs=1e-3) and cv == pytest.approx(np.full(len(tr), 0.5), abs=1e-3)
    # an IMU-point truth (KF-GINS) takes no lever arm
    ref2 = Reference(tr, *ned_to_geodetic(np.column_stack([np.zeros_like(tr), 2.0 * tr, np.zeros_like(tr)]),
                                          LAT0, LON0, H0), antenna=False, kind="truth")
    ct, ch, cv, cs = evaluate_window(sol, ref2, 0.0, 10.0, np.array([1.0, 0.0, -0.5]))
    assert np.max(ch) < 1e-3


def test_motion_start_and_planning():
    t = 1000.0 + np.arange(0, 300, 0.25)
    spd = np.where(t < 1040.0, 0.05, 5.0)  # parked 40 s, then 5 m/s north
    spd[20] = 2.0  # one noisy epoch while parked: not "moving" (it does not last 1 s)
    fixes = [GnssFix(t_s=float(x), lat_rad=LAT0, lon_rad=LON0, h_m=H0, v_ned_mps=np.array([v, 0, 0]),
                     h_acc_m=0.02, v_acc_m=0.03) for x, v in zip(t, spd)]
    imu = ImuBatch.from_rates(np.arange(1002.0, 1299.0, 0.01), np.zeros((29700, 3)), np.zeros((29700, 3)))
    L = LoadedLog("x.mcap", imu, fixes, None, {})
    assert motion_start_s(L) == pytest.approx(1040.0)
    ref = Reference(t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), True, "fixes")
    starts = plan_starts(L, ref, [10, 30, 60], 90.0, None)
    # first window 60 s after the start of motion (38 s after the first IMU sample + 60),
    # then every 90 s while a 60 s window still ends before the data do (at 1299.75 − 0.3)
    assert starts == pytest.approx([98.0, 188.0])
    assert plan_starts(L, ref, [10], None, 5.0) == [5.0]
    from ins.errors import InputError

    with pytest.raises(InputError, match="no 60 s window fits"):
        plan_starts(L, ref, [60], None, 250.0)


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    """The first 110 s of the bundled drive (38 s static, then driving), interleaved."""
    r = LogReader(EXAMPLE)
    imu, fixes = r.imu(), r.fixes()
    t_end = imu.t_s[0] + 110.0
    p = tmp_path_factory.mktemp("outage") / "short.mcap"
    with LogWriter(p, profiles=r.profiles, source="test", crash_safe=False) as w:
        w.write_imu(imu[: int(np.searchsorted(imu.t_s, t_end))])
        for f in fixes:
            if f.t_s < t_end:
                w.write_fix(f)
    return p


def test_drill_on_real_drive(short_log, tmp_path, capsys):
    d1 = tmp_path / "o1"
    args = [str(short_log), "--length", "5,10", "--start", "60", "--every", "20", "--count", "2"]
    assert outage_main(args + ["--out", str(d1)]) == 0
    out = capsys.readouterr().out
    assert "mean_m" in out and "withheld fixes" in out
    rows = json.loads((d1 / "outages.json").read_text())["outages"]
    assert [(r["start_s"], r["length_s"]) for r in rows] == [(60.0, 5.0), (60.0, 10.0), (80.0, 5.0), (80.0, 10.0)]
    for r in rows:
        # a MEMS IMU at ≤ 15 m/s over 5-10 s: more than the RTK noise (mm), less than 50 m
        assert 0.005 < r["horizontal_error_m"] < 50
        # no fix was fused inside the window: σ grew from the RTK 1-2 cm to decimetres
        assert r["predicted_horizontal_sigma_m"] > 0.05
    for a, b in ((rows[0], rows[1]), (rows[2], rows[3])):
        assert b["predicted_horizontal_sigma_m"] > a["predicted_horizontal_sigma_m"]
    assert (d1 / "outages.png").stat().st_size > 20_000


def _assert_same_runs(got, want):
    """Bit-identical: the one pass makes the same navigator calls, in the same order, as the lone
    runs, so no tolerance (float noise would mean the calls differ)."""
    assert [w.start_s for w in got] == [w.start_s for w in want]
    for a, b in zip(got, want):
        assert len(a.curve_t_s) > 0, a.start_s
        for k in ("curve_t_s", "curve_h_m", "curve_v_m", "curve_sigma_h_m"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), (a.start_s, k)
        assert a.t0_gps_s == b.t0_gps_s and a.events == b.events, a.start_s


def test_one_pass_equals_lone_runs_on_the_bundled_drive():
    """Windows branched off one GNSS pass against each window replayed from the log's start: at
    the start of motion, 5 s later (overlapping), in the drive, near its end, given out of order."""
    from ins.outage import run_drills, run_window_alone

    L = load_log(EXAMPLE)
    starts = [300.0, 45.0, 50.0, 140.0, 470.0]
    got = run_drills(L, [10, 30, 60], starts)
    _assert_same_runs(got, [run_window_alone(L, s, 60.0) for s in starts])
    # the 60 s window ends 60 s after its start, where the reference has a point
    assert all(abs(w.curve_t_s[-1] - 60.0) <= 0.3 for w in got)


def test_one_pass_equals_lone_runs_on_a_simulated_drive():
    """A simulated drive with /truth (IMU point with attitude) and 1 Hz GNSS, windows in a GNSS gap
    too (fixes removed around 150 s: a window whose first withheld fix comes late)."""
    from ins.config import resolve_profile
    from ins.outage import reference_of, run_drills, run_window_alone
    from ins.sim.trajectory import simulate_drive

    sim = simulate_drive(220.0, 100.0, 1.0, seed=4, noise="adis16354", static_s=20.0)
    t0 = float(sim.imu.t_s[0])
    fixes = [f for f in sim.fixes if not (t0 + 148.0 <= f.t_s < t0 + 175.0)]
    prof = {"imu": resolve_profile("adis16354", "imu"), "filter": resolve_profile("filter", "filter"),
            "mounting": resolve_profile("default", "mounting")}
    L = LoadedLog("sim", sim.imu, fixes, sim.truth, prof)
    ref = reference_of(L)
    assert ref.kind == "truth"
    starts = [60.0, 62.5, 150.0, 160.0, 190.0]
    got = run_drills(L, [5, 20], starts, ref=ref)
    _assert_same_runs(got, [run_window_alone(L, s, 20.0, ref=ref) for s in starts])


def test_outage_cli_errors(short_log, tmp_path, capsys):
    assert outage_main([str(short_log), "--length", "ten", "--out", str(tmp_path)]) == 2
    assert "--length" in capsys.readouterr().err
    assert outage_main([str(short_log), "--length", "0,10", "--out", str(tmp_path)]) == 2
    assert "positive" in capsys.readouterr().err
    assert outage_main([str(short_log), "--length", "60", "--start", "100", "--out", str(tmp_path)]) == 2
    assert "no 60 s window fits" in capsys.readouterr().err


def test_drive0708_drill_protocol_and_measured_drift(tmp_path):
    """The navigation issue's protocol on the whole bundled drive: 10/30/60 s windows every 90 s
    from 60 s after the start of motion → 5 windows a length. Bounds are this run's own measured
    mean drift (0.994 / 1.891 / 7.587 m, 15/15 inside 3σ; the figures `make run` prints) plus
    about 10 %: the run is deterministic, so the margin only absorbs round-off differences across
    platforms and library versions, and a change that costs more accuracy than that fails. (The
    C++ 21-state filter's 5.9 / 75 / 372 m on the same windows, ../shared/data/README.md, which
    this test used to bound by, sit 6-49× above and caught nothing.)"""
    from ins.outage import drill

    L = load_log(EXAMPLE)
    res = drill(L, [10, 30, 60], every_s=90.0, out_dir=tmp_path)
    assert res["reference"] == "fixes"
    # the drive starts moving about 36 s after the first IMU sample (38 s parked, README)
    assert res["starts"][0] == pytest.approx(96.3, abs=3.0)
    assert len(res["starts"]) == 5 and np.diff(res["starts"]) == pytest.approx(np.full(4, 90.0))
    summ = json.loads((tmp_path / "outages.json").read_text())["summary"]
    # (measured now 0.71 / 1.73 / 4.17 m, since flagged rows are left out instead of bridged on
    # the previous sample's rates; the bounds follow, about 10 % above)
    for key, bound in (("10", 0.8), ("30", 1.95), ("60", 4.6)):
        assert summ[key]["mean_horizontal_m"] < bound, (key, summ[key])
        # the target ≥ 90 % inside the filter's own 3σ: with 5 windows a length, all 5 (as measured)
        assert summ[key]["within_3sigma_fraction"] >= 0.9, (key, summ[key])


def test_reference_kind_from_truth_attitude():
    from ins.outage import reference_of

    t = np.arange(5.0)
    z = np.zeros(5)
    imu = ImuBatch.from_rates(t, np.zeros((5, 3)), np.zeros((5, 3)))
    fx = [GnssFix(t_s=1.0, lat_rad=LAT0, lon_rad=LON0, h_m=H0, h_acc_m=1, v_acc_m=1)]
    kf = SolutionBatch(t, z + LAT0, z + LON0, z + H0, np.zeros((5, 3)), np.zeros((5, 3)))
    r = reference_of(LoadedLog("x", imu, fx, kf, {}))
    assert r.kind == "truth" and not r.antenna  # KF-GINS truth: IMU point with attitude
    pos = SolutionBatch(t, z + LAT0, z + LON0, z + H0, np.zeros((5, 3)), np.full((5, 3), np.nan))
    assert reference_of(LoadedLog("x", imu, fx, pos, {})).antenna  # a .pos imported --as-truth
    r = reference_of(LoadedLog("x", imu, fx, None, {}))
    assert r.kind == "fixes" and r.antenna and len(r.t_s) == 1
    from ins.errors import InputError

    with pytest.raises(InputError, match="nothing to measure drift against"):
        reference_of(LoadedLog("x", imu, [], None, {}))


def test_lever_arm_rotation_matches_the_dcm():
    """The vectorized C_bn·l of the drill against ins.rotation.euler_to_dcm at arbitrary attitudes
    (float round-off only: the same products in another order)."""
    from ins.outage import _body_to_ned
    from ins.rotation import euler_to_dcm

    rpy = np.random.default_rng(1).uniform(-math.pi, math.pi, (50, 3)) * [1.0, 0.5, 1.0]
    lever = np.array([0.7, -0.2, -1.1])
    want = np.array([euler_to_dcm(*a) @ lever for a in rpy]).T
    assert np.max(np.abs(_body_to_ned(rpy, lever) - want)) < 1e-14


def test_dense_plot(tmp_path):
    """More windows than PLOT_LEGEND_MAX: drawn as collections, the axes scaled to them."""
    from ins.outage import PLOT_LEGEND_MAX

    base = _runs()[0]
    runs = [WindowRun(100.0 + 5 * i, 1e9, base.curve_t_s, base.curve_h_m * (1 + i), base.curve_v_m,
                      base.curve_sigma_h_m) for i in range(PLOT_LEGEND_MAX + 2)]
    plot_growth(tmp_path / "d.png", runs, [10, 30, 60])
    assert (tmp_path / "d.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    plot_growth(tmp_path / "empty.png", [WindowRun(1.0, 1e9, *(np.zeros(0),) * 4)] * len(runs), [10, 30, 60])
    # the curves add to the file what an empty frame of the same axes does not have
    assert (tmp_path / "d.png").stat().st_size > 1.5 * (tmp_path / "empty.png").stat().st_size
