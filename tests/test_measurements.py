"""Measurement models: every H checked against a numerical derivative of its own ŷ.

With x the error (computed − true) and δz = ŷ − z, a correct H satisfies
ŷ(true ⊕ x) − ŷ(true) = H x + O(|x|²). Errors of 1e-4 (rad, m/s...) leave a second-order residual
of ~1e-7 relative: the tolerance 1e-3·|Hx| + 1e-9 catches any wrong sign, frame or missing term.
"""
import math

import numpy as np
import pytest

import oracles
from ins import eskf
from ins.nav import layout as L
from ins.nav.aids import gnss_position, gnss_velocity, heading, nhc, zaru, zupt
from ins.rotation import dcm_to_quat, euler_to_dcm, mounting_dcm, quat_to_dcm
from ins.strapdown import NOM_LEN
from ins.types import GnssFix


def _nominal(rng):
    nom = np.zeros(NOM_LEN)
    nom[0], nom[1], nom[2] = math.radians(40.0), math.radians(-105.0), 1600.0
    nom[3:6] = rng.normal(0, 8, 3)
    nom[6:10] = dcm_to_quat(euler_to_dcm(*rng.uniform(-0.4, 0.4, 2), rng.uniform(-3, 3)))
    nom[10:13] = rng.normal(0, 0.05, 3)
    nom[13:16] = rng.normal(0, 1e-3, 3)
    return nom


def _with_error(true, x):
    nom = true.copy()
    eskf.inject(nom, -x)  # inject subtracts its argument: true − (−x) = true ⊕ x
    return nom


def _check(f, seed=0, scale=1e-4):
    rng = np.random.default_rng(seed)
    true = _nominal(rng)
    for _ in range(5):
        x = rng.normal(0, scale, 15)
        x[0:6] *= 100.0  # metres and m/s: larger errors, same linearity
        y0, H, _ = f(true, np.zeros(15))
        y1, _, _ = f(_with_error(true, x), x)
        d = y1 - y0
        assert np.allclose(d, H @ x, rtol=1e-3, atol=1e-9), (d, H @ x)


FIX = GnssFix(t_s=0.0, lat_rad=math.radians(40.0) + 1e-6, lon_rad=math.radians(-105.0) - 1e-6, h_m=1601.0,
              v_ned_mps=np.array([1.0, 2.0, 0.1]), h_acc_m=0.5, v_acc_m=0.8, s_acc_mps=0.05)
LEVER = np.array([0.8, -0.3, -1.2])
NHC_POINT = np.array([-1.5, 0.1, 0.3])  # rear-axle centre from the IMU, body FRD (m)


def test_gnss_position_jacobian_with_lever_arm():
    _check(lambda nom, x: gnss_position(nom, FIX, LEVER))


def test_gnss_velocity_jacobian_with_lever_arm_rotation():
    omega_true = np.array([0.3, -0.2, 0.5])  # rad/s, true body rate
    # the filter uses the bias-corrected rate ω̂ = ω_raw − b̂_g = ω − δb_g
    _check(lambda nom, x: gnss_velocity(nom, FIX, LEVER, omega_true - x[12:15]))


F_RAW_B = np.array([1.5, -0.8, -9.6])  # raw specific force, body (m/s²): a car braking in a turn
AUG_TRUE = np.array([1.0, -0.3, -0.8, 0.12])  # lever arm (m), residual time offset Δ (s)


def _kinematic_accel(nom):
    """â^n = Ĉ(f̃ − b̂_a) + g^n, as the kernel forms it from the mean specific force."""
    from ins.strapdown import gravity_down

    return quat_to_dcm(nom[6:10]) @ (F_RAW_B - nom[10:13]) + np.array([0.0, 0.0, gravity_down(nom[0], nom[2])])


