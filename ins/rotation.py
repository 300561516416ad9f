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
The ones the filter and the smoother call per epoch are plain numpy (scipy's Rotation costs
several times more per single rotation); the rest delegate to scipy.spatial.transform.Rotation.
Every conversion is held against scipy in tests/test_rotation_scipy.py.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

#: scipy's scalar-last quaternion [x, y, z, w] → the project's [w, x, y, z]
_WXYZ = [3, 0, 1, 2]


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
    """q_nb = [w, x, y, z] from C_bn (Shepperd's method, w ≥ 0)."""
    C = np.asarray(C, dtype=float)
    tr = np.trace(C)
    cands = np.array([tr, C[0, 0], C[1, 1], C[2, 2]])
    i = int(np.argmax(cands))
    if i == 0:
        w = 0.5 * np.sqrt(1.0 + tr)
        q = np.array([w, (C[2, 1] - C[1, 2]) / (4 * w), (C[0, 2] - C[2, 0]) / (4 * w), (C[1, 0] - C[0, 1]) / (4 * w)])
    elif i == 1:
        x = 0.5 * np.sqrt(1.0 + 2 * C[0, 0] - tr)
        q = np.array([(C[2, 1] - C[1, 2]) / (4 * x), x, (C[0, 1] + C[1, 0]) / (4 * x), (C[0, 2] + C[2, 0]) / (4 * x)])
    elif i == 2:
        y = 0.5 * np.sqrt(1.0 + 2 * C[1, 1] - tr)
        q = np.array([(C[0, 2] - C[2, 0]) / (4 * y), (C[0, 1] + C[1, 0]) / (4 * y), y, (C[1, 2] + C[2, 1]) / (4 * y)])
    else:
        z = 0.5 * np.sqrt(1.0 + 2 * C[2, 2] - tr)
        q = np.array([(C[1, 0] - C[0, 1]) / (4 * z), (C[0, 2] + C[2, 0]) / (4 * z), (C[1, 2] + C[2, 1]) / (4 * z), z])
    return q if q[0] >= 0 else -q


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
    return Rotation.from_rotvec(np.asarray(phi, dtype=float)).as_matrix()


def rotvec_to_quat(phi: np.ndarray) -> np.ndarray:
    """[w, x, y, z] = [cos(|φ|/2), sin(|φ|/2) φ/|φ|] (w < 0 for |φ| > π, as given)."""
    return Rotation.from_rotvec(np.asarray(phi, dtype=float)).as_quat()[_WXYZ]


def dcm_to_rotvec(C: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of a DCM, of angle ≤ π; inverse of :func:`rotvec_to_dcm` for angles < π."""
    return Rotation.from_matrix(np.asarray(C, dtype=float)).as_rotvec()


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
    r, p, y = np.asarray(rpy_deg, dtype=float)
    return Rotation.from_euler("ZYX", [y, p, r], degrees=True).inv().as_matrix()


def wrap_pi(a):
    """Wrap angle(s) to (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2 * np.pi)
