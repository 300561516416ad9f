"""Trajectory exports other tools read: TUM (evo, the TUM RGB-D benchmark tools), KML (Google
Earth), GPX 1.1 (map apps), GeoJSON (RFC 7946: QGIS, web maps).

- TUM: one line ``t x y z qx qy qz qw``: t in Unix UTC seconds (the ROS time of nav.mcap's
  stamps, so it lines up with other bags), position in the ``map`` frame (local ENU metres about
  the map origin, ins.log.ros_pose), orientation of base_link (FLU) in map.
- KML / GPX / GeoJSON: WGS-84 longitude/latitude (degrees) and **ellipsoidal** height (m), as
  RFC 7946 defines it; KML's ``absolute`` mode and GPX's ``ele`` are usually read as above
  mean sea level, so a viewer may draw the track a geoid separation off (tens of metres).

Every file is written to a temporary name beside the target and renamed over it, so a reader
never sees half a file and a failed export leaves any previous file untouched.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from gnss.leapseconds import gps_s_to_unix_s
from ins.log import ros_pose
from ins.types import SolutionBatch

FORMATS = ("tum", "kml", "gpx", "geojson")
#: file name each format gets inside a replay's output directory
FILE_NAMES = {"tum": "trajectory.tum", "kml": "trajectory.kml", "gpx": "trajectory.gpx",
              "geojson": "trajectory.geojson"}


def parse_formats(spec: str) -> list[str]:
    """``"tum,kml"`` → ["tum", "kml"]; ValueError naming an unknown one."""
    out = [s.strip().lower() for s in spec.split(",") if s.strip()]
    bad = [s for s in out if s not in FORMATS]
    if bad or not out:
        raise ValueError(f"unknown export format '{','.join(bad) or spec}' (known: {', '.join(FORMATS)})")
    return out


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same directory and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def tum_text(sol: SolutionBatch, origin) -> str:
    t = gps_s_to_unix_s(sol.t_s)
    p = ros_pose.enu_position(sol, origin)
    q = ros_pose.quat_map_base(sol.rpy_rad)
    rows = np.column_stack([t, p, q])
    # µs stamps (the IMU rate's resolution), mm/0.1 mm positions and 1e-9 quaternions
    return "".join("%.6f %.4f %.4f %.4f %.9f %.9f %.9f %.9f\n" % tuple(r) for r in rows)


def _lonlat(sol: SolutionBatch) -> np.ndarray:
    return np.column_stack([np.degrees(sol.lon_rad), np.degrees(sol.lat_rad), sol.h_m])


def _iso_utc(t_gps_s) -> list[str]:
    u = gps_s_to_unix_s(t_gps_s)
    return [_dt.datetime.fromtimestamp(float(x), _dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")[:-4] + "Z"
            for x in u]


def kml_text(sol: SolutionBatch, name: str = "ins-gnss trajectory") -> str:
    coords = " ".join("%.9f,%.9f,%.3f" % tuple(r) for r in _lonlat(sol))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<kml xmlns="http://www.opengis.net/kml/2.2">\n'
            f"<Document><name>{name}</name><Placemark><name>{name}</name>\n"
            "<LineString><altitudeMode>absolute</altitudeMode><coordinates>\n"
            f"{coords}\n</coordinates></LineString></Placemark></Document>\n</kml>\n")


def gpx_text(sol: SolutionBatch, name: str = "ins-gnss trajectory") -> str:
    pts = "".join(f'<trkpt lat="{r[1]:.9f}" lon="{r[0]:.9f}"><ele>{r[2]:.3f}</ele><time>{t}</time></trkpt>\n'
                  for r, t in zip(_lonlat(sol), _iso_utc(sol.t_s)))
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<gpx version="1.1" creator="ins-gnss" xmlns="http://www.topografix.com/GPX/1/1">\n'
            f"<trk><name>{name}</name><trkseg>\n{pts}</trkseg></trk>\n</gpx>\n")


def geojson_text(sol: SolutionBatch, name: str = "ins-gnss trajectory") -> str:
    coords = [[round(float(a), 9), round(float(b), 9), round(float(c), 3)] for a, b, c in _lonlat(sol)]
    u = gps_s_to_unix_s(sol.t_s)
    feat = {"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords},
            "properties": {"name": name, "height": "WGS-84 ellipsoidal, m",
                           "start_unix_s": float(u[0]) if len(u) else None,
                           "end_unix_s": float(u[-1]) if len(u) else None}}
    return json.dumps({"type": "FeatureCollection", "features": [feat]}) + "\n"


def export(sol: SolutionBatch, fmt: str, path, origin=None) -> Path:
    """Write ``sol`` as ``fmt`` to ``path`` atomically; ``origin`` (lat, lon, h) for TUM's map
    frame (default: the first epoch). Returns the path."""
    if len(sol) == 0:
        raise ValueError("no solution epochs to export")
    if fmt == "tum":
        text = tum_text(sol, origin if origin is not None else ros_pose.map_origin(sol))
    else:
        text = {"kml": kml_text, "gpx": gpx_text, "geojson": geojson_text}[fmt](sol)
    atomic_write_text(path, text)
    return Path(path)