def _check_augmented(f, seed=0, scale=1e-4):
    """As _check on the 19-state error (the installation errors computed − true as well), by the
    central difference: the models have products of errors (δv·δΔ, φ·δl) whose second-order
    residual a one-sided difference leaves at 1e-3 of the smaller components; ±x cancels it."""
    rng = np.random.default_rng(seed)
    true = _nominal(rng)
    for _ in range(5):
        x = rng.normal(0, scale, L.N_X_AUG)
        x[0:6] *= 100.0
        x[L.X_LEVER:L.X_LEVER + 3] *= 100.0  # metres
        _, H, _ = f(true, AUG_TRUE, np.zeros(L.N_X_AUG))
        yp, _, _ = f(_with_error(true, x[:15]), AUG_TRUE + x[15:], x)
        ym, _, _ = f(_with_error(true, -x[:15]), AUG_TRUE - x[15:], -x)
        assert H.shape == (3, L.N_X_AUG)
        d = 0.5 * (yp - ym)
        assert np.allclose(d, H @ x, rtol=1e-3, atol=1e-9), (d, H @ x)
        assert np.all(np.abs(H[:, L.X_LEVER:]) > 0).any()  # the columns are there (the test can fail)


def test_augmented_gnss_position_jacobian():
    """Lever arm and time-offset columns (and the offset's terms on δv, φ, δb_a) of the position."""
    _check_augmented(lambda nom, aug, x: gnss_position(nom, FIX, aug[:3], dtau_s=aug[3],
                                                       a_n_mps2=_kinematic_accel(nom), n_states=L.N_X_AUG))


def test_augmented_gnss_velocity_jacobian():
    omega_true = np.array([0.3, -0.2, 0.5])
    _check_augmented(lambda nom, aug, x: gnss_velocity(nom, FIX, aug[:3], omega_true - x[12:15], dtau_s=aug[3],
                                                       a_n_mps2=_kinematic_accel(nom), n_states=L.N_X_AUG))


AUG_GNSS_TRUE = np.array([1.0, -0.3, -0.8, 0.12, 1.7, -2.2, 3.1])  # + the receiver's error NED (m)


def test_receiver_error_gnss_position_jacobian():
    """The receiver-error filter's position: ŷ gains b̂, ∂ŷ/∂δb = I, every other column as the
    installation filter's (central difference over all 22 error states)."""
    rng = np.random.default_rng(3)
    true = _nominal(rng)

    def f(nom, aug):
        return gnss_position(nom, FIX, aug[:3], dtau_s=aug[3], a_n_mps2=_kinematic_accel(nom), n_states=L.N_X_GNSS,
                             gnss_err_n_m=aug[4:7])[:2]

    for _ in range(5):
        x = rng.normal(0, 1e-4, L.N_X_GNSS)
        x[0:6] *= 100.0
        x[L.X_LEVER:L.X_LEVER + 3] *= 100.0
        x[L.X_GNSS:] *= 1e4  # metres
        _, H = f(true, AUG_GNSS_TRUE)
        yp, _ = f(_with_error(true, x[:15]), AUG_GNSS_TRUE + x[15:])
        ym, _ = f(_with_error(true, -x[:15]), AUG_GNSS_TRUE - x[15:])
        assert H.shape == (3, L.N_X_GNSS)
        assert np.allclose(0.5 * (yp - ym), H @ x, rtol=1e-3, atol=1e-9)
    np.testing.assert_array_equal(H[:, L.X_GNSS:], np.eye(3))
    y0, _ = f(true, np.zeros(7))
    y1, _ = f(true, np.r_[np.zeros(4), AUG_GNSS_TRUE[4:]])
    np.testing.assert_allclose(y1 - y0, AUG_GNSS_TRUE[4:], atol=1e-12)  # the fix is the antenna + b


def test_time_offset_prediction_is_the_state_at_the_fix_time():
    """ŷ with Δ is the antenna at t − Δ: for a constant acceleration the second-order Taylor
    prediction is exact, so a filter at t that is Δ ahead of GPS time predicts the fix of time t
    as p(t) − vΔ + ½aΔ² (here 0.3 s at 20 m/s braking at 3 m/s²: 6 m and 0.135 m)."""
    rng = np.random.default_rng(1)
    nom = _nominal(rng)
    nom[3:6] = [20.0, 0.0, 0.0]
    a_n = np.array([-3.0, 0.0, 0.0])
    d0, _, _ = gnss_position(nom, FIX, np.zeros(3))
    d1, _, _ = gnss_position(nom, FIX, np.zeros(3), dtau_s=0.3, a_n_mps2=a_n)
    assert np.allclose(d1 - d0, [-20.0 * 0.3 + 0.5 * -3.0 * 0.09, 0.0, 0.0], atol=1e-12)
    v0, _, _ = gnss_velocity(nom, FIX, np.zeros(3), np.zeros(3))
    v1, _, _ = gnss_velocity(nom, FIX, np.zeros(3), np.zeros(3), dtau_s=0.3, a_n_mps2=a_n)
    assert np.allclose(v1 - v0, [0.9, 0.0, 0.0], atol=1e-12)


