"""ROS 2 in and out: stamps in ROS time through the leap-second table, the solution as standard
messages in nav.mcap, TUM/KML/GPX/GeoJSON exports, and a standard ROS 2 bag replayed."""
import datetime as dt
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from gnss.gpstime import gps_s_to_log_ns, gps_s_to_utc_datetime, log_ns_to_gps_s
from gnss.leapseconds import GPS_UNIX_OFFSET_S, gps_minus_utc_s, gps_s_to_unix_s, unix_s_to_gps_s
from ins.cli.log import main as log_main
from ins.cli.replay import main as replay_main
from ins.config import mounting
from ins.log import LogReader, LogWriter
from ins.log import ros_pose
from ins.log import schemas as S
from ins.replay import load_log

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "drive-0708.mcap"
SPAN_S = 100.0  # 38 s static start (alignment) + about 60 s of driving


def _unix(s: str) -> float:
    return dt.datetime.fromisoformat(s).replace(tzinfo=dt.timezone.utc).timestamp()


# --- time ----------------------------------------------------------------------------------------
def test_leap_second_boundary_2017():
    """GPS − UTC steps from 17 to 18 s at 2017-01-01T00:00:00 UTC (IERS Bulletin C 52)."""
    t_b = _unix("2017-01-01T00:00:00") - GPS_UNIX_OFFSET_S + 18  # that instant in GPS seconds
    assert gps_minus_utc_s(t_b - 1e-3) == 17 and gps_minus_utc_s(t_b) == 18
    assert gps_s_to_unix_s(t_b) == _unix("2017-01-01T00:00:00")
    assert gps_s_to_unix_s(t_b - 2) == _unix("2016-12-31T23:59:59")
    assert gps_s_to_utc_datetime(t_b - 2).second == 59
    # exact round trip away from the inserted second itself (which POSIX time cannot name)
    for t in (t_b - 2.5, t_b + 0.25, t_b + 86400.0):
        assert unix_s_to_gps_s(gps_s_to_unix_s(t)) == t
    # a table, not a constant: 0 at the GPS epoch, 15 in 2010, 18 now
    assert gps_minus_utc_s(0.0) == 0
    assert gps_minus_utc_s(_unix("2010-06-01T00:00:00") - GPS_UNIX_OFFSET_S) == 15
    assert gps_minus_utc_s(_unix("2025-07-08T00:00:00") - GPS_UNIX_OFFSET_S) == 18


def test_new_logs_are_stamped_utc_and_old_logs_still_read(tmp_path):
    """A new log's header stamps are ROS time (UTC); a log stamped GPST as Unix (as written before
    the change; tests/vectors/gpst-stamped-log.mcap, 500 samples of the example drive) reads back
    with the same GPS times as its /imu/meta t_gps_s, to 1 µs (the ns rounding of a stamp and
    float64 at 1.4e9 s)."""
    old = LogReader(Path(__file__).parent / "vectors" / "gpst-stamped-log.mcap")
    assert old.stamps_gpst
    imu_old = old.imu()
    n0, t0_log, _ = old.summary()["/imu"]
    assert abs(t0_log - imu_old.t_s[0]) < 1e-6
    p = tmp_path / "new.mcap"
    with LogWriter(p, profiles=old.profiles, source="test", crash_safe=False) as w:
        w.write_imu(imu_old[:500])
        w.write_fix(old.fixes()[0])
    new = LogReader(p)
    assert not new.stamps_gpst and new.metadata["time"]["stamps"] == "utc"
    (_, m), = new.messages("/gnss/fix")
    fix0 = old.fixes()[0]
    stamp_s = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
    assert abs(stamp_s - (fix0.t_s + GPS_UNIX_OFFSET_S - 18)) < 1e-6  # 18 s behind GPST: UTC
    assert abs(new.summary()["/gnss/fix"][1] - fix0.t_s) < 1e-6
    np.testing.assert_allclose(new.imu().t_s, imu_old.t_s[:500], rtol=0, atol=1e-6)
    # /imu covariances: the profile's white-noise density² / dt on the diagonals, not zeros
    (_, im), = new.messages("/imu")[:1]
    dt_s = imu_old.dt_s[0]
    from ins.config import noise_model
    nm = noise_model(old.profiles["imu"])
    np.testing.assert_allclose(im.angular_velocity_covariance[0], nm.gyro_arw_rad_sqrt_s[0] ** 2 / dt_s, rtol=1e-12)
    np.testing.assert_allclose(im.linear_acceleration_covariance[8], nm.accel_vrw_mps_sqrt_s[2] ** 2 / dt_s, rtol=1e-12)
    assert im.angular_velocity_covariance[0] > 0


