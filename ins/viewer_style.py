"""Colours and series styles of the rerun viewer: what each entity looks like, logged once as a
static component (the data themselves are logged by :mod:`ins.viewer`)."""
from __future__ import annotations

import rerun as rr

from ins import viewer_blueprint as vb

# Colours (RGB): axes/components x|N red, y|E green, z|D blue, as rerun draws its own axes.
XYZ_COLORS = [(230, 60, 60), (60, 180, 75), (60, 120, 230)]
TRUTH_XYZ_COLORS = [(240, 150, 150), (150, 220, 160), (150, 180, 240)]
TRACK_COLOR = (30, 144, 255)  # solution with GNSS
OUTAGE_COLOR = (255, 140, 0)  # solution while GNSS is withheld: the drift to look at
TRUTH_COLOR = (160, 160, 160)
# Fixes come at 4-10 Hz along the whole track: used ones are small and pale so the track stays
# visible under them; withheld (the drill's reference) and bad ones stand out.
FIX_USED_COLOR = (225, 225, 225)
FIX_WITHHELD_COLOR = (220, 60, 220)
FIX_BAD_COLOR = (230, 40, 40)  # rejected by the gate, or unusable (no 3D fix, not valid)
FIX_RADII_UI = {"used": -1.0, "withheld": -1.5, "bad": -3.5}  # negative = screen points
GATE_COLOR = (90, 90, 90)
ERROR_COLOR = (235, 235, 235)

#: Component names of the innovation plots, by innovation kind (others get z0, z1, ...).
COMPONENT_NAMES = {
    "gnss_pos": ("N (m)", "E (m)", "D (m)"),
    "gnss_vel": ("vN (m/s)", "vE (m/s)", "vD (m/s)"),
    "zupt": ("vN (m/s)", "vE (m/s)", "vD (m/s)"),
    "zaru": ("ωx (rad/s)", "ωy (rad/s)", "ωz (rad/s)"),
    "nhc": ("v lateral (m/s)", "v vertical (m/s)"),
}


def xyz_lines(names, width: float = 1.5, colors=XYZ_COLORS) -> rr.SeriesLines:
    """Lines for a 2- or 3-component series, coloured x|N, y|E, z|D."""
    return rr.SeriesLines(names=list(names), colors=list(colors)[:len(names)], widths=[width] * len(names))


def yaw_points(name: str, color, size: float) -> rr.SeriesPoints:
    """Yaw as dots, not a line: wrapped to [0, 360) a line would draw a full-height stroke at
    every crossing of north; at the solution rate the dots read as a line everywhere else."""
    return rr.SeriesPoints(names=[name], colors=[color], marker_sizes=[size])


def solution_styles() -> dict:
    """Styles logged when a sink opens: entity path → archetype."""
    return {
        vb.ATTITUDE + "/nav": xyz_lines(("roll", "pitch")),
        vb.YAW + "/nav": yaw_points("yaw", XYZ_COLORS[2], 1.5),
        vb.VELOCITY + "/nav": xyz_lines(("vN", "vE", "vD")),
        vb.BIAS_ACCEL: xyz_lines(("b_a x", "b_a y", "b_a z")),
        vb.BIAS_GYRO: xyz_lines(("b_g x", "b_g y", "b_g z")),
        vb.SIGMA_POS: xyz_lines(("σN", "σE", "σD")),
        vb.SIGMA_VEL: xyz_lines(("σvN", "σvE", "σvD")),
        vb.SIGMA_ATT: xyz_lines(("σφN (roll-ish)", "σφE (pitch-ish)", "σφD (yaw)")),
        vb.OUTAGE: rr.SeriesLines(names=["GNSS withheld"], colors=[OUTAGE_COLOR], widths=[2.0],
                                  interpolation_mode=rr.components.InterpolationMode.StepAfter),
    }


def truth_styles() -> dict:
    """Styles of the truth series and of the solution-minus-truth error plots."""
    return {
        vb.ATTITUDE + "/truth": xyz_lines(["roll truth", "pitch truth"], 1.0, TRUTH_XYZ_COLORS),
        vb.YAW + "/truth": yaw_points("yaw truth", TRUTH_XYZ_COLORS[2], 1.0),
        vb.VELOCITY + "/truth": xyz_lines(["vN truth", "vE truth", "vD truth"], 1.0, TRUTH_XYZ_COLORS),
        vb.ERROR + "/ned_m": rr.SeriesLines(names=["error N", "error E", "error D"], colors=XYZ_COLORS),
        vb.ERROR + "/horizontal_m": rr.SeriesLines(names=["horizontal error vs truth"], colors=[ERROR_COLOR], widths=[2.0]),
        vb.ERROR + "/horizontal_3sigma_m": rr.SeriesLines(names=["3σ horizontal (filter)"], colors=[OUTAGE_COLOR], widths=[1.5]),
    }


def gnss_error_styles() -> dict:
    """Styles of the distance-to-GNSS-fix plot and its 3σ."""
    return {
        vb.ERROR + "/gnss_horizontal_m": rr.SeriesPoints(names=["horizontal distance to GNSS fix"],
                                                         colors=[FIX_WITHHELD_COLOR], marker_sizes=[1.5]),
        vb.ERROR + "/gnss_horizontal_3sigma_m": rr.SeriesLines(names=["3σ horizontal (filter)"],
                                                               colors=[OUTAGE_COLOR], widths=[1.5]),
    }


def innovation_styles(kind: str, path_part: str, m: int, gate_prob: float) -> dict:
    """Styles of one innovation kind's m-component innovation series and its NIS plot."""
    names = COMPONENT_NAMES.get(kind, tuple(f"z{j}" for j in range(m)))[:m]
    if len(names) < m:
        names = tuple(names) + tuple(f"z{j}" for j in range(len(names), m))
    return {
        f"{vb.INNOVATION}/{path_part}": rr.SeriesLines(names=[f"{kind} {n}" for n in names],
                                                       colors=[XYZ_COLORS[j % 3] for j in range(m)]),
        f"{vb.NIS}/{path_part}/accepted": rr.SeriesPoints(names=[f"{kind} NIS"], colors=[FIX_USED_COLOR], marker_sizes=[2.0]),
        f"{vb.NIS}/{path_part}/rejected": rr.SeriesPoints(names=[f"{kind} NIS rejected"], colors=[FIX_BAD_COLOR],
                                                          markers=["Cross"], marker_sizes=[4.0]),
        f"{vb.NIS}/{path_part}/gate": rr.SeriesLines(names=[f"{kind} gate χ²({gate_prob:g})"], colors=[GATE_COLOR]),
    }
