"""Filter consistency: 50 seeded Monte Carlo runs of a simulated drive with ADIS16354-level noise.

Each run draws its own IMU errors (Gauss–Markov biases with the profile's σ and τ, white noise
at the profile's ARW/VRW, turn-on biases), its own GNSS noise and an initial error drawn from the
filter's own P₀. Acceptance: the ensemble-average NEES of position, velocity and
attitude (3 dof each, full 3×3 blocks of P) inside the two-sided 95 % χ² band for ≥ 90 % of the
epochs, and RMS(error/σ) in [0.7, 1.5] on every axis.

Runs are kept short (150 s at 50 Hz, 1 Hz GNSS) so the 50 fit the test budget; the heavy version
(300 s at 100 Hz) is the same code with other arguments.
"""
import math

import numpy as np
import pytest
from scipy.stats import chi2

from gnss.geodesy import geodetic_to_ned
from ins import eskf
from ins.config import loads_profile, noise_model, resolve_profile
from ins.pipeline import Navigator, PipelineConfig
from ins.rotation import quat_to_dcm
from ins.strapdown import nom_to_state, state_to_nom
from ins.types import NavState

IMU = resolve_profile("adis16354", "imu")
# ZUPT off: the simulated car at rest has exactly zero velocity and no vibration, where the ZUPT's
# σ (0.02 m/s, sized for a real engine at idle) is deliberately conservative and would show as a
# too-low NEES at every stop. The filter proper (INS + GNSS + error model + Q) is what is tested;
# the ZUPT is tested for not corrupting the state in test_pipeline.py.
_F = resolve_profile("filter", "filter")
# Rate-sampling noise off too: it models the error of integrating *sampled* rates, and the
# simulator delivers exact increments (Gauss–Legendre means over each interval).
FILT = loads_profile(_F.text().replace("[zupt]\nenabled = true", "[zupt]\nenabled = false")
                     .replace("rate_sampling_noise_ratio = 0.5", "rate_sampling_noise_ratio = 0.0"), "filter-mc")
assert FILT.get("zupt.enabled") is False and FILT.get("propagation.rate_sampling_noise_ratio") == 0.0


def one_run(seed: int, duration_s: float = 150.0, rate_hz: float = 50.0):
    from ins.sim.trajectory import simulate_drive

    nm = noise_model(IMU)
    sim = simulate_drive(duration_s, rate_hz, 1.0, seed=seed, noise=nm, static_s=3.0)
    tr = sim.truth
    s0 = sim.initial_state
    P0 = np.diag(np.r_[np.full(3, 1.0), np.full(3, 0.1), np.radians([0.5, 0.5, 2.0]), nm.accel_bias_sigma0_mps2,
                       nm.gyro_bias_sigma0_rps] ** 2)
    rng = np.random.default_rng(10_000 + seed)
    x0 = rng.multivariate_normal(np.zeros(15), P0)
    nom = state_to_nom(NavState(s0.t_s, s0.lat_rad, s0.lon_rad, s0.h_m, s0.v_ned_mps, s0.C_bn,
                                tr.b_a_mps2[0], tr.b_g_rps[0]))
    eskf.inject(nom, -x0)  # start from truth ⊕ x0
    nav = Navigator(PipelineConfig(IMU, FILT, None, init_state=nom_to_state(s0.t_s, nom, P0), hold_s=0.0))
    imu, fixes = sim.imu, sim.fixes
    step = int(rate_hz)
    j = 0
    rows = []
    for a in range(0, len(imu), step):
        b = min(a + step, len(imu))
        while j < len(fixes) and fixes[j].t_s <= imu.t_s[b - 1]:
            nav.push_fix(fixes[j])
            j += 1
        nav.push_imu(imu[a:b])
        st = nav.state
        # the filter runs ≤ half a detector window behind the newest sample (ZUPT look-ahead)
        i = int(np.searchsorted(tr.t_s, st.t_s - 1e-6))
        assert abs(st.t_s - tr.t_s[i]) < 1e-6
        e = np.empty(9)
        e[0:3] = geodetic_to_ned(np.array([st.lat_rad]), np.array([st.lon_rad]), np.array([st.h_m]),
                                 tr.lat_rad[i], tr.lon_rad[i], tr.h_m[i])[0]
        e[3:6] = st.v_ned_mps - tr.v_ned_mps[i]
        from ins.rotation import euler_to_dcm
        M = np.eye(3) - st.C_bn @ euler_to_dcm(*tr.rpy_rad[i]).T  # [φ×], φ = computed − true
        e[6:9] = [M[2, 1], M[0, 2], M[1, 0]]
        rows.append((e, st.P[:9, :9].copy()))
    return rows


@pytest.mark.parametrize("n_runs", [int(__import__("os").environ.get("MC_RUNS", "50"))])
def test_monte_carlo_nees_and_normalized_errors(n_runs):
    runs = [one_run(seed) for seed in range(n_runs)]
    n = min(len(r) for r in runs)
    E = np.array([[r[k][0] for k in range(n)] for r in runs])  # (runs, epochs, 9)
    P = np.array([[r[k][1] for k in range(n)] for r in runs])  # (runs, epochs, 9, 9)
    lo, hi = chi2.ppf(0.025, 3 * n_runs) / n_runs, chi2.ppf(0.975, 3 * n_runs) / n_runs
    frac = {}
    for name, sl in (("pos", slice(0, 3)), ("vel", slice(3, 6)), ("att", slice(6, 9))):
        e = E[:, :, sl]
        Pb = P[:, :, sl, sl]
        nees = np.einsum("rki,rkij,rkj->rk", e, np.linalg.inv(Pb), e).mean(axis=0)
        frac[name] = float(np.mean((nees >= lo) & (nees <= hi)))
    z = E / np.sqrt(np.einsum("rkii->rki", P))
    rms = np.sqrt(np.mean(z**2, axis=(0, 1)))
    # the figures the README quotes (pytest -s prints them)
    print(f"{n_runs} runs: epochs with NEES in the 95 % band " + ", ".join(f"{k} {v:.3f}" for k, v in frac.items())
          + "; RMS(error/σ) per axis " + " ".join(f"{x:.2f}" for x in rms))
    assert all(f >= 0.90 for f in frac.values()), (frac, rms)
    assert np.all((rms >= 0.7) & (rms <= 1.5)), (frac, rms)
    if n_runs == 50:
        # The default ensemble is seeded, so its figures only move when the filter does: measured
        # NEES fractions pos 0.987 / vel 0.900 / att 0.933 (vel at the acceptance edge) and RMS
        # 0.99–1.06. The acceptance band [0.7, 1.5] alone lets a σ drift by 30 % from its error;
        # 0.9–1.15 fails when one moves by about a tenth.
        assert np.all((rms > 0.9) & (rms < 1.15)), (frac, rms)
