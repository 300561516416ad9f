"""The static entities of the rerun viewer: the decimated solution track (split at outage
edges), the truth track, the GNSS fixes coloured by use, and the body axes. They are re-sent
whole when they change (:class:`ins.viewer.RerunSink` decides when)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import rerun as rr

from ins import viewer_blueprint as vb
from ins.types import SolutionBatch
from ins.viewer_math import decimate_mask, in_windows, near_any, split_by_windows
from ins.viewer_style import (FIX_BAD_COLOR, FIX_RADII_UI, FIX_USED_COLOR, FIX_WITHHELD_COLOR, OUTAGE_COLOR,
                              TRACK_COLOR, TRUTH_COLOR, XYZ_COLORS)

#: (lat_rad, lon_rad, h_m) arrays → (N,3) NED metres about the sink's origin
ToNed = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass
class StaticScene:
    """What the static entities are drawn from, accumulated batch by batch."""
    #: decimated track rows (GPS s, lat rad, lon rad, h m), one array per batch
    track: list = field(default_factory=list)
    track_last_bin: float = -np.inf
    truth: SolutionBatch | None = None
    #: (GPS s, lat rad, lon rad, h m, usable) per fix with a finite position
    fixes: list = field(default_factory=list)
    #: GPS s of the GNSS innovations the gate rejected
    rejected_fix_t: list = field(default_factory=list)
    #: GNSS outage windows [(t0_s, t1_s)]
    outages: list = field(default_factory=list)


def fix_style(fx: np.ndarray, outages, rejected_fix_t) -> tuple[np.ndarray, np.ndarray]:
    """Colours (N,3 uint8) and radii (N,) of fixes rows (t, lat, lon, h, usable): used, withheld
    (inside an outage window) or bad (rejected by the gate within 1 ms, or not usable)."""
    usable = fx[:, 4] > 0.5
    withheld = in_windows(fx[:, 0], outages)
    rejected = near_any(fx[:, 0], np.array(rejected_fix_t), tol_s=1e-3)
    col = np.tile(np.array(FIX_USED_COLOR, dtype=np.uint8), (len(fx), 1))
    rad = np.full(len(fx), FIX_RADII_UI["used"], dtype=np.float32)
    col[withheld], rad[withheld] = FIX_WITHHELD_COLOR, FIX_RADII_UI["withheld"]
    bad = rejected | ~usable
    col[bad], rad[bad] = FIX_BAD_COLOR, FIX_RADII_UI["bad"]
    return col, rad


def log_track(rec: rr.RecordingStream, scene: StaticScene, to_ned: ToNed) -> float:
    """The solution track in 3D and on the map, orange inside outages; returns its horizontal
    extent (m), 0 without a track."""
    if not scene.track:
        return 0.0
    trk = np.concatenate(scene.track)
    ned = to_ned(trk[:, 1], trk[:, 2], trk[:, 3])
    ll = np.degrees(trk[:, 1:3])
    runs = split_by_windows(trk[:, 0], scene.outages)
    colors = [OUTAGE_COLOR if inside else TRACK_COLOR for _, _, inside in runs]
    rec.log(vb.WORLD_TRACK, rr.LineStrips3D([ned[a:b + 1] for a, b, _ in runs], colors=colors, radii=[-2.5]), static=True)
    rec.log(vb.MAP_TRACK, rr.GeoLineStrings(lat_lon=[ll[a:b + 1] for a, b, _ in runs], colors=colors, radii=[-3.0]), static=True)
    return float(np.max(np.ptp(ned[:, :2], axis=0))) if len(ned) > 1 else 0.0


def log_static(rec: rr.RecordingStream, scene: StaticScene, to_ned: ToNed) -> None:
    """Send every static entity of ``scene`` (whole, replacing what was sent before)."""
    extent = log_track(rec, scene, to_ned)
    if scene.truth is not None:
        tr = scene.truth
        keep, _ = decimate_mask(tr.t_s, -np.inf)
        ned = to_ned(tr.lat_rad[keep], tr.lon_rad[keep], tr.h_m[keep])
        rec.log(vb.WORLD_TRUTH, rr.LineStrips3D([ned], colors=[TRUTH_COLOR], radii=[-1.0]), static=True)
        rec.log(vb.MAP_TRUTH, rr.GeoLineStrings(lat_lon=[np.degrees(np.stack([tr.lat_rad[keep], tr.lon_rad[keep]], -1))],
                                                colors=[TRUTH_COLOR], radii=[-1.5]), static=True)
    if scene.fixes:
        fx = np.array(scene.fixes)
        col, rad = fix_style(fx, scene.outages, scene.rejected_fix_t)
        ned = to_ned(fx[:, 1], fx[:, 2], fx[:, 3])
        rec.log(vb.WORLD_GNSS, rr.Points3D(ned, colors=col, radii=rad), static=True)
        rec.log(vb.MAP_GNSS, rr.GeoPoints(lat_lon=np.degrees(fx[:, 1:3]), colors=col, radii=rad), static=True)
    # Body axes long enough to see at the scale of the drive, short enough not to hide it.
    length = float(np.clip(extent / 40.0, 2.0, 50.0))
    rec.log(vb.WORLD_BODY_AXES, rr.Arrows3D(vectors=np.eye(3) * length, colors=XYZ_COLORS, radii=[-2.0]), static=True)
