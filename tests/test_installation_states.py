"""The augmented filter's installation states (lever arm, residual time offset) on seeded
simulated car drives with ADIS16354 errors and RTK-grade 5 Hz fixes (tools/installation_states_study.py
is the same over more seeds), and the replay's `--estimate` on the bundled drive.

Bounds: each estimate within 3σ of the truth (the σ's are the filter's own, so this is the
consistency a user relies on), and within what a first drive must give to be useful: the lever
arm within 0.25 m (the 1 m prior cut by four), the offset within 10 ms (ins-calibrate's bound).
"""
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ins.config import resolve_profile  # noqa: E402
from ins.nav import layout as L  # noqa: E402
from ins.nav.installation import augmented_cov, installation_prior, parse_estimate  # noqa: E402

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "drive-0708.mcap"


def _run(estimate, duration_s=300.0, seed=0):
    """A seeded drive of tools/installation_states_study.py (5 Hz RTK-grade fixes), from its start
    profile (the truth where not estimated; an offset 50 ms short when only the offset is)."""
    from tools.installation_states_study import TRUTH, one

    _, out, _, nav = one(seed, duration_s, estimate=estimate)
    out.nav = nav
    return out, TRUTH


@pytest.mark.slow
def test_lever_arm_learnt_on_a_first_drive():
    """The antenna 1.0 m ahead and 0.3 m left of the IMU, the profile saying 0 (its vertical
    −0.8 m given: held by default), 400 s. Measured: (1.04 ± 0.09, −0.19 ± 0.10) m; over seeds
    0–3 x within −0.13…+0.04 m (≤ 1.6σ), y −0.05…+0.11 m (≤ 1.1σ). Two rate-noise regressor
    faults this catches: the GNSS velocity estimating the installation (it shrank the estimate to
    (0.78, −0.12) ± 0.06, 3.7σ) and its lever term on the 50 ms trailing rate mean (x −0.07 m
    here, −0.21 m on seed 3: a 10–15 % pull toward the prior)."""
    out, truth = _run(("lever_arm",), duration_s=400.0)
    est = out.installation
    assert est is not None
    e = np.asarray(est["lever_arm_b_m"]) - np.asarray(truth.lever_arm_b_m)
    s = np.asarray(est["lever_arm_b_m_sigma"])
    assert s[2] == 0.0 and e[2] == 0.0  # held
    for ax in (0, 1):
        assert 0.0 < s[ax] < 0.25, (ax, s)  # learnt: the 1 m prior cut by four at least
        assert abs(e[ax]) < 3 * s[ax] and abs(e[ax]) < 0.25, (ax, e, s)
    assert any(ev.kind == "installation" and "heading converged" in ev.text for ev in out.events)
    from ins.live.report import _installation

    assert _installation(out.nav) == est  # what ins-run --stats writes


@pytest.mark.slow
def test_time_offset_residual_learnt():
    """The IMU's clock 0.10 s behind GPS, the profile saying 0.05 s (a residual of one σ of the
    0.05 s prior), 300 s. Measured: +9.8 ± 4.8 ms off; over seeds 0–3 at 300/400/600 s every
    error within 2.1σ and 10 ms."""
    out, truth = _run(("time_offset",))
    est = out.installation
    err = est["time_offset_s"] - truth.time_offset_s
    assert 0.0 < est["time_offset_s_sigma"] < 0.02
    assert abs(err) < 3 * est["time_offset_s_sigma"] and abs(err) < 0.010, est
    assert est["lever_arm_b_m_sigma"] == [0.0, 0.0, 0.0]


@pytest.mark.slow
def test_an_offset_learnt_far_from_its_start_is_reported_unreliable():
    """A residual offset of −0.25 s (5σ of the 0.05 s prior: the profile at 0, the IMU's clock
    0.25 s ahead of GPS) is learnt short (seed 0: −0.2315 ± 0.0042 s at 400 s, docs/navigation.md):
    the run's installation event is a warning that says so and names the value to start from; the
    one-σ residual of the default study (0.05 s) stays an info line without it."""
    from dataclasses import replace as dc_replace

    from tools.installation_states_study import TRUTH, one

    est, out, _, _ = one(0, 400.0, estimate=("time_offset",), inst=dc_replace(TRUTH, time_offset_s=-0.25),
                         profile_offset_s=0.0)
    ev = [e for e in out.events if e.kind == "installation" and "installation estimate" in e.text]
    assert len(ev) == 1 and ev[0].level == "warning", ev
    assert "beyond 3× its prior σ" in ev[0].text and "run again from imu.time_offset_s = " in ev[0].text
    assert est["time_offset_s"] < -0.15  # it did learn most of it: −0.23 s measured
    out, _ = _run(("time_offset",), duration_s=120.0)
    ev = [e for e in out.events if e.kind == "installation" and "installation estimate" in e.text]
    assert len(ev) == 1 and ev[0].level == "info" and "run again" not in ev[0].text, ev


