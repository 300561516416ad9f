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
"""
from __future__ import annotations

import numpy as np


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
    """[roll, pitch, yaw] in rad from C_bn (or a stack (N,3,3) → (N,3)); yaw in (−π, π]."""
    C = np.asarray(C_bn)
    roll = np.arctan2(C[..., 2, 1], C[..., 2, 2])
    pitch = -np.arcsin(np.clip(C[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(C[..., 1, 0], C[..., 0, 0])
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
    phi = np.asarray(phi, dtype=float)
    a = np.linalg.norm(phi)
    S = skew(phi)
    if a < 1e-8:
        return np.eye(3) + S + 0.5 * S @ S
    return np.eye(3) + np.sin(a) / a * S + (1 - np.cos(a)) / a**2 * S @ S


def rotvec_to_quat(phi: np.ndarray) -> np.ndarray:
    phi = np.asarray(phi, dtype=float)
    a = np.linalg.norm(phi)
    if a < 1e-8:
        q = np.array([1.0, 0.5 * phi[0], 0.5 * phi[1], 0.5 * phi[2]])
        return q / np.linalg.norm(q)
    s = np.sin(0.5 * a) / a
    return np.array([np.cos(0.5 * a), s * phi[0], s * phi[1], s * phi[2]])


def dcm_to_rotvec(C: np.ndarray) -> np.ndarray:
    """Rotation vector (rad) of a DCM; inverse of :func:`rotvec_to_dcm` for angles < π."""
    q = dcm_to_quat(C)
    v = q[1:]
    s = np.linalg.norm(v)
    if s < 1e-12:
        return 2.0 * v
    return 2.0 * np.arctan2(s, q[0]) * v / s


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
    the bundled example's recorder builds its matrix (see ../shared/data/README.md).
    """
    r, p, y = np.radians(np.asarray(rpy_deg, dtype=float))
    return rot_x(r) @ rot_y(p) @ rot_z(y)


def wrap_pi(a):
    """Wrap angle(s) to (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2 * np.pi)
