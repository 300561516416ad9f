"""Attitude helpers: DCM, quaternion, ZYX Euler angles, rotation vectors.

Conventions (Groves 2013, ch. 2; Savage 1998):
- ``C_bn`` rotates body-frame (FRD) coordinates into the navigation frame (NED): x_n = C_bn x_b.
- Euler angles are ZYX (yaw ψ, then pitch θ, then roll φ): C_bn = Rz(ψ)ᵀ-style active form,
  C_bn = [[cθcψ, -cφsψ+sφsθcψ,  sφsψ+cφsθcψ],
          [cθsψ,  cφcψ+sφsθsψ, -sφcψ+cφsθsψ],
          [-sθ,   sφcθ,          cφcθ       ]].
- Quaternions are scalar-first [w, x, y, z], Hamilton product, q_nb ≡ C_bn.
- ``rot_x/rot_y/rot_z`` are *passive* elementary rotations (coordinate transforms), as in
  Groves eq. 2.19–2.21, which is how mounting rotations are usually quoted
  (the bundled example's: f_b = Rx(180°)·Ry(−6.79°)·Rz(185.35°)·f_imu).

Functions take single rotations ((3,3), (4,), (3,)) and where noted stacks ((N,3,3) ...).
The ones the filter, the smoother and the writers call are plain numpy (scipy's Rotation costs
several times more per single rotation, and importing scipy.spatial costs a replay ~0.5 CPU-s);
the rotation-vector maps delegate to scipy.spatial.transform.Rotation, imported when first used.
Every conversion is held against scipy in tests/test_rotation_scipy.py.
"""
from __future__ import annotations

import numpy as np

#: scipy's scalar-last quaternion [x, y, z, w] → the project's [w, x, y, z]
_WXYZ = [3, 0, 1, 2]


def _scipy_rotation():
    from scipy.spatial.transform import Rotation

    return Rotation


def skew(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric (cross-product) matrix: skew(a) @ b == cross(a, b)."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rot_x(a_rad: float) -> np.ndarray:
    """Passive rotation about x by a (coordinate transform into a frame rotated by +a)."""
    c, s = np.cos(a_rad), np.sin(a_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])