def test_moved_too_far_is_three_prior_sigmas_of_the_learnt_offset():
    from ins.nav.installation import InstallationEstimate

    def est(moved, sigma=0.004, prior=0.05):
        return InstallationEstimate(np.zeros(3), np.zeros(3), -0.1 + moved, sigma, moved, prior)

    assert not est(0.149).moved_too_far() and est(0.151).moved_too_far() and est(-0.151).moved_too_far()
    assert not est(0.5, sigma=0.0).moved_too_far()  # the offset held: nothing learnt
    assert est(0.2).level() == "warning" and est(0.1).level() == "info"
    for e in (est(0.2), InstallationEstimate(np.ones(3), np.zeros(3), 0.1, 0.0)):  # the summary's round trip
        back = InstallationEstimate.from_dict(e.as_dict())
        assert back.text() == e.text() and back.as_dict() == e.as_dict()


def test_start_covariance_carries_the_installation_it_placed_the_state_with():
    """A start's position is the fix's antenna moved by −Ĉl̂ at the fix's time: its error is
    ε − Cδl + vδΔ, its velocity's ε + aδΔ. The augmented P must say so (else the first fixes pin
    the installation to its prior): the Monte Carlo covariance of those errors equals it."""
    rng = np.random.default_rng(3)
    from ins.rotation import euler_to_dcm

    C = euler_to_dcm(0.02, -0.03, 1.1)
    v, a = np.array([8.0, -3.0, 0.2]), np.array([0.5, 1.5, 0.0])
    P_inst = np.diag([0.5, 0.4, 0.0, 0.03]) ** 2
    P15 = np.diag(np.r_[[0.02] * 3, [0.05] * 3, [0.01] * 9]) ** 2
    Pa = augmented_cov(P15, P_inst, C, v, a)
    n = 200_000
    x_inst = rng.standard_normal((n, 4)) * np.sqrt(np.diag(P_inst))
    eps = rng.standard_normal((n, 6)) * np.sqrt(np.diag(P15)[:6])
    dr = eps[:, :3] - x_inst[:, :3] @ C.T + x_inst[:, 3:4] * v
    dv = eps[:, 3:6] + x_inst[:, 3:4] * a
    X = np.c_[dr, dv, x_inst]
    emp = X.T @ X / n
    idx = list(range(6)) + list(range(L.N_X, L.N_X_AUG))
    model = Pa[np.ix_(idx, idx)]
    # Monte Carlo of 2e5 draws: 1 % of the largest variance (its standard error is ~0.3 %)
    assert np.allclose(emp, model, atol=0.01 * np.max(np.diag(model))), np.max(np.abs(emp - model))
    assert np.linalg.eigvalsh(Pa).min() > -1e-12


def test_estimate_spec_and_profile():
    assert parse_estimate("lever_arm,time_offset") == ("lever_arm", "time_offset")
    assert parse_estimate("time-offset") == ("time_offset",)
    assert parse_estimate("all") == ("lever_arm", "time_offset") and parse_estimate("none") == ()
    with pytest.raises(ValueError, match="lever_arm, time_offset"):
        parse_estimate("lever,mounting")
    fp = resolve_profile("filter", "filter")
    off = installation_prior(fp, [0.0, -0.05, 0.0])
    assert not off.on  # off by default: a calibrated installation is held
    on = installation_prior(fp, [0.0, -0.05, 0.0], ("lever_arm",))
    assert on.lever_arm and not on.time_offset and not on.lever_z
    assert np.allclose(np.diag(on.P0()), [1.0, 1.0, 0.0, 0.0])
    assert math.isclose(installation_prior(fp, [0, 0, 0], ("time_offset",)).P0()[3, 3], 0.05 ** 2)
    from ins.cli.run import build_parser

    a = build_parser().parse_args(["--imu", "/dev/null", "--gps", "/dev/null", "--estimate", "lever_arm"])
    assert a.estimate == ("lever_arm",)  # ins-run hands it to LiveConfig.estimate


