"""Entity paths and the default rerun layout (blueprint) of the navigation viewer.

The entity paths are a contract shared by :mod:`ins.viewer` (which logs them), the tests (which
count their rows in an ``.rrd``) and docs/viewer.md. Keep the three in step.

Timelines: ``time`` is a timestamp holding GPS time written as "GPST as Unix seconds" (the MCAP
``log_time`` convention of :mod:`gnss.gpstime`, so rerun and Foxglove show the same clock; it runs
18 s ahead of UTC). ``elapsed`` is a duration: seconds since the first epoch the sink saw, the
axis one wants for "how far after 30 s of outage".
"""
from __future__ import annotations

import rerun.blueprint as rrb

from gnss.gpstime import GPS_UNIX_OFFSET_S

TIMELINE = "time"
ELAPSED = "elapsed"

# 3D scene in a local NED frame (m) about the origin (first usable fix by default).
WORLD = "world"
WORLD_TRACK = "world/track"  # static LineStrips3D, strips split at outage edges
WORLD_TRUTH = "world/truth"  # static LineStrips3D
WORLD_GNSS = "world/gnss"  # static Points3D, colour = used / withheld / rejected-or-unusable
WORLD_BODY = "world/body"  # Transform3D per epoch: translation r_n, rotation q_nb (C_bn)
WORLD_BODY_AXES = "world/body/axes"  # static Arrows3D: body x (forward), y (right), z (down)

# Map (WGS-84 degrees).
MAP = "map"
MAP_TRACK = "map/track"  # static GeoLineStrings
MAP_TRUTH = "map/truth"
MAP_GNSS = "map/gnss"  # static GeoPoints
MAP_POSITION = "map/position"  # GeoPoints per epoch: the current position

# Time series.
ATTITUDE = "plots/attitude"  # /nav and /truth: roll, pitch in degrees
YAW = "plots/yaw"  # /nav and /truth: yaw (heading of body x) in degrees, wrapped to [0, 360)
VELOCITY = "plots/velocity"  # /nav and /truth: vN, vE, vD in m/s
BIAS_ACCEL = "plots/bias/accel_mg"  # body x, y, z, mg (1 mg = 9.80665e-3 m/s²)
BIAS_GYRO = "plots/bias/gyro_dph"  # body x, y, z, °/h
SIGMA_POS = "plots/sigma/position_m"  # 1σ N, E, D
SIGMA_VEL = "plots/sigma/velocity_mps"  # 1σ vN, vE, vD
SIGMA_ATT = "plots/sigma/attitude_deg"  # 1σ φN, φE, φD (tilt about N, E; heading about D)
ERROR = "plots/error"  # horizontal error vs truth and vs GNSS fixes (m) beside the filter's 3σ; N, E, D vs truth
INNOVATION = "plots/innovation"  # /<kind>: innovation components z (SI)
NIS = "plots/nis"  # /<kind>/accepted, /<kind>/rejected, /<kind>/gate
OUTAGE = "plots/outage"  # 1 while GNSS is withheld (drill) or lost, else 0
EVENTS = "events"  # /<kind>: TextLog (aligned, fix_rejected, fix_lost, reconnect, outage, ...)


def _time_series(origin: str, name: str, span_unix_s: tuple[float, float] | None) -> rrb.TimeSeriesView:
    # With the run's span known, the x axis starts on the whole run: without it rerun 0.41 opens
    # a file on a ~1 min window at the cursor (checked on screenshots). The span is absolute on
    # the "time" timeline; on "elapsed" a double click on a plot resets its zoom.
    axis = None
    if span_unix_s is not None:
        axis = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=span_unix_s[0]),
                                                     end=rrb.TimeRangeBoundary.absolute(seconds=span_unix_s[1])))
    return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=rrb.PlotLegend(corner="LeftTop", visible=True),
                              axis_x=axis)


