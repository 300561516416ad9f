"""The solution as ROS poses: NED/FRD → REP-103/105 frames, and the standard messages built from it.

Frames (REP-103, REP-105): the world frame ``map`` is a local East-North-Up tangent plane about
an origin (the first usable GNSS fix, recorded in the log's ``map_origin`` metadata); the body
frame ``base_link`` is the project's body frame at the IMU point in Forward-Left-Up axes. The
project's solution is NED / Forward-Right-Down, so with

    T_enu_ned = [[0, 1, 0], [1, 0, 0], [0, 0, −1]]   (swap N and E, flip D)
    F_flu_frd = diag(1, −1, −1)                       (flip right and down)

a position is r_enu = T·r_ned, the orientation is R_map_base = T · C_bn · F (C_bn: body FRD →
NED, from the ZYX roll/pitch/yaw), and Odometry's twist is in ``child_frame_id`` axes (REP-105):
v_base = F · C_bnᵀ · v_ned. Quaternions are ROS order (x, y, z, w).
"""
from __future__ import annotations

import numpy as np
from gnss.geodesy import geodetic_to_ned
from ins.log.cdr import fixed_layout, fixed_rows, stamp_fields
from ins.nav.layout import S_ATT, S_POS, S_VEL
from ins.rotation import dcm_to_quat_stack, euler_to_dcm_stack
from ins.types import GnssFix, SolutionBatch

MAP_FRAME = "map"
BASE_FRAME = "base_link"
IMU_FRAME = "imu"
ANTENNA_FRAME = "gnss_antenna"

T_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
F_FLU_FRD = np.diag([1.0, -1.0, -1.0])
#: NED column order of an ENU vector of variances (E from N's σ, N from E's, U from D's)
_NED_TO_ENU = [1, 0, 2]
#: the project's scalar-first quaternion [w, x, y, z] → ROS's geometry_msgs order [x, y, z, w]
_XYZW = [1, 2, 3, 0]
#: variance written for a quantity the solution does not estimate (angular rate): "ignore it",
#: the robot_localization habit for unmeasured axes
UNKNOWN_VARIANCE = 1e6


def map_origin(sol: SolutionBatch, fixes: list[GnssFix] = ()) -> tuple[float, float, float]:
    """(lat_rad, lon_rad, h_m) of the ``map`` origin: the first usable fix, else the first epoch."""
    for f in fixes:
        if f.usable:
            return float(f.lat_rad), float(f.lon_rad), float(f.h_m)
    if len(sol) == 0:
        raise ValueError("no solution epoch and no usable fix to place the map origin at")
    return float(sol.lat_rad[0]), float(sol.lon_rad[0]), float(sol.h_m[0])


def origin_metadata(origin: tuple[float, float, float]) -> dict[str, str]:
    lat, lon, h = origin
    return {"frame": MAP_FRAME, "axes": "ENU", "latitude_deg": repr(float(np.degrees(lat))),
            "longitude_deg": repr(float(np.degrees(lon))), "height_m": repr(float(h)),
            "child_frame": BASE_FRAME, "child_axes": "FLU, IMU point"}


def origin_from_metadata(meta: dict[str, str]) -> tuple[float, float, float]:
    return (float(np.radians(float(meta["latitude_deg"]))), float(np.radians(float(meta["longitude_deg"]))),
            float(meta["height_m"]))


def C_bn_of(rpy_rad: np.ndarray) -> np.ndarray:
    """(N,3,3) body FRD → NED of ZYX roll, pitch, yaw (C_bn = Rz(ψ)·Ry(θ)·Rx(φ))."""
    return euler_to_dcm_stack(rpy_rad)


def enu_position(sol: SolutionBatch, origin: tuple[float, float, float]) -> np.ndarray:
    """(N,3) ENU metres of the solution about ``origin`` (exact, through ECEF)."""
    ned = geodetic_to_ned(sol.lat_rad, sol.lon_rad, sol.h_m, *origin)
    return ned @ T_ENU_NED.T


def quat_map_base(rpy_rad: np.ndarray) -> np.ndarray:
    """(N,4) x, y, z, w of base_link (FLU) in map (ENU)."""
    R = T_ENU_NED @ C_bn_of(rpy_rad) @ F_FLU_FRD
    return dcm_to_quat_stack(R)[:, _XYZW]


def _velocity_base(sol: SolutionBatch) -> tuple[np.ndarray, np.ndarray]:
    """(N,3) velocity in base_link axes and (N,3,3) its covariance from the NED velocity σ."""
    M = F_FLU_FRD @ np.transpose(C_bn_of(sol.rpy_rad), (0, 2, 1))
    v = np.einsum("nij,nj->ni", M, sol.v_ned_mps)
    var = np.nan_to_num(sol.sigma[:, S_VEL] ** 2)
    return v, np.einsum("nij,nj,nkj->nik", M, var, M)


