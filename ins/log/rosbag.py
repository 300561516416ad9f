"""Input from any ROS 2 bag (MCAP, CDR): standard sensor messages → the project's data model.

Accepted (REP-103/145 conventions):
- ``sensor_msgs/msg/Imu``: angular rate (rad/s) and specific force (m/s²) in the IMU's frame;
  ROS IMU frames are FLU (z up: +9.81 m/s² on z at rest), so a bag without the project's
  mounting profile gets one that turns FLU into the body's FRD (:data:`ROS_FLU_MOUNTING`).
- ``sensor_msgs/msg/NavSatFix``: degrees, height above the WGS-84 ellipsoid; the ENU
  ``position_covariance`` (type ≥ 1) → NED covariance; status −1 (no fix) → not usable.
- ``geometry_msgs/msg/TwistWithCovarianceStamped``: ENU velocity (REP-103) → NED, joined to the
  fix with the same stamp (within :data:`VEL_MATCH_S`).
Times are the messages' ``header.stamp`` (ROS time, UTC) converted to GPS time with the
leap-second table (gnss.leapseconds); MCAP log times are receive times and are not used.
Topics come from ``--topics imu=…,fix=…,vel=…`` or, without it, from the message types.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from gnss.gpstime import gps_s_to_week_tow
from ins.errors import InputError
from ins.log.cdr import ImuCodec
from ins.types import CARRIER_NONE, FIX_3D, FIX_NONE, GnssFix, ImuBatch

IMU_TYPE = "sensor_msgs/msg/Imu"
FIX_TYPE = "sensor_msgs/msg/NavSatFix"
VEL_TYPE = "geometry_msgs/msg/TwistWithCovarianceStamped"
ROLES = {"imu": IMU_TYPE, "fix": FIX_TYPE, "vel": VEL_TYPE}
#: the project's own solution / truth topics: NavSatFix, but not measurements
_NOT_INPUT = {"/nav/fix", "/truth/fix"}
#: a velocity belongs to the fix whose stamp is within this (s): receivers stamp both with the epoch
VEL_MATCH_S = 0.005
#: mounting profile for a bag without one: ROS FLU IMU axes → body FRD (roll 180°)
ROS_FLU_MOUNTING = ('kind = "mounting"\nname = "ros-flu-imu"\n'
                    '# sensor_msgs/Imu in REP-103 FLU axes: roll 180° makes them FRD\n'
                    "[imu]\nimu_to_body_rpy_deg = [180.0, 0.0, 0.0]\n")
_T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU ↔ NED (its own inverse)


def parse_topics(spec: str) -> dict[str, str]:
    """``"imu=/imu/data,fix=/gps/fix"`` → {"imu": "/imu/data", "fix": "/gps/fix"}."""
    out = {}
    for item in (s.strip() for s in spec.split(",") if s.strip()):
        role, sep, topic = item.partition("=")
        if not sep or role.strip() not in ROLES or not topic.strip():
            raise ValueError(f"--topics: '{item}' is not ROLE=TOPIC with ROLE one of {', '.join(ROLES)}")
        out[role.strip()] = topic.strip()
    return out


def find_topics(reader, topics: dict[str, str] | None = None) -> dict[str, str]:
    """Role → topic: the given ones (checked against the file), the rest by message type."""
    types = reader.schemas
    given = dict(topics or {})
    for role, topic in given.items():
        if topic not in types:
            raise InputError(f"{reader.path}: --topics {role}={topic}: no such topic in the file "
                             f"(topics: {', '.join(sorted(types)) or 'none'})")
        if types[topic] != ROLES[role]:
            raise InputError(f"{reader.path}: topic {topic} is {types[topic] or 'untyped'}, not the {ROLES[role]} "
                             f"that --topics {role}= needs")
    for role, typ in ROLES.items():
        if role in given:
            continue
        cands = sorted(t for t, ty in types.items() if ty == typ and t not in _NOT_INPUT and reader.count(t))
        if len(cands) > 1:
            raise InputError(f"{reader.path}: several {typ} topics ({', '.join(cands)}): choose one with "
                             f"--topics {role}=TOPIC")
        if cands:
            given[role] = cands[0]
    return given


@dataclass
class BagInput:
    imu: ImuBatch
    fixes: list[GnssFix]
    topics: dict[str, str]


def read_imu(reader, topic: str) -> ImuBatch:
    """sensor_msgs/Imu samples of ``topic`` in time order (header stamps, ROS time → GPS s)."""
    datas = reader._payloads(topic)
    ns, w, f = ImuCodec.decode_many(datas)  # the standard Imu layout: its 37 doubles end the payload
    t = reader._ns_to_gps(ns)  # the file's time scale: ROS time for other tools' bags
    o = np.argsort(t, kind="stable")
    return ImuBatch.from_rates(t[o], w[o], f[o])


def _velocities(reader, topic: str | None) -> tuple[np.ndarray, list]:
    if not topic:
        return np.zeros(0), []
    ts, vs = [], []
    for _, m in reader.messages(topic):
        lin = m.twist.twist.linear
        cov = np.asarray(m.twist.covariance, float).reshape(6, 6)[:3, :3]
        ts.append(reader._stamp_to_gps(m.header.stamp))
        vs.append((np.array([lin.y, lin.x, -lin.z]), _T @ cov @ _T.T))
    return np.asarray(ts), vs


def read_fixes(reader, fix_topic: str, vel_topic: str | None = None) -> list[GnssFix]:
    """NavSatFix (+ matching TwistWithCovarianceStamped) → GnssFix, in time order."""
    tv, vels = _velocities(reader, vel_topic)
    out = []
    for _, m in reader.messages(fix_topic):
        t = reader._stamp_to_gps(m.header.stamp)
        week, tow = gps_s_to_week_tow(t)
        cov = None
        if m.position_covariance_type >= 1:
            cov = _T @ np.asarray(m.position_covariance, float).reshape(3, 3) @ _T.T
        v, vcov, sacc = np.full(3, np.nan), None, np.nan
        if len(tv):
            k = int(np.argmin(np.abs(tv - t)))
            if abs(tv[k] - t) <= VEL_MATCH_S:
                v, vcov = vels[k]
                sacc = float(np.sqrt(max(np.mean(np.diag(vcov)), 0.0)))
        ok = m.status.status >= 0
        out.append(GnssFix(
            t_s=t, lat_rad=float(np.radians(m.latitude)), lon_rad=float(np.radians(m.longitude)), h_m=float(m.altitude),
            v_ned_mps=v, h_acc_m=float(np.sqrt(0.5 * (cov[0, 0] + cov[1, 1]))) if cov is not None else np.nan,
            v_acc_m=float(np.sqrt(cov[2, 2])) if cov is not None else np.nan, s_acc_mps=sacc,
            fix_type=FIX_3D if ok else FIX_NONE, gps_week=week, tow_s=tow, valid=ok, carrier=CARRIER_NONE,
            pos_cov_ned_m2=cov, vel_cov_ned_m2ps2=vcov, source=f"ros:{fix_topic}"))
    out.sort(key=lambda f: f.t_s)
    if vel_topic and not any(f.has_velocity for f in out):
        warnings.warn(f"{reader.path}: no {vel_topic} velocity has the stamp of a {fix_topic} fix (within "
                      f"{VEL_MATCH_S * 1e3:.0f} ms); fixes used without velocity")
    return out


def read_bag(reader, topics: dict[str, str] | None = None) -> BagInput:
    """IMU and fixes of a ROS 2 bag; InputError naming what is missing when either is absent."""
    roles = find_topics(reader, topics)
    have = ", ".join(f"{t} ({ty})" for t, ty in sorted(reader.schemas.items())) or "none"
    if "imu" not in roles:
        raise InputError(f"{reader.path}: no IMU input: no {IMU_TYPE} topic (topics: {have}); "
                         f"name one with --topics imu=TOPIC")
    if "fix" not in roles:
        raise InputError(f"{reader.path}: no GNSS input: no {FIX_TYPE} topic (topics: {have}); "
                         f"name one with --topics fix=TOPIC")
    return BagInput(read_imu(reader, roles["imu"]), read_fixes(reader, roles["fix"], roles.get("vel")), roles)