def test_zupt_zaru_nhc_jacobians():
    _check(lambda nom, x: zupt(nom, 0.02))
    w_raw = np.array([1e-3, -2e-3, 5e-4])
    _check(lambda nom, x: zaru(nom, w_raw, 1e-4))
    C_vb = mounting_dcm([0.0, 1.5, -2.0])
    _check(lambda nom, x: nhc(nom, C_vb, 0.1, 0.1))
    # at the NHC point 1.5 m behind the IMU, turning: ŷ also moves with the gyro bias (ω̂ = ω − δb_g)
    omega_true = np.array([0.05, -0.02, 0.35])
    _check(lambda nom, x: nhc(nom, C_vb, 0.1, 0.1, 0.01, NHC_POINT, omega_true - x[12:15]))


def test_heading_jacobian_and_wrap():
    _check(lambda nom, x: heading(nom, 0.3, 0.01))
    nom = _nominal(np.random.default_rng(9))
    C = quat_to_dcm(nom[L.N_Q])
    yaw = math.atan2(C[1, 0], C[0, 0])
    # a measured heading on the other side of ±180° is a small innovation, not ≈ 2π
    dz, _, _ = heading(nom, yaw + 2 * math.pi - 0.01, 0.01)
    assert abs(dz[0] - 0.01) < 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_compiled_models_equal_the_numpy_oracles(seed):
    # The compiled models (ins.nav.aids) against independent numpy statements (tests/oracles.py):
    # same value, H and R to rounding (1e-12 relative: both are a few products of O(1) numbers).
    nom = _nominal(np.random.default_rng(seed))
    C_vb = mounting_dcm([0.5, 1.5, -2.0])
    w_raw = np.array([1e-3, -2e-3, 5e-4])
    pairs = [(zupt(nom, 0.02), oracles.zupt(nom, 0.02)),
             (zaru(nom, w_raw, 1e-4), oracles.zaru(nom, w_raw, 1e-4)),
             (nhc(nom, C_vb, 0.1, 0.2, 0.01), oracles.nhc(nom, C_vb, 0.1, 0.2, 0.01)),
             (nhc(nom, C_vb, 0.1, 0.2, 0.01, NHC_POINT, [0.1, -0.05, 0.3], 3e-4),
              oracles.nhc(nom, C_vb, 0.1, 0.2, 0.01, NHC_POINT, [0.1, -0.05, 0.3], 3e-4)),
             (heading(nom, 1.0, 0.02), oracles.heading(nom, 1.0, 0.02))]
    for (z1, H1, R1), (z2, H2, R2) in pairs:
        assert np.allclose(z1, z2, rtol=1e-12, atol=1e-15)
        assert np.allclose(H1, H2, rtol=1e-6 if H2.shape[0] == 1 else 1e-12, atol=1e-9)  # heading H: numeric
        assert np.allclose(R1, R2, rtol=1e-12, atol=0.0)


def test_position_measurement_value_and_R():
    rng = np.random.default_rng(3)
    nom = _nominal(rng)
    fix = GnssFix(0.0, nom[0], nom[1], nom[2], h_acc_m=0.01, v_acc_m=0.02)
    dz, H, R = gnss_position(nom, fix, np.zeros(3), sigma_floor_m=0.05)
    assert np.allclose(dz, 0.0, atol=1e-9)
    assert np.allclose(np.diag(R), [0.05**2, 0.05**2, 0.05**2])  # floor applied per axis
    dz, _, _ = gnss_position(nom, fix, LEVER)
    from ins.rotation import quat_to_dcm
    assert np.allclose(dz, quat_to_dcm(nom[6:10]) @ LEVER, atol=1e-9)  # antenna = IMU + C l