def test_stamp_helpers_agree_with_the_writer():
    t = np.array([1.4e9 + 0.123456789, np.nan])
    ns = gps_s_to_log_ns(t)
    assert ns[1] == 0
    assert abs(log_ns_to_gps_s(int(ns[0])) - t[0]) < 1e-6


# --- a replay of the first 100 s -----------------------------------------------------------------
@pytest.fixture(scope="module")
def example_part():
    r = LogReader(EXAMPLE)
    imu, fixes = r.imu(), r.fixes()
    t_end = imu.t_s[0] + SPAN_S
    return r.profiles, imu[imu.t_s < t_end], [f for f in fixes if f.t_s < t_end]


@pytest.fixture(scope="module")
def replayed(example_part, tmp_path_factory):
    profiles, imu, fixes = example_part
    d = tmp_path_factory.mktemp("ros")
    log = d / "short.mcap"
    with LogWriter(log, profiles=profiles, source="test", crash_safe=False) as w:
        w.write_imu(imu)
        for f in fixes:
            w.write_fix(f)
    out = d / "out"
    assert replay_main([str(log), "--out", str(out), "--export", "tum,kml,gpx,geojson", "--no-progress"]) == 0
    return log, out


def _decoded(path, topics):
    got = {}
    with open(path, "rb") as f:
        for sch, ch, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=topics):
            got.setdefault(ch.topic, (sch.name, []))[1].append(m)
    return got


def test_nav_mcap_holds_odometry_tf_static_and_fixes(replayed, example_part):
    """One nav.mcap has Odometry, /tf_static and the fixes, decodable by mcap_ros2's reader; the
    Odometry pose is the /nav/state solution in map ENU (to 1 mm) and base_link's x axis points
    along the solution's heading (to 1e-9)."""
    _, out = replayed
    nav = out / "nav.mcap"
    got = _decoded(nav, ["/nav/odom", "/tf_static", "/gnss/fix"])
    assert got["/nav/odom"][0] == "nav_msgs/msg/Odometry"
    assert got["/tf_static"][0] == "tf2_msgs/msg/TFMessage"
    assert got["/gnss/fix"][0] == "sensor_msgs/msg/NavSatFix"
    assert len(got["/gnss/fix"][1]) == len(example_part[2])
    r = LogReader(nav)
    sol = r.nav()
    odom = got["/nav/odom"][1]
    assert len(odom) == len(sol) > 100
    origin = ros_pose.origin_from_metadata(r.metadata["map_origin"])
    f0 = next(f for f in example_part[2] if f.usable)
    assert origin == pytest.approx((f0.lat_rad, f0.lon_rad, f0.h_m), abs=1e-12)
    p = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in odom])
    np.testing.assert_allclose(p, ros_pose.enu_position(sol, origin), atol=1e-3)
    assert odom[0].header.frame_id == "map" and odom[0].child_frame_id == "base_link"
    k = len(odom) - 1
    q = odom[k].pose.pose.orientation
    from scipy.spatial.transform import Rotation
    x_map = Rotation.from_quat([q.x, q.y, q.z, q.w]).apply([1.0, 0.0, 0.0])
    yaw, pitch = sol.rpy_rad[k, 2], sol.rpy_rad[k, 1]
    np.testing.assert_allclose(x_map, [np.sin(yaw) * np.cos(pitch), np.cos(yaw) * np.cos(pitch), np.sin(pitch)],
                               atol=1e-9)
    # pose covariance: the position σ² (E from N's σ and N from E's), per REP-103 ENU
    cov = np.asarray(odom[k].pose.covariance).reshape(6, 6)
    np.testing.assert_allclose(np.diag(cov)[:3], sol.sigma[k, [1, 0, 2]] ** 2, rtol=1e-12)
    # /tf_static: the antenna lever arm FRD → FLU, the IMU mounting
    tfs = got["/tf_static"][1][0].transforms
    ant = next(t for t in tfs if t.child_frame_id == "gnss_antenna")
    lev = mounting(r.profiles["mounting"]).lever_arm_b_m
    np.testing.assert_allclose([ant.transform.translation.x, ant.transform.translation.y,
                                ant.transform.translation.z], lev * [1, -1, -1], atol=1e-12)
    assert {t.child_frame_id for t in tfs} == {"imu", "gnss_antenna"}
    assert all(t.header.frame_id == "base_link" for t in tfs)