def blueprint(has_truth: bool = False, *, scene: tuple | None = None, hidden_event_kinds=(),
              time_span_s: tuple[float, float] | None = None) -> rrb.Blueprint:
    """Default layout: 3D and map on the left, navigation plots in the middle, filter health
    (NIS, innovations, biases, outages, events) on the right. ``has_truth``: open the σ tabs on
    the error plot (truth or GNSS reference present).

    ``scene`` = (center_ned_m (3,), extent_m) places the 3D eye above the whole track, looking
    down at it from the south (north up on screen); without it (live) rerun frames the data itself.
    ``hidden_event_kinds`` are left out of the default event view (they stay in the file under
    ``events/<kind>``): a replay emits hundreds of per-sample IMU warnings that would bury
    "aligned" and "outage". ``time_span_s`` = (t0, t1) GPS s: the plots open on it (a file);
    without it (live) rerun chooses.
    """
    span = None
    if time_span_s is not None and time_span_s[1] > time_span_s[0]:
        pad = 0.01 * (time_span_s[1] - time_span_s[0])
        span = (time_span_s[0] - pad + GPS_UNIX_OFFSET_S, time_span_s[1] + pad + GPS_UNIX_OFFSET_S)
    ts = lambda origin, name: _time_series(origin, name, span)
    eye = None  # live (extent unknown): rerun frames the data itself
    if scene is not None:
        (cn, ce, cd), ext = scene
        ext = max(float(ext), 10.0)
        # above (−z is up in NED) and a little south of the centre: a tilted map-like overview
        eye = rrb.EyeControls3D(kind="Orbital", position=[cn - 0.6 * ext, ce, cd - 1.4 * ext],
                                look_target=[cn, ce, cd], eye_up=[0.0, 0.0, -1.0])
    nav_tabs = [
        ts(SIGMA_POS, "σ position (m)"),
        ts(SIGMA_VEL, "σ velocity (m/s)"),
        ts(SIGMA_ATT, "σ attitude (°)"),
    ]
    if has_truth:
        nav_tabs.insert(0, ts(ERROR, "error vs truth / GNSS (m)"))
    events_contents = ["+ $origin/**"] + [f"- $origin/{k}" for k in hidden_event_kinds]
    left = rrb.Vertical(
        rrb.Spatial3DView(origin=WORLD, name="track, local NED (m)", eye_controls=eye),
        rrb.MapView(origin=MAP, name="map", zoom=15.0),
        row_shares=[1, 1],
    )
    # Yaw alone: on one axis with roll and pitch its ±180° swings flattened them to a line.
    middle = rrb.Vertical(
        ts(ATTITUDE, "roll, pitch (°)"),
        ts(YAW, "yaw (°, 0 = north, 90 = east)"),
        ts(VELOCITY, "velocity NED (m/s)"),
        rrb.Tabs(*nav_tabs),
        row_shares=[2, 2, 2, 3],
    )
    right = rrb.Vertical(
        rrb.Tabs(ts(NIS, "NIS and gate"), ts(INNOVATION, "innovations (SI)")),
        rrb.Tabs(ts(BIAS_ACCEL, "accel bias (mg)"), ts(BIAS_GYRO, "gyro bias (°/h)")),
        ts(OUTAGE, "GNSS outage (1 = withheld)"),
        # No timeline column (rerun cuts its timestamp to "20…"): each row's text starts with
        # its seconds since the start and UTC (ins.viewer_math.event_time_labels), monospace.
        rrb.TextLogView(origin=EVENTS, name="events", contents=events_contents,
                        columns=rrb.TextLogColumns(timeline_columns=[ELAPSED], text_log_columns=["loglevel", "body"]),
                        format_options=rrb.TextLogFormat(monospace_body=True)),
        row_shares=[3, 3, 1, 2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, middle, right, column_shares=[4, 3, 3]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        # "following" puts the cursor on the latest data: a file opens at its end (the whole
        # track and the final pose), a live viewer keeps up with the present.
        rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="following"),
    )
