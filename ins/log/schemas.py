"""ROS 2 message definitions of the log's topics (the text MCAP stores as each schema).

Standard messages (sensor_msgs, geometry_msgs, rcl_interfaces) follow their ROS 2 definitions so
Foxglove and ``rerun`` understand them; ``ins_msgs/*`` are the project's own, self-described by
the schema text in the file, so any ROS 2 CDR reader decodes them too. See docs/log-format.md.
"""
from __future__ import annotations

SEP = "=" * 80

# --- byte offsets in the CDR payloads the compiled /imu extractors read (ins.log.stream) ------
#: CDR encapsulation header before the first field of every payload
CDR_ENCAPSULATION = 4
#: sensor_msgs/Imu: the header stamp (sec i32, nanosec u32) right after the encapsulation; the
#: payload ends in 37 float64 (orientation 4, its covariance 9, angular_velocity 3, covariance 9,
#: linear_acceleration 3, covariance 9), counted from the end because frame_id's length varies
IMU_STAMP = CDR_ENCAPSULATION
IMU_TAIL_DOUBLES = 37
IMU_OMEGA_FROM_END = 24 * 8  # angular_velocity: doubles 13..15 of the tail
IMU_F_FROM_END = 12 * 8  # linear_acceleration: doubles 25..27
IMU_MIN_PAYLOAD = CDR_ENCAPSULATION + 8 + IMU_TAIL_DOUBLES * 8
#: ins_msgs/ImuMeta: a fixed 58-byte tail, t_gps_s, dt_s, device_time_s (f8), seq (i8),
#: temp_c (3 f8), flags (u2)
IMU_META_TAIL = 58
IMU_META_MIN_PAYLOAD = CDR_ENCAPSULATION + 8 + IMU_META_TAIL

_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_VECTOR3 = "float64 x\nfloat64 y\nfloat64 z\n"
_QUAT = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"

_DEPS = {
    "builtin_interfaces/Time": _TIME,
    "std_msgs/Header": _HEADER,
    "geometry_msgs/Vector3": _VECTOR3,
    "geometry_msgs/Quaternion": _QUAT,
    "sensor_msgs/NavSatStatus": "int8 status\nuint16 service\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
}


def _msgdef(main: str, deps: list[str]) -> str:
    parts = [main.rstrip("\n")]
    for d in deps:
        parts.append(f"{SEP}\nMSG: {d}\n{_DEPS[d].rstrip()}")
    return "\n".join(parts) + "\n"


IMU = _msgdef(
    "std_msgs/Header header\n"
    "geometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
    "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
    "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
    ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Quaternion", "geometry_msgs/Vector3"],
)

IMU_META = _msgdef(
    "# Per-sample IMU facts that sensor_msgs/Imu has no field for. Same stamp as the /imu message.\n"
    "std_msgs/Header header\n"
    "float64 t_gps_s        # exact GPS time, s since 1980-01-06 (the stamp is GPST as Unix ns)\n"
    "float64 dt_s           # integration interval ending at t_gps_s\n"
    "float64 device_time_s  # raw device clock, unwrapped\n"
    "int64 seq              # device sequence counter (-1 unknown)\n"
    "float64[3] temp_c      # sensor temperatures (NaN unknown)\n"
    "uint16 flags           # ins.types FLAG_* bits: 1 new data, 2 alarm, 4 saturated, 8 repeated, 16 gap before, 32 invalid\n",
    ["std_msgs/Header", "builtin_interfaces/Time"],
)

RAW_FRAME = _msgdef(
    "# One raw device frame, byte for byte, as received: the log's source of truth.\n"
    "std_msgs/Header header\n"
    "float64 host_time_s    # host receive time (monotonic clock), s\n"
    "uint8[] data\n",
    ["std_msgs/Header", "builtin_interfaces/Time"],
)

NAV_SAT_FIX = _msgdef(
    "uint8 COVARIANCE_TYPE_UNKNOWN=0\nuint8 COVARIANCE_TYPE_APPROXIMATED=1\n"
    "uint8 COVARIANCE_TYPE_DIAGONAL_KNOWN=2\nuint8 COVARIANCE_TYPE_KNOWN=3\n"
    "std_msgs/Header header\nsensor_msgs/NavSatStatus status\n"
    "float64 latitude\nfloat64 longitude\nfloat64 altitude\n"
    "float64[9] position_covariance\nuint8 position_covariance_type\n",
    ["std_msgs/Header", "builtin_interfaces/Time", "sensor_msgs/NavSatStatus"],
)

TWIST_COV_STAMPED = _msgdef(
    "std_msgs/Header header\ngeometry_msgs/TwistWithCovariance twist\n",
    ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/TwistWithCovariance",
     "geometry_msgs/Twist", "geometry_msgs/Vector3"],
)

