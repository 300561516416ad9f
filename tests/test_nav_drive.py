"""Real data: GNSS-outage drills on drive-0708 (issue 7 protocol, tools/drive_study.py).

GNSS withheld for 10, 30 and 60 s windows every 90 s from 60 s after the start of motion (5 per
duration); error of the antenna position at each window's end against the withheld RTK fix
(≈ 1.4 cm, a reference 100× better than the errors measured), and the filter's own σ there.

Two levels of assertion:
- the issue's targets (mean ≤ 1.0 / 3.0 / 12 m, ≥ 90 % of errors inside 3σ): those met are plain
  assertions; those not met (10 s, 30 s) are xfail, so the suite reports them without hiding them
  (not strict: reaching them shows as XPASS);
- for the unmet ones, a guard that the filter stays ahead of the best peer (pyins + NHC) on the
  same protocol. The run is deterministic, so these bounds only move when the filter changes.
Plus the NHC's vehicle figures, measured on the GNSS-on drive only (tools/drive_study.py --vehicle),
and the suspension-pitch NHC model against its geometry and the kernel's copy.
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
    # measured (docs/navigation.md): 10 s 1.16 m, 30 s 1.82 m, 60 s 7.61 m mean horizontal (before the
    # suspension-pitch NHC: 1.26 / 3.38 / 11.4 m); peers on the same protocol: C++ 21-state
    # 5.9 / 75 / 372 m, pyins+NHC 1.4 / 3.9 / 17.5 m
    assert _mean_h(study, 10) < 1.26  # better than before the pitch-gradient model (and pyins 1.4 m)
    assert _mean_h(study, 30) < 3.0  # the issue target; measured 1.82 m
    # the third window (straight acceleration 12.7 -> 16.3 m/s) was 4.17 m at 10 s: the NHC pinned
    # pitch to the velocity while the car squatted; measured 2.71 m now
    assert study[10][2].err_h_m < 3.5
    # the 60 s vertical is pure INS + NHC; 3 m is ~2x the measured mean (1.43 m)
    assert np.mean([abs(x.err_v_m) for x in study[60]]) < 3.0


def test_outage_60s_target(study):
    # issue target ≤ 12 m (measured 7.61 m; pyins+NHC 17.5 m, C++ 21-state 372 m)
    assert _mean_h(study, 60) <= 12.0


def test_outage_30s_target(study):
    # issue target ≤ 3.0 m (measured 1.82 m)
    assert _mean_h(study, 30) <= 3.0


def test_outage_errors_inside_own_3sigma(study):
    # issue target: ≥ 90 % of the 15 outage-end errors inside the filter's own 3σ (measured 15/15;
    # the peers' σ are 4–6 times smaller than their errors)
    assert _inside(study) >= 0.90


@pytest.mark.xfail(reason="issue 7 target not met: 10 s mean 1.16 m (windows 3 and 5: 2.7 m, 1.5 m)")
def test_outage_10s_target(study):
    assert _mean_h(study, 10) <= 1.0


def test_vehicle_figures_from_gnss_on_data():
    # The NHC's pitch gradient and vertical σ in config/mounting/drive-0708.toml and
    # config/filter.toml come from this GNSS-aided run without NHC (no outage involved).
    d = shared_file("drive-0708/imu_1934.csv").parent
    import drive_study

    v = drive_study.vehicle_study(d, gnss="drive-0708-rtk", verbose=False)
    # 0.308 °/(m/s²) on the whole drive and on each half: the profile's 0.31 within 0.03 (10 %),
    # and the halves agree within 0.05, i.e. a stable vehicle property, not a fit to noise
    assert abs(v["pitch_gradient_deg_per_mps2"] - 0.31) < 0.03
    assert abs(v["halves_deg_per_mps2"][0] - v["halves_deg_per_mps2"][1]) < 0.05
    # measured 0.251 m/s; filter.toml uses 0.25: within 20 % (τ_c from the autocorrelation is the
    # least certain input)
    assert 0.20 < v["vertical_sigma_per_update_mps"] < 0.30
    # the constant body-to-velocity pitch is +0.1°: small enough to keep the vehicle frame at zero
    assert abs(v["pitch_offset_deg"]) < 0.3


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
    eskf._nhc_update(n2, P2, quat_to_dcm(nom[6:10]), par, np.zeros(eskf.N_STATS, dtype=np.int64), a_x)
    assert np.allclose(n1, n2, atol=1e-12) and np.allclose(P1, P2, atol=1e-12)
    assert not np.allclose(n1[6:10], nom[6:10])  # the update did something (the test can fail)
