"""Every public conversion of ins.rotation held against scipy.spatial.transform.Rotation, over
seeded random rotations and the gimbal-near attitudes (pitch within 1e-12 … 1e-3 rad of ±90°, and
exactly ±90°).

The dictionary between the two (ins/rotation.py's docstring gives the project's conventions):
- C_bn (x_n = C_bn x_b) is scipy's active matrix of the body → NED rotation;
- ZYX Euler (roll φ, pitch θ, yaw ψ) is scipy's intrinsic "ZYX" with angles [ψ, θ, φ];
- q_nb = [w, x, y, z] is scipy's scalar-last [x, y, z, w] reordered;
- rot_x/rot_y/rot_z are passive: the transpose (inverse) of scipy's active single-axis rotation;
- mounting_dcm([r, p, y]) = Rx(r)·Ry(p)·Rz(y) passive, f_b = C·f_imu.

Tolerance 1e-12 (matrices, quaternions, rotation vectors: both are a few float64 products of
O(1) numbers, so they agree to ~1e-15). Euler angles lose accuracy near gimbal lock as eps/cos θ
(roll and yaw are then defined only as roll ∓ yaw), so they are compared to 1e-12 where
|cos θ| ≥ 1e-3 and through the matrix they give back everywhere.
"""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ins import rotation as R

N = 300
ATOL = 1e-12


def _random(seed, n=N):
    return Rotation.random(n, random_state=seed)


def _gimbal_near(seed):
    """ZYX angles [ψ, θ, φ] with θ at and near ±90° and random roll and yaw."""
    rng = np.random.default_rng(seed)
    d = np.array([0.0, 1e-12, 1e-9, 1e-6, 1e-3])
    theta = np.concatenate([np.pi / 2 - d, -np.pi / 2 + d])
    n = len(theta)
    return np.column_stack([rng.uniform(-np.pi, np.pi, n), theta, rng.uniform(-np.pi, np.pi, n)])


def _rotations(seed):
    """Random rotations, the gimbal-near ones, the identity and exact half turns about each axis."""
    special = Rotation.from_rotvec(np.vstack([np.zeros(3), np.pi * np.eye(3)]))
    return Rotation.concatenate([_random(seed), Rotation.from_euler("ZYX", _gimbal_near(seed)), special])


def _wxyz(rot):
    return rot.as_quat()[..., [3, 0, 1, 2]]


def _same_quat(q, ref):
    """Equal as quaternions up to the sign (q and −q are one rotation)."""
    s = np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    np.testing.assert_allclose(q * s, ref, rtol=0, atol=ATOL)


@pytest.mark.parametrize("seed", range(3))
def test_euler_to_dcm(seed):
    ypr = np.vstack([_random(seed).as_euler("ZYX"), _gimbal_near(seed)])
    for (y, p, r), C in zip(ypr, Rotation.from_euler("ZYX", ypr).as_matrix()):
        np.testing.assert_allclose(R.euler_to_dcm(r, p, y), C, rtol=0, atol=ATOL)


@pytest.mark.parametrize("seed", range(3))
def test_dcm_to_euler(seed):
    rot = _rotations(seed)
    C = rot.as_matrix()
    rpy = R.dcm_to_euler(C)  # the stack at once
    assert rpy.shape == (len(rot), 3)
    np.testing.assert_array_equal(rpy[7], R.dcm_to_euler(C[7]))  # and one matrix alone
    # everywhere: the angles give the matrix back (at lock only roll ∓ yaw is defined)
    back = Rotation.from_euler("ZYX", rpy[:, ::-1]).as_matrix()
    np.testing.assert_allclose(back, C, rtol=0, atol=1e-9)
    assert np.all(np.abs(rpy[:, 1]) <= np.pi / 2) and np.all(np.abs(rpy[:, [0, 2]]) <= np.pi)
    # away from lock: the angles themselves, as scipy's (yaw may sit at ±π: compare wrapped)
    ok = np.cos(rpy[:, 1]) >= 1e-3
    assert ok.sum() > N
    ref = rot[ok].as_euler("ZYX")[:, ::-1]
    np.testing.assert_allclose(R.wrap_pi(rpy[ok] - ref), 0.0, rtol=0, atol=ATOL)


