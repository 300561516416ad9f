"""GNSS drill windows: the fixes a drill withholds, and the events that mark its windows.

The navigator knows nothing of drills: a drill simply does not hand it the fixes of its windows
([a, b) in GPS time), and marks the windows in the event log from the solution it got back.
"""
from __future__ import annotations

import math

import numpy as np

from ins.types import Event, GnssFix, SolutionBatch


def in_windows(t_s: float, windows) -> bool:
    return any(a <= t_s < b for a, b in windows)


def withhold(fixes: list[GnssFix], windows) -> list[GnssFix]:
    """The fixes outside every window."""
    if not windows:
        return list(fixes)
    return [f for f in fixes if not in_windows(float(f.t_s), windows)]


def window_events(sol: SolutionBatch, windows, t_reached_s: float) -> list[Event]:
    """``outage_start``/``outage_end`` for each window the run reached (``t_reached_s``: the last
    filter time); the end carries the filter's σ at the window's end."""
    ev = []
    for a, b in sorted((float(a), float(b)) for a, b in windows):
        if t_reached_s >= a:
            ev.append(Event(a, "outage_start", f"GNSS withheld from {a:.3f} s to {b:.3f} s ({b - a:.1f} s drill)"))
        if t_reached_s >= b:
            txt = f"GNSS drill window of {b - a:.1f} s ends"
            k = int(np.searchsorted(sol.t_s, b)) if len(sol) else 0
            if k < len(sol):
                sg = sol.sigma[k]
                txt += f"; filter σ horizontal {math.hypot(sg[0], sg[1]):.2f} m, vertical {sg[2]:.2f} m"
            ev.append(Event(b, "outage_end", txt))
    return ev