def test_tum_export_matches_the_solution(replayed):
    """DIR/trajectory.tum has every epoch of trajectory.csv; its positions are the solution in
    map ENU to 1 mm (printed to 0.1 mm), its times Unix UTC (GPS − 18 s) to 1 µs (printed to µs)."""
    _, out = replayed
    tum = np.loadtxt(out / "trajectory.tum")
    csv = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    assert tum.shape == (len(csv), 8)
    np.testing.assert_allclose(tum[:, 0], csv["t_gps_s"] + GPS_UNIX_OFFSET_S - 18, atol=1e-6)
    from ins.types import SolutionBatch
    sol = SolutionBatch(t_s=csv["t_gps_s"], lat_rad=np.radians(csv["lat_deg"]), lon_rad=np.radians(csv["lon_deg"]),
                        h_m=csv["h_m"], v_ned_mps=np.zeros((len(csv), 3)), rpy_rad=np.zeros((len(csv), 3)))
    origin = ros_pose.origin_from_metadata(LogReader(out / "nav.mcap").metadata["map_origin"])
    np.testing.assert_allclose(tum[:, 1:4], ros_pose.enu_position(sol, origin), atol=1e-3)
    np.testing.assert_allclose(np.linalg.norm(tum[:, 4:8], axis=1), 1.0, atol=1e-8)


def test_map_exports_and_ins_log_export(replayed, tmp_path):
    """KML, GPX and GeoJSON parse and carry the solution's lon/lat (to 1e-9°, as printed);
    ``ins-log export`` writes the same TUM poses from nav.mcap's 5 Hz /nav/state."""
    _, out = replayed
    csv = np.genfromtxt(out / "trajectory.csv", delimiter=",", names=True)
    gj = json.loads((out / "trajectory.geojson").read_text())
    c = np.array(gj["features"][0]["geometry"]["coordinates"])
    np.testing.assert_allclose(c[:, :2], np.column_stack([csv["lon_deg"], csv["lat_deg"]]), atol=2e-9)
    gpx = ET.parse(out / "trajectory.gpx").getroot()
    pts = gpx.findall(".//{http://www.topografix.com/GPX/1/1}trkpt")
    assert len(pts) == len(csv) and abs(float(pts[-1].get("lat")) - csv["lat_deg"][-1]) < 2e-9
    kml = ET.parse(out / "trajectory.kml").getroot()
    coords = kml.find(".//{http://www.opengis.net/kml/2.2}coordinates").text.split()
    assert len(coords) == len(csv)
    f = tmp_path / "nav.tum"
    assert log_main(["export", str(out / "nav.mcap"), "--format", "tum", "--out", str(f)]) == 0
    t5 = np.loadtxt(f)
    full = np.loadtxt(out / "trajectory.tum")
    k = np.searchsorted(full[:, 0], t5[:, 0])
    np.testing.assert_allclose(t5[:, 1:4], full[k, 1:4], atol=1e-3)
    assert not list(tmp_path.glob(".*.tmp"))  # written through a temporary name, none left