def _msg_stamp(ns: int) -> dict:
    return {"sec": int(ns // 1_000_000_000), "nanosec": int(ns % 1_000_000_000)}


def _odometry_arrays(sol: SolutionBatch, origin) -> dict[str, np.ndarray]:
    """Per epoch: pose (position ENU, orientation xyzw), its 6×6 covariance (the position σ and
    the tilt σ about E, N, U, diagonal), twist (linear in base_link, angular zero) and its
    covariance (the velocity's; angular rate not in the solution: :data:`UNKNOWN_VARIANCE`),
    the covariances flat (36)."""
    n = len(sol)
    pose = np.column_stack([enu_position(sol, origin), quat_map_base(sol.rpy_rad)]) if n else np.zeros((0, 7))
    v, v_cov = _velocity_base(sol)
    i3 = np.arange(3)
    pc = np.zeros((n, 6, 6))
    pc[:, i3, i3] = np.nan_to_num(sol.sigma[:, S_POS] ** 2)[:, _NED_TO_ENU]
    pc[:, i3 + 3, i3 + 3] = np.nan_to_num(sol.sigma[:, S_ATT] ** 2)[:, _NED_TO_ENU]
    tc = np.zeros((n, 6, 6))
    tc[:, :3, :3] = v_cov
    tc[:, i3 + 3, i3 + 3] = UNKNOWN_VARIANCE
    return {"pose": pose, "pose_cov": pc.reshape(n, 36), "twist": np.column_stack([v, np.zeros((n, 3))]),
            "twist_cov": tc.reshape(n, 36)}


def odometry_messages(sol: SolutionBatch, origin, log_ns: np.ndarray) -> list[dict]:
    """nav_msgs/Odometry dicts of every epoch (:func:`_odometry_arrays`): pose in ``map``, twist
    in ``base_link``; what :func:`encode_odometry_tf` encodes, as the generic encoder takes it."""
    a = _odometry_arrays(sol, origin)
    out = []
    for k in range(len(sol)):
        p, t = a["pose"][k].tolist(), a["twist"][k].tolist()
        out.append({
            "header": {"stamp": _msg_stamp(log_ns[k]), "frame_id": MAP_FRAME}, "child_frame_id": BASE_FRAME,
            "pose": {"pose": {"position": dict(zip("xyz", p[:3])), "orientation": dict(zip("xyzw", p[3:]))},
                     "covariance": a["pose_cov"][k].tolist()},
            "twist": {"twist": {"linear": dict(zip("xyz", t[:3])), "angular": dict(zip("xyz", t[3:]))},
                      "covariance": a["twist_cov"][k].tolist()}})
    return out


#: nav_msgs/Odometry map → base_link: header, child, pose (position, orientation xyzw), its
#: covariance[36], twist (linear, angular), its covariance[36] (ins.log.cdr.fixed_layout)
_ODOMETRY = fixed_layout([("sec", "<i4", 1), ("nsec", "<u4", 1), ("fid", "string", MAP_FRAME),
                          ("child", "string", BASE_FRAME), ("pose", "<f8", 7), ("pose_cov", "<f8", 36),
                          ("twist", "<f8", 6), ("twist_cov", "<f8", 36)])
#: tf2_msgs/TFMessage of one map → base_link TransformStamped (count 1)
_TF = fixed_layout([("count", "<u4", 1), ("sec", "<i4", 1), ("nsec", "<u4", 1), ("fid", "string", MAP_FRAME),
                    ("child", "string", BASE_FRAME), ("transform", "<f8", 7)])


def encode_odometry_tf(sol: SolutionBatch, origin, log_ns: np.ndarray) -> tuple[list[bytes], list[bytes]]:
    """The CDR of :func:`odometry_messages` and of :func:`tf_messages` of them, built as numpy rows
    (byte-identical to the generic encoder, tests/test_ros_io.py): one Python dict per epoch
    cost a replay more than its filter."""
    a = _odometry_arrays(sol, origin)
    stamp = stamp_fields(log_ns)
    return (fixed_rows(_ODOMETRY, len(sol), {**stamp, **a}),
            fixed_rows(_TF, len(sol), {**stamp, "count": 1, "transform": a["pose"]}))


def _transform(ns: int, parent: str, child: str, t: np.ndarray, R: np.ndarray) -> dict:
    q = dcm_to_quat_stack(R)[0, _XYZW]
    return {"header": {"stamp": _msg_stamp(ns), "frame_id": parent}, "child_frame_id": child,
            "transform": {"translation": dict(zip("xyz", np.asarray(t, float).tolist())),
                          "rotation": dict(zip("xyzw", q.tolist()))}}


def tf_static_message(C_b_imu: np.ndarray, lever_arm_b_m: np.ndarray, ns: int) -> dict:
    """tf2_msgs/TFMessage of the mounting: base_link → imu (v_base = F·C_b_imu·v_imu; the IMU
    is the base_link origin) and base_link → gnss_antenna (the lever arm, FRD → FLU)."""
    return {"transforms": [
        _transform(ns, BASE_FRAME, IMU_FRAME, np.zeros(3), F_FLU_FRD @ np.asarray(C_b_imu, float)),
        _transform(ns, BASE_FRAME, ANTENNA_FRAME, F_FLU_FRD @ np.asarray(lever_arm_b_m, float), np.eye(3))]}


def tf_messages(odom: list[dict]) -> list[dict]:
    """/tf (map → base_link) of each Odometry message, for viewers that place frames by tf."""
    out = []
    for m in odom:
        pose = m["pose"]["pose"]
        out.append({"transforms": [{"header": m["header"], "child_frame_id": BASE_FRAME,
                                    "transform": {"translation": pose["position"], "rotation": pose["orientation"]}}]})
    return out
