"""Real data: GNSS-outage drills on drive-0708 (the navigation protocol, tools/drive_study.py).

GNSS withheld for 10, 30 and 60 s windows every 90 s from 60 s after the start of motion (5 per
duration); error of the antenna position at each window's end against the withheld RTK fix
(≈ 1.4 cm, a reference 100× better than the errors measured), and the filter's own σ there.

Two levels of assertion:
- the issue's targets (mean ≤ 1.0 / 3.0 / 12 m, ≥ 90 % of errors inside 3σ), all met;
- guards per window a little above what is measured, so a change that costs accuracy shows. The
  run is deterministic, so these bounds only move when the filter changes.
Plus the figures the drive's profiles take from the GNSS-on drive only (no outage involved): the
NHC's vehicle figures (tools/drive_study.py --vehicle) and the IMU time offset (--time-offset), and
the suspension-pitch NHC model against its geometry and the kernel's copy.
"""
import sys
from pathlib import Path

import numpy as np
import pytest

from ins import eskf
from ins.measurements import nhc
from ins.rotation import dcm_to_quat, euler_to_dcm, mounting_dcm, quat_to_dcm
from tests.conftest import shared_file

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))


@pytest.fixture(scope="module")
def study():
    d = shared_file("drive-0708/imu_1934.csv").parent
    import drive_study

    return drive_study.study(d, gnss="drive-0708-rtk", verbose=False)


def _mean_h(res, D):
    return float(np.mean([x.err_h_m for x in res[D]]))


def _inside(res):
    flat = [x for r in res.values() for x in r]
    return sum(x.inside_3sigma for x in flat) / len(flat)


def test_protocol_shape(study):
    assert set(study) == {10, 30, 60}
    assert all(len(r) == 5 for r in study.values())  # 5 outages each, as the peers were run
    for r in study.values():
        for x in r:
            assert np.isfinite(x.err_h_m) and x.sigma_h_m > 0 and x.sigma_v_m > 0


def test_outage_errors_regression_guard(study):
    # measured (this study; docs/navigation.md), errors at t0 + D: 10 s 0.981 m, 30 s 2.016 m,
    # 60 s 7.632 m mean horizontal (1.16 / 1.82 / 7.61 m, at t0 + D − 0.25 s, before the vehicle
    # frame, time offset, RTK floor and ZUPT re-arm; 1.26 / 3.38 / 11.4 m before the
    # suspension-pitch NHC); peers on the same protocol, quoted from ../shared/data/README.md:
    # C++ 21-state 5.9 / 75 / 372 m, pyins+NHC 1.4 / 3.9 / 17.5 m. The guards sit 10-15 % above
    # the measured figures (the run is deterministic: the margin is for round-off across
    # platforms), so a change that costs accuracy shows.
    # Since flagged (stale, repeated) rows are left out rather than bridged on the previous
    # sample's rates (2 % of this drive's rows), the figures are 0.70 / 1.65 / 4.14 m (were
    # 1.05 / 1.81 / 6.67 m); the guards follow them down, 10-12 % above.
    assert _mean_h(study, 30) < 1.85  # measured 1.65 m
    assert _mean_h(study, 60) < 4.6  # measured 4.14 m
    # the third window (straight acceleration 12.7 -> 16.3 m/s) was 4.17 m at 10 s with the NHC pinning
    # pitch to the velocity while the car squatted, 2.71 m with the pitch gradient, 2.11 m, 1.39 m now
    assert study[10][2].err_h_m < 1.55
    # the 60 s vertical is pure INS + NHC: measured mean 1.153 m, bound ~13 % above it like the
    # horizontal guards (it was 3 m, 2.6× the measured figure)
    assert np.mean([abs(x.err_v_m) for x in study[60]]) < 1.3


def test_outage_10s_target(study):
    # The earlier target ≤ 1.0 m is no longer met: the figure moved from 0.98 m to 1.05 m when the
    # heading began to come from the GNSS course's own σ (alignment.cog_sigma_limit_deg) instead of
    # a fixed 3 m/s, which starts this drive at 1.6 m/s with a 4° σ (30 s: 2.02 → 1.81 m, 60 s:
    # 7.63 → 6.67 m). Guarded like the others, ~10 % above the measured figure, so it cannot drift
    # further unseen; pyins+NHC 1.4 m, C++ 21-state 5.9 m (quoted, ../shared/data/README.md).
    # With flagged rows left out (see above) it is 0.70 m: the ≤ 1.0 m target is met again.
    assert _mean_h(study, 10) <= 0.8


def test_outage_30s_target(study):
    # issue target ≤ 3.0 m (measured 2.02 m; pyins+NHC 3.9 m)
    assert _mean_h(study, 30) <= 3.0


def test_outage_60s_target(study):
    # issue target ≤ 12 m (measured 7.63 m; pyins+NHC 17.5 m, C++ 21-state 372 m)
    assert _mean_h(study, 60) <= 12.0


def test_outage_errors_inside_own_3sigma(study):
    # issue target: ≥ 90 % of the 15 outage-end errors inside the filter's own 3σ (measured 15/15;
    # the peers' σ are 4–6 times smaller than their errors)
    assert _inside(study) >= 0.90