def _same_message(ours, theirs, path="msg"):
    """mcap_ros2's decoded message and rosbags' hold the same values, field by field (NaN equal
    to NaN; rosbags gives numeric arrays as numpy, mcap_ros2 as lists or bytes)."""
    if hasattr(ours, "__slots__"):
        for k in ours.__slots__:
            _same_message(getattr(ours, k), getattr(theirs, k), f"{path}.{k}")
    elif isinstance(ours, (list, tuple, bytes)) or isinstance(theirs, np.ndarray):
        if ours and hasattr(ours[0], "__slots__"):
            assert len(ours) == len(theirs), path
            for i, (a, b) in enumerate(zip(ours, theirs)):
                _same_message(a, b, f"{path}[{i}]")
        else:
            np.testing.assert_array_equal(np.asarray(theirs), np.frombuffer(ours, np.uint8) if isinstance(ours, bytes)
                                          else np.asarray(ours, dtype=np.asarray(theirs).dtype), err_msg=path)
    else:
        assert ours == theirs or (ours != ours and theirs != theirs), (path, ours, theirs)


def test_rosbags_reads_every_topic_of_nav_mcap_and_the_log(replayed):
    """An independent ROS 2 reader (rosbags: its own MCAP reader, its own CDR deserializer,
    the types from the schemas the file carries) reads every message of every topic of the
    replay's nav.mcap and of the recorded log, to the same values mcap_ros2 decodes."""
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    log, out = replayed
    for path in (out / "nav.mcap", log):
        ours = _decoded(path, None)
        with AnyReader([path]) as rd:
            assert {c.topic for c in rd.connections} == set(ours)
            got: dict[str, list] = {}
            for c, _, raw in rd.messages():
                got.setdefault(c.topic, []).append(rd.deserialize(raw, c.msgtype))
            types = {c.topic: c.msgtype for c in rd.connections}
        for topic, (schema, msgs) in ours.items():
            assert types[topic] == schema and len(got[topic]) == len(msgs) > 0, topic
            for a, b in zip(msgs, got[topic]):
                _same_message(a, b, topic)
    assert {"/nav/state", "/nav/odom", "/tf", "/tf_static", "/gnss/fix", "/nav/innovation", "/events"} <= set(
        _decoded(out / "nav.mcap", None))