def rot_y(a_rad: float) -> np.ndarray:
    c, s = np.cos(a_rad), np.sin(a_rad)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def rot_z(a_rad: float) -> np.ndarray:
    c, s = np.cos(a_rad), np.sin(a_rad)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_to_dcm(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """C_bn from ZYX Euler angles (roll φ, pitch θ, yaw ψ); C_bn = (Rx(φ)Ry(θ)Rz(ψ))ᵀ."""
    return (rot_x(roll_rad) @ rot_y(pitch_rad) @ rot_z(yaw_rad)).T


def euler_to_dcm_stack(rpy_rad: np.ndarray) -> np.ndarray:
    """(N,3,3) C_bn of (N,3) ZYX [roll, pitch, yaw] (rad): :func:`euler_to_dcm` row by row."""
    rpy = np.atleast_2d(np.asarray(rpy_rad, dtype=float))
    cr, sr = np.cos(rpy[:, 0]), np.sin(rpy[:, 0])
    cp, sp = np.cos(rpy[:, 1]), np.sin(rpy[:, 1])
    cy, sy = np.cos(rpy[:, 2]), np.sin(rpy[:, 2])
    C = np.empty((rpy.shape[0], 3, 3))
    C[:, 0, 0] = cp * cy
    C[:, 0, 1] = -cr * sy + sr * sp * cy
    C[:, 0, 2] = sr * sy + cr * sp * cy
    C[:, 1, 0] = cp * sy
    C[:, 1, 1] = cr * cy + sr * sp * sy
    C[:, 1, 2] = -sr * cy + cr * sp * sy
    C[:, 2, 0] = -sp
    C[:, 2, 1] = sr * cp
    C[:, 2, 2] = cr * cp
    return C


def dcm_to_euler(C_bn: np.ndarray) -> np.ndarray:
    """[roll, pitch, yaw] in rad from C_bn (or a stack (N,3,3) → (N,3)); yaw in (−π, π].

    Pitch from atan2 (arcsin loses half the digits near ±90°); roll from the matrix with the yaw
    rotation taken out, Rz(ψ)ᵀC = Ry(θ)Rx(φ), so that the three angles give C back even at and
    near gimbal lock, where yaw and roll are each ill-defined and only roll ∓ yaw is fixed."""
    C = np.asarray(C_bn)
    yaw = np.arctan2(C[..., 1, 0], C[..., 0, 0])
    pitch = np.arctan2(-C[..., 2, 0], np.hypot(C[..., 0, 0], C[..., 1, 0]))
    c, s = np.cos(yaw), np.sin(yaw)
    roll = np.arctan2(s * C[..., 0, 2] - c * C[..., 1, 2], c * C[..., 1, 1] - s * C[..., 0, 1])
    return np.stack([roll, pitch, yaw], axis=-1)


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """C_bn from q_nb = [w, x, y, z] (normalized first)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ])


def dcm_to_quat(C: np.ndarray) -> np.ndarray:
    """q_nb = [w, x, y, z] from C_bn (Shepperd's method, w ≥ 0): :func:`dcm_to_quat_stack` of one."""
    return dcm_to_quat_stack(C)[0]


def dcm_to_quat_stack(C: np.ndarray) -> np.ndarray:
    """(N,4) [w, x, y, z] of (N,3,3) rotation matrices (or one (3,3)): Shepperd's method, each row
    solving for its largest component first, so no division is by less than ½; w ≥ 0."""
    C = np.asarray(C, dtype=float).reshape(-1, 3, 3)
    c00, c11, c22 = C[:, 0, 0], C[:, 1, 1], C[:, 2, 2]
    tr = c00 + c11 + c22
    branch = np.argmax(np.stack([tr, c00, c11, c22], axis=1), axis=1)
    d21, d02, d10 = C[:, 2, 1] - C[:, 1, 2], C[:, 0, 2] - C[:, 2, 0], C[:, 1, 0] - C[:, 0, 1]  # 4w·(x, y, z)
    s01, s02, s12 = C[:, 0, 1] + C[:, 1, 0], C[:, 0, 2] + C[:, 2, 0], C[:, 1, 2] + C[:, 2, 1]  # 4xy, 4xz, 4yz
    q = np.empty((C.shape[0], 4))
    m = branch == 0
    w = 0.5 * np.sqrt(1.0 + tr[m])
    q[m] = np.stack([w, d21[m] / (4 * w), d02[m] / (4 * w), d10[m] / (4 * w)], axis=1)
    m = branch == 1
    x = 0.5 * np.sqrt(1.0 + 2 * c00[m] - tr[m])
    q[m] = np.stack([d21[m] / (4 * x), x, s01[m] / (4 * x), s02[m] / (4 * x)], axis=1)
    m = branch == 2
    y = 0.5 * np.sqrt(1.0 + 2 * c11[m] - tr[m])
    q[m] = np.stack([d02[m] / (4 * y), s01[m] / (4 * y), y, s12[m] / (4 * y)], axis=1)
    m = branch == 3
    z = 0.5 * np.sqrt(1.0 + 2 * c22[m] - tr[m])
    q[m] = np.stack([d10[m] / (4 * z), s02[m] / (4 * z), s12[m] / (4 * z), z], axis=1)
    q[q[:, 0] < 0] *= -1.0
    return q


def quat_mult(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p ⊗ q (scalar first)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ])


def rotvec_to_dcm(phi: np.ndarray) -> np.ndarray:
    """Rodrigues: DCM of the rotation vector φ (rad), exp(skew(φ)), exact for any size."""
    return _scipy_rotation().from_rotvec(np.asarray(phi, dtype=float)).as_matrix()


def rotvec_to_quat(phi: np.ndarray) -> np.ndarray:
    """[w, x, y, z] = [cos(|φ|/2), sin(|φ|/2) φ/|φ|] (w < 0 for |φ| > π, as given)."""
    return _scipy_rotation().from_rotvec(np.asarray(phi, dtype=float)).as_quat()[_WXYZ]


def dcm_to_rotvec(C: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of a DCM, of angle ≤ π; inverse of :func:`rotvec_to_dcm` for angles < π."""
    return _scipy_rotation().from_matrix(np.asarray(C, dtype=float)).as_rotvec()


def orthonormalize(C: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (SVD), used after long propagation or a large correction."""
    U, _, Vt = np.linalg.svd(C)
    R = U @ Vt
    if np.linalg.det(R) < 0:
        U[:, -1] *= -1
        R = U @ Vt
    return R


def mounting_dcm(rpy_deg) -> np.ndarray:
    """IMU-to-body DCM from a profile's ``imu_to_body_rpy_deg`` = [r, p, y] (degrees).

    Defined as the passive sequence C = Rx(r)·Ry(p)·Rz(y) so that f_b = C·f_imu; this is how
    the bundled example's recorder builds its matrix (see ../shared/data/README.md). Passive
    elementary rotations are the inverses of active ones: C = (Rz(y)·Ry(p)·Rx(r))⁻¹ active, the
    transpose of :func:`euler_to_dcm` of the same angles.
    """
    r, p, y = np.radians(np.asarray(rpy_deg, dtype=float))
    return euler_to_dcm(r, p, y).T


def wrap_pi(a):
    """Wrap angle(s) to (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2 * np.pi)
