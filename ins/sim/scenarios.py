"""Named simulation scenarios: what ``ins-emulate --sim NAME``, the drills and the README use.

Each scenario is a :class:`~ins.sim.trajectory.Trajectory` builder with sensible defaults for a
car-mounted ADIS16354 + LEA-6T; :func:`scenario` builds one by name, :func:`simulate_scenario`
runs it through :func:`~ins.sim.trajectory.simulate`.
"""
from __future__ import annotations

from ins.sim.trajectory import SimResult, Trajectory, simulate


def _static(duration_s, seed, **kw):
    return Trajectory.static(duration_s, **kw)


def _straight(duration_s, seed, **kw):
    kw.setdefault("static_s", min(30.0, 0.25 * duration_s))
    return Trajectory.straight(duration_s, **kw)


def _turns(duration_s, seed, **kw):
    kw.setdefault("static_s", min(30.0, 0.25 * duration_s))
    return Trajectory.turns(duration_s, **kw)


def _figure_eight(duration_s, seed, **kw):
    kw.setdefault("static_s", min(30.0, 0.25 * duration_s))
    return Trajectory.figure_eight(duration_s, **kw)


def _drive(duration_s, seed, **kw):
    return Trajectory.drive(duration_s, seed, **kw)


#: name → (builder(duration_s, seed, **kw), default duration s, one-line description)
SCENARIOS = {
    "static": (_static, 600.0, "at rest, level, heading north: Earth rate and gravity only"),
    "straight": (_straight, 180.0, "30 s rest, accelerate to 10 m/s due north, cruise, stop"),
    "turns": (_turns, 300.0, "30 s rest, 10 m/s with a 90° right turn every 28 s (squares)"),
    "figure-eight": (_figure_eight, 300.0, "30 s rest, 50 m loops alternately right and left at 10 m/s"),
    "drive": (_drive, 600.0, "seeded car-like drive: stops, 0–20 m/s, turns, hills, body roll"),
}


def scenario_names() -> list[str]:
    return list(SCENARIOS)


def scenario(name: str, duration_s: float | None = None, seed: int = 0, **kw) -> Trajectory:
    """Trajectory of a named scenario (``duration_s`` None: the scenario's default)."""
    key = name.replace("_", "-").lower()
    if key not in SCENARIOS:
        raise ValueError(f"unknown simulation scenario {name!r}; choose from {', '.join(SCENARIOS)}")
    build, default_s, _ = SCENARIOS[key]
    return build(float(default_s if duration_s is None else duration_s), seed, **kw)


def simulate_scenario(name: str, duration_s: float | None = None, seed: int = 0, *, imu_rate_hz: float = 100.0,
                      gnss_rate_hz: float = 1.0, noise=None, trajectory_kw: dict | None = None, **sim_kw) -> SimResult:
    """Build a named scenario and simulate it (see :func:`ins.sim.trajectory.simulate` for sim_kw)."""
    traj = scenario(name, duration_s, seed, **(trajectory_kw or {}))
    return simulate(traj, imu_rate_hz, gnss_rate_hz, seed, noise, **sim_kw)