def test_vehicle_figures_from_gnss_on_data():
    # The NHC's pitch gradient, vehicle frame and vertical σ in config/mounting/drive-0708.toml and
    # config/filter.toml come from this GNSS-aided run without NHC (no outage involved).
    from ins.config import resolve_profile

    d = shared_file("drive-0708/imu_1934.csv").parent
    import drive_study

    v = drive_study.vehicle_study(d, gnss="drive-0708-rtk", verbose=False)
    mp = resolve_profile("drive-0708", "mounting")
    # 0.303 °/(m/s²) on the whole drive, 0.296 / 0.315 on the halves: the profile's 0.30 within 0.03
    # (10 %), and the halves agree within 0.05, i.e. a stable vehicle property, not a fit to noise
    assert abs(v["pitch_gradient_deg_per_mps2"] - mp.get("vehicle.pitch_gradient_deg_per_mps2")) < 0.03
    assert abs(v["halves_deg_per_mps2"][0] - v["halves_deg_per_mps2"][1]) < 0.05
    # measured 0.208 m/s; filter.toml uses 0.21 (τ_c from the autocorrelation is the least certain
    # input: 0.61–0.89 s as the other figures moved, hence 20 %)
    sig = float(resolve_profile("filter", "filter").get("nhc.vertical_sigma_mps"))
    assert abs(v["vertical_sigma_per_update_mps"] / sig - 1.0) < 0.2
    # the vehicle frame's pitch is the measured one (0.086° here; 0.075–0.105° as the time offset
    # and floors moved by their own uncertainty, hence 0.03°)
    b2v = mp.get("vehicle.body_to_vehicle_rpy_deg")
    assert abs(b2v[1] - v["body_to_vehicle_rpy_deg"][1]) < 0.03
    # its yaw is set 0 because this drive does not determine it: both measurements stay within 0.15°
    assert b2v[2] == 0.0 and abs(v["yaw_offset_deg"]) < 0.15


def test_time_offset_from_gnss_on_data():
    # The profile's IMU time offset is where the GNSS-on run's innovations are least: a 3-point
    # scan ±15 ms about it must have its least position and velocity NIS in the middle, with the
    # parabola vertex within 5 ms (measured −0.252 s position, −0.255 s velocity; a 10 ms error is
    # a·δt = 0.015 m/s at 1.5 m/s², which the velocity NIS sees)
    from ins.config import resolve_profile

    d = shared_file("drive-0708/imu_1934.csv").parent
    import drive_study

    c = float(resolve_profile("drive-0708", "mounting").get("imu.time_offset_s"))
    r = drive_study.time_offset_study(d, gnss="drive-0708-rtk", offsets_s=[c - 0.015, c, c + 0.015], verbose=False)
    for kind in ("pos", "vel"):
        nis = r["nis"][kind]
        assert nis[1] < nis[0] and nis[1] < nis[2], (kind, nis)
        assert abs(r["best_s"][kind] - c) < 0.006, (kind, r["best_s"][kind])


def test_nhc_suspension_pitch_geometry():
    # A car squatting nose-up by θ_s moves along the un-pitched vehicle x: in body axes (FRD, z
    # down) its velocity is v·[cos θ_s, 0, sin θ_s]. Given θ_s the innovation is zero (to
    # rounding); without it the NHC sees v·sin θ_s = 0.13 m/s at 15 m/s and 0.5° and pulls pitch by
    # that angle: g·0.5° = 0.086 m/s² along track, the drift of drive-0708's third window.
    th = np.radians(0.5)
    C_bn = euler_to_dcm(0.01, 0.03, 1.2)
    nom = np.zeros(16)
    nom[0], nom[2] = 0.7, 100.0
    nom[3:6] = C_bn @ (15.0 * np.array([np.cos(th), 0.0, np.sin(th)]))
    nom[6:10] = dcm_to_quat(C_bn)
    dz0, _, _ = nhc(nom, np.eye(3), 0.1, 0.25)
    dz1, _, _ = nhc(nom, np.eye(3), 0.1, 0.25, suspension_pitch_rad=th)
    assert abs(dz0[1] - 15.0 * np.sin(th)) < 1e-9
    assert np.all(np.abs(dz1) < 1e-9)


def test_inloop_nhc_suspension_pitch_matches_measurement_module():
    # the kernel's copy (θ_s = gradient · low-passed a_x) gives the same update as the module
    rng = np.random.default_rng(6)
    nom = np.zeros(16)
    nom[0], nom[1], nom[2] = np.radians(40.0), np.radians(-105.0), 1600.0
    nom[3:6] = rng.normal(0, 8, 3)
    nom[6:10] = dcm_to_quat(euler_to_dcm(*rng.uniform(-0.4, 0.4, 2), rng.uniform(-3, 3)))
    P = np.diag(rng.uniform(0.01, 1.0, 15) ** 2)
    C_vb = mounting_dcm([0.0, 0.5, -0.3])
    par = np.zeros(eskf.N_PAR)
    par[eskf.P_NHC_SIG_LAT], par[eskf.P_NHC_SIG_VERT] = 0.1, 0.25
    par[eskf.P_C_VB:eskf.P_C_VB + 9] = C_vb.ravel()
    par[eskf.P_NHC_PITCH_GRAD] = np.radians(0.31)
    a_x = 1.7  # m/s²: θ_s = 0.53°
    n1, P1 = nom.copy(), P.copy()
    dz, H, R = nhc(n1, C_vb, 0.1, 0.25, suspension_pitch_rad=np.radians(0.31) * a_x)
    eskf.kf_update(n1, P1, dz, H, R, 0.0, False)
    n2, P2 = nom.copy(), P.copy()
    eskf._nhc_update(n2, P2, quat_to_dcm(nom[6:10]), par, np.zeros(eskf.N_STATS, dtype=np.int64), a_x,
                     np.zeros(3), 0.0, np.empty(0))
    assert np.allclose(n1, n2, atol=1e-12) and np.allclose(P1, P2, atol=1e-12)
    assert not np.allclose(n1[6:10], nom[6:10])  # the update did something (the test can fail)