@pytest.mark.parametrize("seed", range(3))
def test_quat_to_dcm(seed):
    rot = _rotations(seed)
    scale = np.random.default_rng(seed).uniform(0.2, 5.0, len(rot))  # not normalized: normalized first
    for q, s, C in zip(_wxyz(rot), scale, rot.as_matrix()):
        np.testing.assert_allclose(R.quat_to_dcm(s * q), C, rtol=0, atol=ATOL)


@pytest.mark.parametrize("seed", range(3))
def test_dcm_to_quat(seed):
    rot = _rotations(seed)
    q = np.array([R.dcm_to_quat(C) for C in rot.as_matrix()])
    assert np.all(q[:, 0] >= 0)  # w ≥ 0, as scipy's canonical form
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, rtol=0, atol=ATOL)
    # a half turn (w = 0) has both signs canonical for w ≥ 0: compare up to the sign
    _same_quat(q, _wxyz(rot))
    np.testing.assert_allclose(q[:-3], rot[:-3].as_quat(canonical=True)[:, [3, 0, 1, 2]], rtol=0, atol=ATOL)


@pytest.mark.parametrize("seed", range(3))
def test_stacked_forms_equal_the_single_ones(seed):
    """euler_to_dcm_stack / dcm_to_quat_stack (the writers' vectorized forms) against scipy and
    row by row against the single-rotation functions; the rotations include the half turns and
    the gimbal-near ones, so every Shepperd branch is taken (asserted)."""
    ypr = np.vstack([np.random.default_rng(seed).uniform(-np.pi, np.pi, (N, 3)), _gimbal_near(seed)])
    rpy = ypr[:, ::-1]
    C = R.euler_to_dcm_stack(rpy)
    np.testing.assert_allclose(C, Rotation.from_euler("ZYX", ypr).as_matrix(), rtol=0, atol=ATOL)
    np.testing.assert_allclose(C, np.array([R.euler_to_dcm(*a) for a in rpy]), rtol=0, atol=ATOL)
    rot = _rotations(seed)
    Cs = rot.as_matrix()
    q = R.dcm_to_quat_stack(Cs)
    tr = np.trace(Cs, axis1=1, axis2=2)
    branches = np.argmax(np.column_stack([tr, Cs[:, 0, 0], Cs[:, 1, 1], Cs[:, 2, 2]]), axis=1)
    assert set(branches) == {0, 1, 2, 3}
    assert np.all(q[:, 0] >= 0)
    _same_quat(q, _wxyz(rot))
    np.testing.assert_allclose(q, np.array([R.dcm_to_quat(c) for c in Cs]), rtol=0, atol=ATOL)
    assert R.dcm_to_quat_stack(np.eye(3)).shape == (1, 4)


@pytest.mark.parametrize("seed", range(3))
def test_quat_mult_is_composition(seed):
    """q_ac = q_ab ⊗ q_bc is the rotation a ← b applied after b ← c: scipy's rot_ab * rot_bc."""
    a, b = _random(seed), _random(seed + 10)
    for qa, qb, ref in zip(_wxyz(a), _wxyz(b), _wxyz(a * b)):
        _same_quat(R.quat_mult(qa, qb), ref)


def _rotvecs(seed):
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(N, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, N - 8), [0.0, 1e-14, 1e-9, 1e-8, 2e-8, 1e-4, np.pi - 1e-6, 3.5]])
    return axes * angles[:, None]