@pytest.mark.parametrize("point", [False, True])
def test_inloop_nhc_matches_measurement_module(point):
    # The sample loop's NHC update is the same model through the gated update (at the IMU, and
    # at an NHC point behind it with a turning rate and its noise)
    rng = np.random.default_rng(5)
    nom = _nominal(rng)
    P = np.diag(rng.uniform(0.01, 1.0, 15) ** 2)
    C_vb = mounting_dcm([0.0, 2.0, 1.0])
    l, w, w_var = (NHC_POINT, np.array([0.02, 0.01, 0.3]), 2e-4) if point else (np.zeros(3), np.zeros(3), 0.0)
    par = np.zeros(eskf.N_PAR)
    par[eskf.P_NHC_SIG_LAT], par[eskf.P_NHC_SIG_VERT] = 0.1, 0.05
    par[eskf.P_C_VB:eskf.P_C_VB + 9] = C_vb.ravel()
    par[L.P_NHC_POINT:L.P_NHC_POINT + 3] = l
    n1, P1 = nom.copy(), P.copy()
    dz, H, R = nhc(n1, C_vb, 0.1, 0.05, 0.0, l, w, w_var)
    eskf.kf_update(n1, P1, dz, H, R, 0.0, False)
    n2, P2 = nom.copy(), P.copy()
    from ins.rotation import quat_to_dcm
    eskf._nhc_update(n2, P2, quat_to_dcm(nom[6:10]), par, np.zeros(eskf.N_STATS, dtype=np.int64), 0.0, w, w_var,
                     np.empty(0))
    assert np.allclose(n1, n2, atol=1e-12)
    assert np.allclose(P1, P2, atol=1e-12)


@pytest.mark.parametrize("bad", ["nan_acc", "zero_floor"])
def test_non_finite_accuracy_floored_or_flagged(bad):
    fix = GnssFix(0.0, 0.7, 0.1, 10.0, h_acc_m=np.nan if bad == "nan_acc" else 0.0, v_acc_m=1.0)
    _, _, R = gnss_position(_nominal(np.random.default_rng(1)), fix, np.zeros(3), sigma_floor_m=0.02)
    assert np.all(np.isfinite(R)) and np.all(np.diag(R) >= 0.02**2)


def test_per_axis_floor_same_in_python_and_compiled_paths():
    # LEA-6T-like floors: 0.5 m horizontal, 0.8 m vertical; the fix claims 0.1 / 0.2 m. The
    # compiled batch (eskf.gnss_batch) floors in place with the same function _floor wraps
    from ins.measurements import _floor

    R = np.diag([0.1**2, 0.1**2, 0.2**2])
    floor = np.array([0.5, 0.5, 0.8])
    Rp = _floor(R, floor)
    Rc = R.copy()
    eskf._floor_cov(Rc, floor)
    assert np.allclose(np.diag(Rp), [0.25, 0.25, 0.64]) and np.allclose(Rp, Rc)
    # a scalar still floors every axis (the filter profile's default)
    assert np.allclose(np.diag(_floor(R, 0.15)), [0.0225, 0.0225, 0.04])


def test_receiver_profile_floors_replace_filter_defaults():
    from ins.config import loads_profile, resolve_profile
    from ins.measurements import gnss_sigma_floors

    fp = resolve_profile("filter", "filter")
    f_pos = fp.si("gnss.pos_sigma_floor_m")
    f_vel = fp.si("gnss.vel_sigma_floor_mps")
    # no receiver profile: the filter's defaults on every axis
    p, v = gnss_sigma_floors(fp, None)
    assert np.allclose(p, f_pos) and np.allclose(v, f_vel)
    # the LEA-6T states its own: 0.5 m horizontal, 0.8 m vertical, 0.05 m/s
    p, v = gnss_sigma_floors(fp, resolve_profile("lea-6t", "gnss"))
    assert np.allclose(p, [0.5, 0.5, 0.8]) and np.allclose(v, 0.05)
    # RTK fixed (drive-0708): 1 cm, below the filter's generic 2 cm, which it replaces
    p, v = gnss_sigma_floors(fp, resolve_profile("drive-0708-rtk", "gnss"))
    assert np.allclose(p, 0.01) and f_pos > 0.01 and np.allclose(v, f_vel)
    # a receiver that states only a horizontal floor: the same vertically
    g = loads_profile('kind = "gnss"\nname = "x"\n[accuracy]\nh_acc_floor_m = 0.3\n', "x.toml", "gnss")
    p, _ = gnss_sigma_floors(fp, g)
    assert np.allclose(p, 0.3)
