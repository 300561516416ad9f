"""Why a run gave no solution, in one sentence that names the input or option that would fix it.

Read from what the run returned (its events: did it level, did it get a heading) and from the
fixes it was given (usable ones, their velocity and speed), never from the filter's internals.
"""
from __future__ import annotations

import numpy as np

HEADING_HINT = "give --heading DEG[,SIGMA_DEG]"


def _speeds_mps(fixes) -> np.ndarray:
    """Horizontal GNSS speed of each usable fix that carries a velocity."""
    v = [f.v_ned_mps for f in fixes if f.usable and f.has_velocity]
    return np.hypot(*np.asarray(v, dtype=float)[:, :2].T) if v else np.zeros(0)


def no_solution_reason(events, fixes, filter_profile, heading_given: bool = False) -> str:
    """The reason a run that produced no solution rows never navigated."""
    kinds = {e.kind for e in events}
    usable = [f for f in fixes if f.usable]
    if not usable:
        return (f"no solution: none of the {len(fixes)} GNSS fixes is usable (valid, 3-D), and the filter "
                f"starts at the first usable fix; check the log's /gnss topics")
    if "aligned" not in kinds:
        window = float(filter_profile.get("alignment.window_s", 30.0))
        return ("no solution: the IMU was never at rest long enough to level (alignment.window_s = "
                f"{window:g} s, or 5 s of rest ended by motion); record a rest at the start, or measure the "
                "sensor's noise with ins-allan and pass --imu-profile DIR/noise.toml if it is noisier than "
                "its profile says")
    if heading_given:
        return "no solution: levelled, with --heading given, but no usable fix followed the levelling"
    v_min = float(filter_profile.get("alignment.cog_min_speed_mps", 3.0))
    speeds = _speeds_mps(usable)
    if len(speeds) == 0:
        return ("no heading: the fixes carry no velocity and the vehicle never reached "
                f"alignment.cog_min_speed_mps ({v_min:g} m/s) for a course over ground; {HEADING_HINT}")
    top = float(np.max(speeds))
    if top < v_min:
        return (f"no heading: the GNSS speed never reached alignment.cog_min_speed_mps ({v_min:g} m/s; "
                f"fastest {top:.2f} m/s) for a course over ground; {HEADING_HINT}, or lower "
                f"alignment.cog_min_speed_mps in a --filter-profile")
    return (f"no heading: levelled, but no course over ground passed its checks (fastest fix "
            f"{top:.2f} m/s); {HEADING_HINT}")