# --- a standard ROS 2 bag in ---------------------------------------------------------------------
def _make_bag(path, imu, fixes, mnt, *, with_fix=True):
    """A ROS 2 bag as other tools record it: /imu/data (FLU body axes), /gps/fix, /gps/vel (ENU),
    header stamps and log times in system time (UTC), schemas from the standard definitions."""
    C = np.diag([1.0, -1.0, -1.0]) @ mnt.C_b_imu  # IMU axes → FLU body axes
    t_imu = imu.t_s + mnt.imu_time_offset_s  # the bag carries corrected times: no mounting profile
    with open(path, "wb") as f:
        w = Ros2Writer(f)
        s_imu = w.register_msgdef("sensor_msgs/msg/Imu", S.IMU)
        s_fix = w.register_msgdef("sensor_msgs/msg/NavSatFix", S.NAV_SAT_FIX)
        s_vel = w.register_msgdef("geometry_msgs/msg/TwistWithCovarianceStamped", S.TWIST_COV_STAMPED)

        def hdr(t):
            ns = gps_s_to_log_ns(t)
            return {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": "imu_link"}, ns

        w_flu, f_flu = imu.omega_ib_b_rps @ C.T, imu.f_ib_b_mps2 @ C.T
        for k in range(len(imu)):
            h, ns = hdr(t_imu[k])
            w.write_message("/imu/data", s_imu, {
                "header": h, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": [-1.0] + [0.0] * 8,
                "angular_velocity": dict(zip("xyz", w_flu[k].tolist())), "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": dict(zip("xyz", f_flu[k].tolist())),
                "linear_acceleration_covariance": [0.0] * 9}, log_time=ns + 2_000_000, publish_time=ns)
        for fx in fixes if with_fix else ():
            h, ns = hdr(fx.t_s)
            P = fx.pos_cov()
            T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
            w.write_message("/gps/fix", s_fix, {
                "header": h, "status": {"status": 0, "service": 1}, "latitude": float(np.degrees(fx.lat_rad)),
                "longitude": float(np.degrees(fx.lon_rad)), "altitude": float(fx.h_m),
                "position_covariance": (T @ P @ T.T).ravel().tolist(), "position_covariance_type": 3},
                log_time=ns + 30_000_000, publish_time=ns)
            vn, ve, vd = fx.v_ned_mps.tolist()
            cov = np.zeros((6, 6))
            cov[:3, :3] = T @ fx.vel_cov() @ T.T
            w.write_message("/gps/vel", s_vel, {"header": h, "twist": {
                "twist": {"linear": {"x": ve, "y": vn, "z": -vd}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
                "covariance": cov.ravel().tolist()}}, log_time=ns + 30_000_000, publish_time=ns)
        w.finish()


def test_standard_ros2_bag_replays_to_a_solution(example_part, replayed, tmp_path):
    """The same 100 s as a standard bag (topics named by --topics, FLU IMU, UTC stamps) replays;
    its fixes come back at the same GPS times (1 µs) with their covariance, and its last position
    agrees with the project-log replay to 0.5 m (the bag lacks the 5 cm lever arm and carries
    the IMU time offset pre-applied, so the two filters differ a little)."""
    profiles, imu, fixes = example_part
    bag = tmp_path / "bag.mcap"
    _make_bag(bag, imu, fixes, mounting(profiles["mounting"]))
    L = load_log(bag, topics={"imu": "/imu/data", "fix": "/gps/fix", "vel": "/gps/vel"})
    assert len(L.fixes) == len(fixes) and len(L.imu) == len(imu)
    np.testing.assert_allclose([f.t_s for f in L.fixes], [f.t_s for f in fixes], atol=1e-6)
    np.testing.assert_allclose(L.fixes[5].pos_cov_ned_m2, fixes[5].pos_cov(), rtol=1e-12)
    np.testing.assert_allclose(L.fixes[5].v_ned_mps, fixes[5].v_ned_mps, atol=1e-12)
    out = tmp_path / "out"
    # a car's mounting for the FLU IMU (heading from the GNSS course needs a wheeled platform)
    mnt = tmp_path / "ros-car.toml"
    mnt.write_text('kind = "mounting"\nname = "ros-car"\n[platform]\ntype = "wheeled"\n'
                   '[imu]\nimu_to_body_rpy_deg = [180.0, 0.0, 0.0]\n'
                   '[vehicle]\nbody_to_vehicle_rpy_deg = [0.0, -0.087, 0.0]\n')
    rc = replay_main([str(bag), "--out", str(out), "--topics", "imu=/imu/data,fix=/gps/fix,vel=/gps/vel",
                      "--imu-profile", "drive-0708-imu", "--gnss-profile", "drive-0708-rtk", "--mounting", str(mnt),
                      "--no-progress"])
    assert rc == 0
    a = LogReader(out / "nav.mcap").nav()
    b = LogReader(replayed[1] / "nav.mcap").nav()
    assert len(a) > 100
    from gnss.geodesy import geodetic_to_ned
    d = geodetic_to_ned(a.lat_rad[-1], a.lon_rad[-1], a.h_m[-1], b.lat_rad[-1], b.lon_rad[-1], b.h_m[-1])[0]
    assert np.hypot(d[0], d[1]) < 0.5, d
    # autodetection by type finds the same topics
    assert load_log(bag).fixes[3].t_s == L.fixes[3].t_s


def test_bag_without_gnss_exits_non_zero_naming_it(example_part, tmp_path, capsys):
    profiles, imu, fixes = example_part
    bag = tmp_path / "imu_only.mcap"
    _make_bag(bag, imu[:2000], fixes, mounting(profiles["mounting"]), with_fix=False)
    rc = replay_main([str(bag), "--out", str(tmp_path / "o"), "--imu-profile", "drive-0708-imu"])
    err = capsys.readouterr().err
    assert rc == 2 and "no GNSS input" in err and "sensor_msgs/msg/NavSatFix" in err
    rc = replay_main([str(bag), "--out", str(tmp_path / "o2"), "--topics", "imu=/imu/nope", "--imu-profile",
                      "drive-0708-imu"])
    assert rc == 2 and "/imu/nope" in capsys.readouterr().err


def test_evo_reads_the_tum_export_against_the_fixes(replayed, example_part):
    """evo (the trajectory-evaluation tool users bring) reads DIR/trajectory.tum and computes the
    APE against the log's fixes written as TUM in the same map ENU frame: the RTK fixes (1.4 cm)
    and the solution at the IMU differ by the 5 cm lever arm and the filter's own error in its
    first minutes (measured 8.7 cm rms over this 100 s stretch); bound 0.10 m: a frame, time or
    axis mistake in the export is metres, a GPS-time stamp finds no pose within 6 ms."""
    file_interface = pytest.importorskip("evo.tools.file_interface")
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D

    from ins.types import SolutionBatch

    _, out = replayed
    _, _, fixes = example_part
    est = file_interface.read_tum_trajectory_file(str(out / "trajectory.tum"))
    origin = ros_pose.origin_from_metadata(LogReader(out / "nav.mcap").metadata["map_origin"])
    fx = [f for f in fixes if f.valid]
    sol = SolutionBatch(t_s=np.array([f.t_s for f in fx]), lat_rad=np.array([f.lat_rad for f in fx]),
                        lon_rad=np.array([f.lon_rad for f in fx]), h_m=np.array([f.h_m for f in fx]),
                        v_ned_mps=np.zeros((len(fx), 3)), rpy_rad=np.zeros((len(fx), 3)))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(fx), 1))  # evo's order w, x, y, z
    ref = PoseTrajectory3D(positions_xyz=ros_pose.enu_position(sol, origin), orientations_quat_wxyz=q,
                           timestamps=gps_s_to_unix_s(sol.t_s))
    t0, t1 = est.timestamps[0], est.timestamps[-1]
    in_span = int(np.count_nonzero((ref.timestamps >= t0) & (ref.timestamps <= t1)))
    ref, est = sync.associate_trajectories(ref, est, max_diff=0.006)
    assert ref.num_poses >= 0.99 * in_span  # every fix while navigating finds its epoch
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    rmse = ape.get_statistic(metrics.StatisticsType.rmse)
    print(f"evo APE translation rmse {rmse:.4f} m over {ref.num_poses} fixes")
    assert rmse < 0.10, rmse