@pytest.mark.parametrize("seed", range(3))
def test_rotation_vectors(seed):
    for phi in _rotvecs(seed):
        rot = Rotation.from_rotvec(phi)
        np.testing.assert_allclose(R.rotvec_to_dcm(phi), rot.as_matrix(), rtol=0, atol=ATOL)
        q = R.rotvec_to_quat(phi)
        np.testing.assert_allclose(q, _wxyz(rot), rtol=0, atol=ATOL)  # the same sign: w = cos(|φ|/2)
        if np.linalg.norm(phi) < np.pi:  # the rotation vector of a DCM is the one of angle ≤ π
            np.testing.assert_allclose(R.dcm_to_rotvec(rot.as_matrix()), phi, rtol=0, atol=1e-9)
        np.testing.assert_allclose(R.dcm_to_rotvec(rot.as_matrix()), rot.as_rotvec(), rtol=0, atol=1e-9)
        # the small-angle end, where a formula with 1/|φ| would lose digits
        if np.linalg.norm(phi) < 1e-4:
            np.testing.assert_allclose(R.dcm_to_rotvec(R.rotvec_to_dcm(phi)), phi, rtol=1e-6, atol=1e-20)


@pytest.mark.parametrize("a", np.linspace(-3.5, 3.5, 15))
def test_elementary_rotations_are_passive(a):
    for f, e in ((R.rot_x, "x"), (R.rot_y, "y"), (R.rot_z, "z")):
        np.testing.assert_allclose(f(a), Rotation.from_euler(e, a).inv().as_matrix(), rtol=0, atol=ATOL)


@pytest.mark.parametrize("seed", range(3))
def test_mounting_dcm_convention(seed):
    """mounting_dcm([r, p, y]°) = Rx(r)·Ry(p)·Rz(y) passive = C_bn of those angles, transposed."""
    rng = np.random.default_rng(seed)
    rpys = np.vstack([rng.uniform(-180, 180, (50, 3)), [[180.0, -6.79, 185.35], [0.0, 90.0, 0.0], [0.0, 0.0, 0.0]]])
    for rpy in rpys:
        r, p, y = np.radians(rpy)
        ref = Rotation.from_euler("x", r).inv() * Rotation.from_euler("y", p).inv() * Rotation.from_euler("z", y).inv()
        C = R.mounting_dcm(rpy)
        np.testing.assert_allclose(C, ref.as_matrix(), rtol=0, atol=ATOL)
        np.testing.assert_allclose(C, R.euler_to_dcm(r, p, y).T, rtol=0, atol=ATOL)
    # the bundled example's: IMU x forward-ish, z flipped (roll 180°), so f_b,z ≈ −f_imu,z
    C = R.mounting_dcm([180.0, -6.79, 185.35])
    assert C[2, 2] == pytest.approx(-np.cos(np.radians(6.79)), abs=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_orthonormalize_is_the_nearest_rotation(seed):
    """The SVD projection is Wahba's solution with the columns of C as the observations of the
    axes (argmax tr(RᵀC)), which scipy's align_vectors solves on its own."""
    rng = np.random.default_rng(seed)
    for C0 in _random(seed, 50).as_matrix():
        C = C0 + rng.normal(0, 1e-3, (3, 3))
        ref, _ = Rotation.align_vectors(C.T, np.eye(3))
        np.testing.assert_allclose(R.orthonormalize(C), ref.as_matrix(), rtol=0, atol=1e-10)


def test_skew_and_wrap():
    rng = np.random.default_rng(0)
    for a, b in rng.normal(size=(20, 2, 3)):
        np.testing.assert_allclose(R.skew(a) @ b, np.cross(a, b), rtol=0, atol=ATOL)
        # exp of the skew matrix is the rotation by that vector
        np.testing.assert_allclose(R.rotvec_to_dcm(a), Rotation.from_rotvec(a).as_matrix(), rtol=0, atol=ATOL)
    a = rng.uniform(-20, 20, 200)
    w = R.wrap_pi(a)
    assert np.all((w > -np.pi) & (w <= np.pi))
    np.testing.assert_allclose(w, np.angle(np.exp(1j * a)), rtol=0, atol=1e-12)
    assert R.wrap_pi(np.pi) == np.pi and R.wrap_pi(-np.pi) == np.pi
