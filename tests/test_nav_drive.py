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
"""
import sys
from pathlib import Path

import numpy as np
import pytest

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
    # measured (docs/navigation.md): 10 s 1.26 m, 30 s 3.39 m, 60 s 11.4 m mean horizontal;
    # the peers on the same protocol: C++ 21-state 5.9 / 75 / 372 m, pyins+NHC 1.4 / 3.9 / 17.5 m
    assert _mean_h(study, 10) < 1.4  # beats pyins+NHC (1.4 m)
    assert _mean_h(study, 30) < 3.9  # beats pyins+NHC (3.9 m)
    # the 60 s vertical is pure INS + NHC; 3 m is ~3x the measured mean
    assert np.mean([abs(x.err_v_m) for x in study[60]]) < 3.0


def test_outage_60s_target(study):
    # issue target ≤ 12 m (measured 11.4 m; pyins+NHC 17.5 m, C++ 21-state 372 m)
    assert _mean_h(study, 60) <= 12.0


def test_outage_errors_inside_own_3sigma(study):
    # issue target: ≥ 90 % of the 15 outage-end errors inside the filter's own 3σ (measured 15/15;
    # the peers' σ are 4–6 times smaller than their errors)
    assert _inside(study) >= 0.90


@pytest.mark.xfail(reason="issue 7 target not met: 10 s mean 1.26 m (window 3 drifts along track)")
def test_outage_10s_target(study):
    assert _mean_h(study, 10) <= 1.0


@pytest.mark.xfail(reason="issue 7 target not met: 30 s mean 3.39 m")
def test_outage_30s_target(study):
    assert _mean_h(study, 30) <= 3.0