ODOMETRY = _msgdef(
    "std_msgs/Header header\nstring child_frame_id\n"
    "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose",
     "geometry_msgs/Point", "geometry_msgs/Quaternion", "geometry_msgs/TwistWithCovariance",
     "geometry_msgs/Twist", "geometry_msgs/Vector3"],
)

TF_MESSAGE = _msgdef(
    "geometry_msgs/TransformStamped[] transforms\n",
    ["geometry_msgs/TransformStamped", "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Transform",
     "geometry_msgs/Vector3", "geometry_msgs/Quaternion"],
)

GNSS_SOLUTION = _msgdef(
    "# A receiver epoch, lossless (ins.types.GnssFix). SI: radians, metres, m/s.\n"
    "std_msgs/Header header\n"
    "float64 t_gps_s\nint32 gps_week\nfloat64 tow_s\n"
    "float64 latitude_rad\nfloat64 longitude_rad\nfloat64 height_m    # ellipsoidal\n"
    "float64[3] v_ned_mps\n"
    "float64 h_acc_m\nfloat64 v_acc_m\nfloat64 s_acc_mps\n"
    "uint8 fix_type         # 0 none, 1 DR, 2 2D, 3 3D, 4 GNSS+DR, 5 time only\n"
    "uint8 num_sv\nbool valid\nuint8 carrier          # 0 none, 1 float, 2 fixed\n"
    "bool has_pos_cov\nfloat64[9] pos_cov_ned_m2\nbool has_vel_cov\nfloat64[9] vel_cov_ned_m2ps2\n"
    "float64 device_time_s\nstring source\n"
    "float64 arrival_gps_s  # ins-run: when the fix reached the navigator, GPS s (NaN unknown; absent in older logs)\n",
    ["std_msgs/Header", "builtin_interfaces/Time"],
)

NAV_STATE = _msgdef(
    "# Navigation solution (ins.types.SolutionBatch row). NED, SI; attitude as ZYX roll/pitch/yaw.\n"
    "std_msgs/Header header\n"
    "float64 t_gps_s\nfloat64 latitude_rad\nfloat64 longitude_rad\nfloat64 height_m\n"
    "float64[3] v_ned_mps\nfloat64[3] rpy_rad\n"
    "float64[3] accel_bias_mps2\nfloat64[3] gyro_bias_rps\n"
    "float64[15] sigma      # 1-sigma of the 15 error states (ins.states order)\n",
    ["std_msgs/Header", "builtin_interfaces/Time"],
)

INNOVATION = _msgdef(
    "std_msgs/Header header\nfloat64 t_gps_s\nstring kind\nfloat64[] z\nfloat64[] s_diag\n"
    "float64 nis\nbool accepted\n",
    ["std_msgs/Header", "builtin_interfaces/Time"],
)

LOG = _msgdef(
    "byte DEBUG=10\nbyte INFO=20\nbyte WARN=30\nbyte ERROR=40\nbyte FATAL=50\n"
    "builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\nstring file\n"
    "string function\nuint32 line\n",
    ["builtin_interfaces/Time"],
)

#: topic → (schema name, msgdef)
TOPICS: dict[str, tuple[str, str]] = {
    "/imu": ("sensor_msgs/msg/Imu", IMU),
    "/imu/meta": ("ins_msgs/msg/ImuMeta", IMU_META),
    "/imu/raw": ("ins_msgs/msg/RawFrame", RAW_FRAME),
    "/gnss/ubx": ("ins_msgs/msg/RawFrame", RAW_FRAME),
    "/gnss/fix": ("sensor_msgs/msg/NavSatFix", NAV_SAT_FIX),
    "/gnss/velocity": ("geometry_msgs/msg/TwistWithCovarianceStamped", TWIST_COV_STAMPED),
    "/gnss/solution": ("ins_msgs/msg/GnssSolution", GNSS_SOLUTION),
    "/nav/state": ("ins_msgs/msg/NavState", NAV_STATE),
    # live only: the output predictor's real-time state (ins/predictor.py, docs/live.md)
    "/nav/state_rt": ("ins_msgs/msg/NavState", NAV_STATE),
    "/nav/fix": ("sensor_msgs/msg/NavSatFix", NAV_SAT_FIX),
    # the solution as standard messages (REP-103/105: map ENU, base_link FLU; ins/log/ros_pose.py)
    "/nav/odom": ("nav_msgs/msg/Odometry", ODOMETRY),
    "/tf": ("tf2_msgs/msg/TFMessage", TF_MESSAGE),
    "/tf_static": ("tf2_msgs/msg/TFMessage", TF_MESSAGE),
    "/nav/innovation": ("ins_msgs/msg/Innovation", INNOVATION),
    "/truth/state": ("ins_msgs/msg/NavState", NAV_STATE),
    "/truth/fix": ("sensor_msgs/msg/NavSatFix", NAV_SAT_FIX),
    "/events": ("rcl_interfaces/msg/Log", LOG),
}
