"""A standalone receiver's slow position error as three Gauss–Markov filter states
(``gnss.receiver_error_states``, :mod:`ins.nav.receiver_error`) against the default, each fix's
correlated part inflated by (1+ρ)/(1−ρ).

Seeded simulated cars (ADIS16354 errors, 15 min, 1 Hz fixes whose error is Gauss–Markov with
σ 1.5 m per horizontal axis and τ 60 s, exactly what hAcc reports, so ~15 correlation times per
axis): the states model the error as it is, so the solution is no worse than the inflated one
and σ is honest pooled over the seeds (σ ratio √Σ(σ_N²+σ_E²) / √Σ|e_h|² within 0.8–1.15:
~90 independent error values make it good to ~8 %; measured 0.97, inflated 1.05; the states
without driving noise give 0.09, with 10× the PSD 1.23), every seed inside 3σ on ≥ 95 % of
epochs. The start block is a covariance
(PSD) and correlates a position placed from a fix with the fix's error.
"""
import copy

import numpy as np
import pytest

from ins.config import dumps_toml, loads_profile, resolve_profile
from ins.nav import layout as L
from ins.nav.receiver_error import split_position_error, start_block
from ins.outage import Reference, evaluate_window
from ins.pipeline import PipelineConfig, run
from ins.types import GnssFix

IMU = resolve_profile("adis16354", "imu")
CAR = loads_profile('kind = "mounting"\nname = "car"\n[platform]\ntype = "wheeled"\n', "car.toml", "mounting")
GNSS = loads_profile('kind = "gnss"\nname = "gm"\n[accuracy]\nh_acc_floor_m = 0.1\nv_acc_floor_m = 0.1\n'
                     'error_correlation_time_s = 60.0\nwhite_sigma_m = 0.1\n', "gm.toml", "gnss")
SEEDS = (0, 1, 2)


def _filter(states: bool):
    d = copy.deepcopy(resolve_profile("filter", "filter").data)
    d["gnss"]["receiver_error_states"] = states
    return loads_profile(dumps_toml(d), "filter.toml", "filter")


def test_split_keeps_the_white_part_and_start_block_is_a_covariance():
    fix = GnssFix(0.0, 0.7, -1.8, 1600.0, h_acc_m=2.0 * np.sqrt(2.0), v_acc_m=4.0)  # σ 2 m per axis, 4 m down
    f2, corr = split_position_error(fix, 0.5)
    np.testing.assert_allclose(np.diag(f2.pos_cov()), [0.25, 0.25, 1.0])  # down's white in proportion (×2)
    np.testing.assert_allclose(corr, [4.0 - 0.25, 4.0 - 0.25, 16.0 - 1.0])
    P = np.eye(L.N_X_GNSS) * 1e-2
    P[:3, :3] = f2.pos_cov()
    P = start_block(P, corr, from_gnss=True)
    g, r = slice(L.X_GNSS, L.X_GNSS + 3), slice(0, 3)
    np.testing.assert_allclose(np.diag(P[r, r]), np.diag(fix.pos_cov()))  # δr = b + w: the fix's whole error
    np.testing.assert_allclose(P[r, g], -np.diag(corr))  # δb = −b
    assert np.linalg.eigvalsh(P).min() > -1e-9


@pytest.fixture(scope="module")
def runs():
    from ins.sim.trajectory import simulate_drive

    out = {}
    for seed in SEEDS:
        sim = simulate_drive(900.0, 100.0, 1.0, seed=seed, noise="adis16354", static_s=20.0, gnss_corr_time_s=60.0,
                             gnss_sigma_h_m=1.5, gnss_sigma_v_m=2.5, gnss_sigma_vel_mps=0.1)
        tr = sim.truth
        ref = Reference(tr.t_s, tr.lat_rad, tr.lon_rad, tr.h_m, antenna=False, kind="truth")
        for states in (False, True):
            s = run(PipelineConfig(IMU, _filter(states), CAR, GNSS), sim.imu, sim.fixes).solution
            assert len(s), (seed, states)
            _, e, _, sig = evaluate_window(s, ref, s.t_s[0] + 60.0, s.t_s[-1], np.zeros(3))
            out[seed, states] = (e, sig)
    return out


def test_states_are_no_worse_and_honest(runs):
    def pooled(states):
        e = np.concatenate([runs[s, states][0] for s in SEEDS])
        sig = np.concatenate([runs[s, states][1] for s in SEEDS])
        return np.sqrt(np.mean(e**2)), np.sqrt(np.mean(2.0 * sig**2)) / np.sqrt(np.mean(e**2))

    rms_st, ratio_st = pooled(True)
    rms_in, _ = pooled(False)
    assert rms_st <= rms_in * 1.02, (rms_st, rms_in)  # measured 1.60 against 1.80 m
    assert 0.8 <= ratio_st <= 1.15, ratio_st
    for seed in SEEDS:
        e, sig = runs[seed, True]
        assert np.mean(e <= 3.0 * sig) >= 0.95, seed