@pytest.mark.skipif(not EXAMPLE.exists(), reason="bundled example missing")
def test_replay_estimates_the_offset_of_the_bundled_drive(tmp_path, capsys):
    """The bundled drive's mounting with its time offset 50 ms off (−0.20 s for −0.25 s, which
    ins-calibrate and the data's README find within 15 ms): `ins-replay --estimate time_offset`
    brings it back. Measured −0.2438 ± 0.0014 s (from −0.30: −0.2537); the bound is the issue's
    0.03 s for a calibration, and the gated fixes stay near the hand-made profile's 24 (the
    50 ms error held instead: more gated)."""
    import json

    from ins.cli.replay import main

    text = (Path(__file__).resolve().parents[1] / "config" / "mounting" / "drive-0708.toml").read_text()
    assert "time_offset_s = -0.25" in text
    m = tmp_path / "mounting.toml"
    m.write_text(text.replace("time_offset_s = -0.25", "time_offset_s = -0.20"))
    assert main([str(EXAMPLE), "--out", str(tmp_path / "out"), "--mounting", str(m), "--estimate", "time_offset",
                 "--no-mcap", "--no-progress"]) == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    est = s["installation"]
    assert abs(est["time_offset_s"] - (-0.25)) < 0.03, est
    assert est["lever_arm_b_m_sigma"] == [0.0, 0.0, 0.0]
    assert s["fixes_rejected"] < 40, s["fixes_rejected"]
    assert "installation estimate" in capsys.readouterr().out


@pytest.mark.slow
def test_replay_runs_again_from_an_offset_learnt_too_far(tmp_path, capsys):
    """The bundled drive's mounting with its offset at 0 (a quarter second off): one forward run
    learns −0.188 s (62 ms short, 149 fixes gated), beyond 3 prior σ, so ins-replay runs again
    from there and says so: −0.2414 ± 0.0014 s, 14 gated. The bound (15 ms of −0.25 s) is the
    spread of single runs started 50 ms either side (−0.2438, −0.2537 s) with a 5 ms margin; the
    single run misses it by four times."""
    import json

    from ins.cli.replay import main

    text = (Path(__file__).resolve().parents[1] / "config" / "mounting" / "drive-0708.toml").read_text()
    m = tmp_path / "mounting.toml"
    m.write_text(text.replace("time_offset_s = -0.25", "time_offset_s = 0.0"))
    assert main([str(EXAMPLE), "--out", str(tmp_path / "out"), "--mounting", str(m), "--estimate", "time_offset",
                 "--no-mcap", "--no-progress"]) == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert len(s["offset_passes"]) == 1 and "pass 2 starts from there" in s["offset_passes"][0]
    est = s["installation"]
    assert abs(est["time_offset_s"] - (-0.25)) < 0.015, est
    assert s["fixes_rejected"] < 40, s["fixes_rejected"]
    out = capsys.readouterr().out
    assert "pass 1 moved it" in out and "run again" not in out


def test_smoother_refuses_the_augmented_filter():
    from ins.nav.filter import ErrorStateFilter
    from ins.nav.installation import InstallationPrior

    prior = InstallationPrior(True, False, np.zeros(3), 1.0, False, 0.05, 0.0, math.radians(2.0))
    with pytest.raises(ValueError, match="smoother"):
        ErrorStateFilter(np.zeros(L.N_PAR), np.zeros(3), np.zeros((2, 3)), record=True, inst=prior)
    f = ErrorStateFilter(np.zeros(L.N_PAR), np.zeros(3), np.zeros((2, 3)), inst=dataclasses.replace(prior))
    assert f.augmented and f.aug.shape == (L.N_AUG,)


def test_replay_smooth_with_estimated_states_is_one_sentence(tmp_path, capsys):
    """`--smooth` with `--estimate`: exit 2 with the reason, no traceback, nothing written."""
    from ins.cli.replay import main

    assert main([str(EXAMPLE), "--out", str(tmp_path / "out"), "--estimate", "time_offset", "--smooth",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--smooth: the smoother keeps the 15-state filter" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # the directory it created for the run is gone again