def test_vectorized_odometry_and_tf_are_byte_identical_to_the_generic_encoder():
    """The replay's /nav/odom and /tf (ros_pose.encode_odometry_tf, numpy rows) are the bytes
    mcap-ros2-support's Writer writes for odometry_messages / tf_messages of the same epochs,
    an unknown σ (NaN → variance 0) and a pitch near 90° included; and nothing for no epochs."""
    from cdr_reference import reference_cdr
    from ins.types import SolutionBatch

    rng = np.random.default_rng(11)
    n = 9
    sig = np.abs(rng.normal(size=(n, 15)))
    sig[2, 0] = np.nan
    rpy = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-np.pi, np.pi, n)])
    rpy[4, 1] = np.pi / 2 - 1e-9
    sol = SolutionBatch(1.436e9 + np.sort(rng.uniform(0, 500, n)), rng.uniform(0.6, 0.8, n),
                        rng.uniform(-1.9, -1.8, n), rng.uniform(1500, 1600, n), rng.normal(size=(n, 3)), rpy,
                        rng.normal(size=(n, 3)) * 1e-3, rng.normal(size=(n, 3)) * 1e-5, sig)
    origin = (0.7, -1.85, 1540.0)
    ns = gps_s_to_log_ns(sol.t_s)
    odom, tf = ros_pose.encode_odometry_tf(sol, origin, ns)
    dicts = ros_pose.odometry_messages(sol, origin, ns)
    assert odom == reference_cdr(*S.TOPICS["/nav/odom"], dicts)
    assert tf == reference_cdr(*S.TOPICS["/tf"], ros_pose.tf_messages(dicts))
    assert ros_pose.encode_odometry_tf(sol[:0], origin, ns[:0]) == ([], [])
