"""rerun viewer sink: the navigation solution, GNSS fixes, filter health and events in rerun.

One code path for live and after-the-fact use: :class:`RerunSink` takes the pipeline's outputs
batch by batch (live: ``spawn`` a viewer or ``connect`` to one; ``save`` to an ``.rrd``; ``none``
does nothing), and :func:`write_rrd` is that sink fed once with a whole replay.

What goes where (entity paths and timelines: :mod:`ins.viewer_blueprint`, docs/viewer.md):

- time series go out through ``send_columns`` (one call per batch and entity, not one ``log``
  per epoch: a 100 000-epoch replay is a few dozen calls);
- the track, the truth and the GNSS fixes are *static* entities re-sent whole (decimated to
  10 Hz) when they changed: on ``close()``, and while live at most once a second (``spawn``,
  ``connect``) or every 30 s (``save``, so that a killed recorder still leaves a track without
  the file growing quadratically);
- the body pose is a ``Transform3D`` per epoch on ``world/body``; the body axes are static arrows
  under it, so the viewer moves them with the time cursor.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import rerun as rr

from gnss.geodesy import geodetic_to_ned
from gnss.gpstime import GPS_UNIX_OFFSET_S
from ins import viewer_blueprint as vb
from ins.errors import InputError, InsError
from ins.nav.layout import S_ATT, S_POS, S_VEL, X_POS
from ins.types import Event, GnssFix, Innovation, SolutionBatch
from ins.viewer_blueprint import blueprint
from ins.viewer_math import (TRACK_DT_S, chi2_gate, chi2_sf, decimate_mask, in_windows,  # noqa: F401 (re-exported)
                             event_time_labels, horizontal_sigma_m, innovation_table, lever_arm_ned, near_any,
                             nearest_index, roll_pitch_yaw_deg, rpy_to_quat_xyzw, split_by_windows)
from ins.viewer_static import StaticScene, log_static
from ins.viewer_style import (FIX_BAD_COLOR, FIX_RADII_UI, FIX_USED_COLOR, FIX_WITHHELD_COLOR,  # noqa: F401
                              OUTAGE_COLOR, TRACK_COLOR, TRUTH_COLOR, XYZ_COLORS, gnss_error_styles,
                              innovation_styles, solution_styles, truth_styles)

__all__ = ["RerunSink", "write_rrd", "send_run", "blueprint", "rpy_to_quat_xyzw", "split_by_windows", "MODES"]

MODES = ("spawn", "connect", "save", "none")

MPS2_PER_MG = 9.80665e-3
RPS_PER_DPH = np.pi / 180.0 / 3600.0

#: Minimum wall-clock interval between re-sends of the static entities, by mode.
RELOG_INTERVAL_S = {"spawn": 1.0, "connect": 1.0, "save": 30.0}
#: Event kinds with more rows than this are left out of write_rrd's default event view.
EVENT_VIEW_MAX = 50

_LEVELS = {"debug": "DEBUG", "info": "INFO", "warning": "WARN", "warn": "WARN", "error": "ERROR"}


def open_recording(mode: str, target: str | None, app_id: str, bp) -> rr.RecordingStream:
    """A recording stream sending to ``mode`` ("save" to the .rrd ``target``, "connect" to the
    viewer at ``target``, "spawn" a local viewer) with ``bp`` as its default blueprint."""
    rec = rr.RecordingStream(app_id)
    if mode == "save":
        if not target:
            raise InsError("rerun sink: mode 'save' needs a target .rrd path")
        parent = Path(target).resolve().parent
        if not parent.is_dir():
            raise InputError(f"{target}: cannot write the .rrd: directory {parent} does not exist")
        if not os.access(parent, os.W_OK):
            raise InputError(f"{target}: cannot write the .rrd: directory {parent} is not writable")
        rec.save(str(target), default_blueprint=bp)
    elif mode == "connect":
        rec.connect_grpc(target, default_blueprint=bp)
    else:
        rec.spawn(default_blueprint=bp)
    return rec


# --- the sink -----------------------------------------------------------------------------------
class RerunSink:
    """Incremental rerun output of the pipeline (see module docstring).

    ``mode``: "spawn" (start a local viewer), "connect" (``target`` = gRPC URL of a running viewer,
    default rerun's own ``rerun+http://127.0.0.1:9876/proxy``), "save" (``target`` = .rrd path)
    or "none" (every call returns at once). ``origin`` (lat_rad, lon_rad, h_m) of the local NED
    frame of the 3D view; default the first usable fix, else the first solution epoch.
    ``t0_s`` (GPS s) is zero of the ``elapsed`` timeline; default the first time logged.
    ``gate_prob`` is the filter's NIS gate probability (filter.toml ``gnss.gate_prob``), drawn as
    the gate line on the NIS plot. ``scene``, ``hidden_event_kinds`` and ``time_span_s`` go to
    :func:`blueprint`.
    """

    def __init__(self, mode: str = "none", target: str | None = None, app_id: str = "ins", *,
                 origin=None, t0_s: float | None = None, gate_prob: float = 0.9999,
                 has_truth: bool = False, recording_name: str | None = None, scene: tuple | None = None,
                 hidden_event_kinds=(), time_span_s: tuple[float, float] | None = None):
        if mode not in MODES:
            raise InsError(f"rerun sink: unknown mode {mode!r} (one of {', '.join(MODES)})")
        self.mode = mode
        self.target = target
        self.gate_prob = float(gate_prob)
        self._origin = None if origin is None else tuple(float(v) for v in origin)
        self._t0_s = t0_s
        self._closed = False
        #: set by close() when the viewer could not be reached (the caller prints it)
        self.warning = ""
        self._dirty = False
        self._last_relog = time.monotonic()
        self._scene = StaticScene()
        self._styled: set[str] = set()
        self._rec: rr.RecordingStream | None = None
        if mode == "none":
            return
        bp = blueprint(has_truth=has_truth, scene=scene, hidden_event_kinds=hidden_event_kinds, time_span_s=time_span_s)
        self._rec = open_recording(mode, target, app_id, bp)
        if recording_name:
            self._rec.send_recording_name(recording_name)
        self._log_styles()

    # -- context manager ------------------------------------------------------------------------
    def __enter__(self) -> "RerunSink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def enabled(self) -> bool:
        return self._rec is not None and not self._closed

    # -- plumbing -------------------------------------------------------------------------------
    def _idx(self, t_s: np.ndarray) -> list[rr.TimeColumn]:
        t_s = np.asarray(t_s, dtype=float)
        if self._t0_s is None:
            self._t0_s = float(np.min(t_s))
        return [
            rr.TimeColumn(vb.TIMELINE, timestamp=t_s + GPS_UNIX_OFFSET_S),
            rr.TimeColumn(vb.ELAPSED, duration=t_s - self._t0_s),
        ]

    def _series(self, path: str, t_s: np.ndarray, values: np.ndarray) -> None:
        self._rec.send_columns(path, indexes=self._idx(t_s), columns=rr.Scalars.columns(scalars=values))

    def _style(self, path: str, archetype) -> None:
        if path not in self._styled:
            self._styled.add(path)
            self._rec.log(path, archetype, static=True)

    def _log_styles(self) -> None:
        self._rec.log(vb.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_DOWN, static=True)  # NED: x N, y E, z down
        self._styles(solution_styles())

    def _styles(self, styles: dict) -> None:
        for path, archetype in styles.items():
            self._style(path, archetype)

    def _timed(self, t_s: np.ndarray, texts: list[str]) -> list[str]:
        # the time inside the row's text: rerun's timestamp column is cut to its first digits
        return [f"{lab}  {txt}" for lab, txt in zip(event_time_labels(t_s, self._t0_s), texts)]

    def _maybe_relog(self) -> None:
        if self._dirty and time.monotonic() - self._last_relog >= RELOG_INTERVAL_S[self.mode]:
            self._relog_static()

    def _attitude(self, which: str, t_s: np.ndarray, rpy_rad: np.ndarray) -> None:
        rp_deg, yaw_deg = roll_pitch_yaw_deg(rpy_rad)
        self._series(f"{vb.ATTITUDE}/{which}", t_s, rp_deg)
        self._series(f"{vb.YAW}/{which}", t_s, yaw_deg)

    def _set_origin(self, lat_rad: float, lon_rad: float, h_m: float) -> None:
        if self._origin is None and np.isfinite(lat_rad) and np.isfinite(lon_rad):
            self._origin = (float(lat_rad), float(lon_rad), float(h_m) if np.isfinite(h_m) else 0.0)

    def _ned(self, lat_rad, lon_rad, h_m) -> np.ndarray:
        return geodetic_to_ned(lat_rad, lon_rad, h_m, *self._origin)

    # -- public API -----------------------------------------------------------------------------
    def log_output(self, out) -> None:
        """A PipelineOutput (solution, innovations, events) in one call."""
        if out is None:
            return
        if getattr(out, "solution", None) is not None:
            self.log_solution(out.solution)
        self.log_innovations(getattr(out, "innovations", None) or [])
        self.log_events(getattr(out, "events", None) or [])

    def log_solution(self, sol: SolutionBatch) -> None:
        if not self.enabled or sol is None or len(sol) == 0:
            return
        t = np.asarray(sol.t_s, dtype=float)
        self._attitude("nav", t, sol.rpy_rad)
        self._series(vb.VELOCITY + "/nav", t, sol.v_ned_mps)
        self._series(vb.BIAS_ACCEL, t, sol.b_a_mps2 / MPS2_PER_MG)
        self._series(vb.BIAS_GYRO, t, sol.b_g_rps / RPS_PER_DPH)
        self._series(vb.SIGMA_POS, t, sol.sigma[:, S_POS])
        self._series(vb.SIGMA_VEL, t, sol.sigma[:, S_VEL])
        self._series(vb.SIGMA_ATT, t, np.degrees(sol.sigma[:, S_ATT]))
        # Epochs without a position (NaN before the first fix, say) stay in the series as gaps
        # but cannot be placed in the scene or on the map.
        ok = np.isfinite(sol.lat_rad) & np.isfinite(sol.lon_rad) & np.isfinite(sol.h_m)
        if not np.any(ok):
            return
        if not np.all(ok):
            sol, t = sol[ok], t[ok]
        self._set_origin(sol.lat_rad[0], sol.lon_rad[0], sol.h_m[0])
        ned = self._ned(sol.lat_rad, sol.lon_rad, sol.h_m)
        q = rpy_to_quat_xyzw(np.nan_to_num(sol.rpy_rad))  # unknown attitude drawn level, north
        self._rec.send_columns(vb.WORLD_BODY, indexes=self._idx(t),
                               columns=rr.Transform3D.columns(translation=ned, quaternion=q))
        self._rec.send_columns(vb.MAP_POSITION, indexes=self._idx(t),
                               columns=rr.GeoPoints.columns(positions=np.degrees(np.stack([sol.lat_rad, sol.lon_rad], -1))))
        if self._scene.truth is not None:
            self._log_error(sol, ned)
        keep, self._scene.track_last_bin = decimate_mask(t, self._scene.track_last_bin)
        self._scene.track.append(np.stack([t, sol.lat_rad, sol.lon_rad, sol.h_m], -1)[keep])
        self._dirty = True
        self._maybe_relog()

    def _log_error(self, sol: SolutionBatch, ned: np.ndarray) -> None:
        """Solution minus truth (interpolated to the solution epochs; none outside the truth span)."""
        tr = self._scene.truth
        t = np.asarray(sol.t_s, dtype=float)
        m = (t >= tr.t_s[0]) & (t <= tr.t_s[-1])
        if not np.any(m):
            return
        ref = [np.interp(t[m], tr.t_s, getattr(tr, k)) for k in ("lat_rad", "lon_rad", "h_m")]
        err = ned[m] - self._ned(*ref)  # both in the one local frame: < 1e-3 relative within 5 km
        self._series(vb.ERROR + "/ned_m", t[m], err)
        sig_h = horizontal_sigma_m(sol.sigma[m, X_POS], sol.sigma[m, X_POS + 1])
        self._series(vb.ERROR + "/horizontal_m", t[m], np.hypot(err[:, 0], err[:, 1]))
        self._series(vb.ERROR + "/horizontal_3sigma_m", t[m], 3.0 * sig_h)

    def log_gnss_errors(self, sol: SolutionBatch, fixes: list[GnssFix], lever_arm_b_m=None) -> None:
        """Horizontal distance from the solution's antenna point to each usable fix, beside the
        filter's per-axis 3σ (:func:`horizontal_sigma_m`): during a drill the drift against the
        withheld fixes, elsewhere the residual to the fused ones. The antenna point is the IMU
        position interpolated to the fix's time plus C_bn · ``lever_arm_b_m`` (body FRD, m; the
        mounting profile's ``antenna.lever_arm_b_m``) at the nearest epoch; without it (None)
        the IMU point is compared and a lever arm of L m shows as up to L m here."""
        if not self.enabled or sol is None or len(sol) < 2 or not fixes:
            return
        ok = np.isfinite(sol.lat_rad) & np.isfinite(sol.lon_rad) & np.isfinite(sol.h_m) & np.isfinite(sol.t_s)
        if np.sum(ok) < 2:
            return
        sol = sol[ok]
        order = np.argsort(sol.t_s, kind="stable")
        ts = np.asarray(sol.t_s, dtype=float)[order]
        fx = np.array([(f.t_s, f.lat_rad, f.lon_rad, f.h_m) for f in fixes if f.usable and np.isfinite(f.h_m)])
        if len(fx) == 0:
            return
        fx = fx[(fx[:, 0] >= ts[0]) & (fx[:, 0] <= ts[-1])]
        if len(fx) == 0:
            return
        self._set_origin(fx[0, 1], fx[0, 2], fx[0, 3])
        at = lambda a: np.interp(fx[:, 0], ts, np.asarray(a, dtype=float)[order])
        err = self._ned(at(sol.lat_rad), at(sol.lon_rad), at(sol.h_m)) - self._ned(fx[:, 1], fx[:, 2], fx[:, 3])
        if lever_arm_b_m is not None:
            err += lever_arm_ned(np.asarray(sol.rpy_rad)[order][nearest_index(ts, fx[:, 0])], lever_arm_b_m)
        sig_h = horizontal_sigma_m(at(sol.sigma[:, X_POS]), at(sol.sigma[:, X_POS + 1]))
        self._styles(gnss_error_styles())
        self._series(vb.ERROR + "/gnss_horizontal_m", fx[:, 0], np.hypot(err[:, 0], err[:, 1]))
        self._series(vb.ERROR + "/gnss_horizontal_3sigma_m", fx[:, 0], 3.0 * sig_h)

    def log_truth(self, truth: SolutionBatch) -> None:
        """A reference trajectory (/truth of a log, or the simulator's): drawn in grey beside the
        solution and subtracted from it on the error plot. Log it before the solution."""
        if not self.enabled or truth is None or len(truth) == 0:
            return
        ok = np.isfinite(truth.t_s) & np.isfinite(truth.lat_rad) & np.isfinite(truth.lon_rad) & np.isfinite(truth.h_m)
        if not np.any(ok):
            return
        truth = truth if np.all(ok) else truth[ok]
        t = np.asarray(truth.t_s, dtype=float)
        self._scene.truth = truth
        self._set_origin(truth.lat_rad[0], truth.lon_rad[0], truth.h_m[0])
        self._styles(truth_styles())
        self._attitude("truth", t, truth.rpy_rad)
        self._series(vb.VELOCITY + "/truth", t, truth.v_ned_mps)
        self._dirty = True

    def log_fixes(self, fixes: list[GnssFix]) -> None:
        if not self.enabled or not fixes:
            return
        for f in fixes:
            if f.usable:
                self._set_origin(f.lat_rad, f.lon_rad, f.h_m)
            if np.isfinite(f.lat_rad) and np.isfinite(f.lon_rad):
                self._scene.fixes.append((float(f.t_s), float(f.lat_rad), float(f.lon_rad), float(f.h_m), bool(f.usable)))
        self._dirty = True
        self._maybe_relog()

    def log_innovations(self, innovations: list[Innovation]) -> None:
        if not self.enabled or not innovations:
            return
        by_kind: dict[str, list[Innovation]] = {}
        for inn in innovations:
            by_kind.setdefault(inn.kind, []).append(inn)
        for kind, rows in by_kind.items():
            t, z, dof, nis, acc = innovation_table(rows)
            kp = escape(kind)
            self._styles(innovation_styles(kind, kp, z.shape[1], self.gate_prob))
            self._series(f"{vb.INNOVATION}/{kp}", t, z)
            if np.any(acc):
                self._series(f"{vb.NIS}/{kp}/accepted", t[acc], nis[acc])
            if np.any(~acc):
                self._series(f"{vb.NIS}/{kp}/rejected", t[~acc], nis[~acc])
                if kind.startswith("gnss"):
                    self._scene.rejected_fix_t.extend(t[~acc].tolist())
                    self._dirty = True
            self._series(f"{vb.NIS}/{kp}/gate", t, chi2_gate(dof, self.gate_prob))
        self._maybe_relog()

    def log_events(self, events: list[Event]) -> None:
        """Events as TextLog rows under ``events/<kind>``: one entity per kind, so the viewer
        can hide a chatty kind (per-sample IMU warnings) without losing "aligned" or "reconnect"."""
        if not self.enabled or not events:
            return
        by_kind: dict[str, list[Event]] = {}
        for e in events:
            by_kind.setdefault(str(e.kind), []).append(e)
        for kind, evs in by_kind.items():
            t = np.array([e.t_s for e in evs], dtype=float)
            idx = self._idx(t)  # sets t0 when this is the first time logged
            self._rec.send_columns(f"{vb.EVENTS}/{escape(kind)}", indexes=idx, columns=rr.TextLog.columns(
                text=self._timed(t, [e.text for e in evs]), level=[_LEVELS.get(str(e.level).lower(), "INFO") for e in evs]))

    def mark_outage(self, t0_s: float, t1_s: float) -> None:
        """A GNSS outage window [t0, t1] (GPS s): a 0/1 step series, two log lines, and the
        solution track drawn in orange inside it (fixes inside drawn grey, as withheld)."""
        if not self.enabled:
            return
        t0_s, t1_s = float(t0_s), float(t1_s)
        if not (np.isfinite(t0_s) and np.isfinite(t1_s)) or t1_s < t0_s:
            raise InsError(f"rerun sink: outage window [{t0_s}, {t1_s}] is not a finite, ordered interval")
        first = not self._scene.outages
        self._scene.outages.append((t0_s, t1_s))
        ts = [t0_s, t1_s]
        vals = [1.0, 0.0]
        if first and self._t0_s is not None and self._t0_s < t0_s:
            ts, vals = [self._t0_s] + ts, [0.0] + vals
        self._series(vb.OUTAGE, np.array(ts), np.array(vals))
        length = t1_s - t0_s
        t = np.array([t0_s, t1_s])
        self._rec.send_columns(vb.EVENTS + "/outage", indexes=self._idx(t), columns=rr.TextLog.columns(
            text=self._timed(t, [f"GNSS withheld for {length:.1f} s", f"GNSS back after {length:.1f} s"]),
            level=["WARN", "INFO"]))
        self._dirty = True

    def close(self) -> None:
        if self._closed:
            return
        if self._rec is not None:
            try:
                self._relog_static()
                self._rec.flush()
            except RuntimeError as e:  # e.g. "gRPC has been unable to connect for 6s"
                # A viewer that went away must not fail a replay whose log and CSV are written:
                # say so in .warning for the command to print, and drop the viewer's data.
                self.warning = f"rerun {self.mode} {self.target or ''}: {e}; the viewer's data were dropped".replace("  ", " ")
            finally:
                self._rec.disconnect()
        self._closed = True

    # -- static entities ------------------------------------------------------------------------
    def _relog_static(self) -> None:
        self._last_relog = time.monotonic()
        self._dirty = False
        if self._origin is None:
            return
        log_static(self._rec, self._scene, self._ned)


def escape(part: str) -> str:
    """One entity-path part from a free-form name (innovation kinds are short tags)."""
    return rr.escape_entity_path_part(str(part)) if part else "unnamed"


def write_rrd(path, solution: SolutionBatch, fixes: list[GnssFix], innovations: list[Innovation],
              events: list[Event], outages=(), truth: SolutionBatch | None = None, origin=None,
              *, gate_prob: float = 0.9999, app_id: str = "ins", recording_name: str | None = None,
              lever_arm_b_m=None):
    """Write a whole run (replay or drill) to an .rrd with the default blueprint; returns path.

    ``origin`` (lat_rad, lon_rad, h_m) of the 3D view's NED frame, default the first usable fix
    (else the first placed solution epoch). ``outages`` are [(t0_s, t1_s)] GPS-time windows in
    which GNSS was withheld. ``lever_arm_b_m``: the mounting's IMU-to-antenna lever arm (body,
    m) for the distance-to-fix plot. See :func:`send_run`.
    """
    send_run("save", str(path), solution, fixes, innovations, events, outages, truth, origin,
             gate_prob=gate_prob, app_id=app_id, recording_name=recording_name, lever_arm_b_m=lever_arm_b_m)
    return path


def send_run(mode: str, target: str | None, solution: SolutionBatch, fixes: list[GnssFix],
             innovations: list[Innovation], events: list[Event], outages=(), truth: SolutionBatch | None = None,
             origin=None, *, gate_prob: float = 0.9999, app_id: str = "ins",
             recording_name: str | None = None, lever_arm_b_m=None) -> RerunSink:
    """A whole run to any sink mode ("save" = :func:`write_rrd`, "spawn" for ``--viewer``).

    Knowing the whole run, it aims the 3D eye at the whole track, opens the plots on the whole
    run, adds the distance from the antenna point (``lever_arm_b_m``) to every GNSS fix
    (:meth:`RerunSink.log_gnss_errors`), and leaves
    event kinds with more than EVENT_VIEW_MAX rows out of the default event view (saying so in
    one ``events/viewer`` line). Returns the closed sink: its ``.warning`` says whether a viewer
    could not be reached.
    """
    solution = solution if solution is not None else SolutionBatch.empty()
    times = [float(np.min(s.t_s)) for s in (solution, truth) if s is not None and len(s)]
    times += [float(f.t_s) for f in fixes] + [float(e.t_s) for e in events]
    times = [t for t in times if np.isfinite(t)]
    t0 = min(times) if times else None
    t_end = max([float(np.max(s.t_s)) for s in (solution, truth) if s is not None and len(s)] + times, default=None)
    if origin is None:
        origin = _default_origin(solution, fixes, truth)
    scene = None
    placed = np.isfinite(solution.lat_rad) & np.isfinite(solution.lon_rad) & np.isfinite(solution.h_m)
    if origin is not None and np.any(placed):
        keep = np.flatnonzero(placed)[:: max(1, int(np.sum(placed)) // 5000)]
        ned = geodetic_to_ned(solution.lat_rad[keep], solution.lon_rad[keep], solution.h_m[keep], *origin)
        lo, hi = ned.min(axis=0), ned.max(axis=0)
        scene = (0.5 * (lo + hi), float(np.max(hi[:2] - lo[:2])))
    counts: dict[str, int] = {}
    for e in events:
        counts[str(e.kind)] = counts.get(str(e.kind), 0) + 1
    hidden = sorted(k for k, c in counts.items() if c > EVENT_VIEW_MAX)
    sink = RerunSink(mode, target, app_id, origin=origin, t0_s=t0, gate_prob=gate_prob,
                     has_truth=truth is not None or any(f.usable for f in fixes), recording_name=recording_name,
                     scene=scene, hidden_event_kinds=[escape(k) for k in hidden],
                     time_span_s=(t0, t_end) if t0 is not None else None)
    with sink:
        if truth is not None:
            sink.log_truth(truth)
        sink.log_fixes(list(fixes))
        sink.log_solution(solution)
        sink.log_gnss_errors(solution, list(fixes), lever_arm_b_m)
        sink.log_innovations(list(innovations))
        sink.log_events(list(events))
        if hidden and t0 is not None:
            note = "; ".join(f"{k}: {counts[k]} events" for k in hidden)
            sink.log_events([Event(t0, "viewer", f"left out of this view, still in the file under events/<kind>: {note}")])
        for t0_s, t1_s in outages:
            sink.mark_outage(t0_s, t1_s)
    return sink


def _default_origin(solution: SolutionBatch, fixes: list[GnssFix], truth: SolutionBatch | None):
    for f in fixes:
        if f.usable and np.isfinite(f.h_m):
            return (float(f.lat_rad), float(f.lon_rad), float(f.h_m))
    for s in (solution, truth):
        if s is None:
            continue
        ok = np.flatnonzero(np.isfinite(s.lat_rad) & np.isfinite(s.lon_rad) & np.isfinite(s.h_m))
        if len(ok):
            i = ok[0]
            return (float(s.lat_rad[i]), float(s.lon_rad[i]), float(s.h_m[i]))
    return None
