"""Simulator: analytic trajectories → exact ideal IMU → sensor errors → GNSS fixes and truth.

``from ins.sim import Trajectory, simulate, simulate_drive`` (loaded lazily so that importing
:mod:`ins.sim.imu_errors` alone stays light). See docs/simulator.md.
"""
_EXPORTS = {
    "Trajectory": "ins.sim.trajectory", "SimResult": "ins.sim.trajectory", "ideal_imu": "ins.sim.trajectory",
    "simulate": "ins.sim.trajectory", "simulate_drive": "ins.sim.trajectory", "ideal_imu_at": "ins.sim.trajectory",
    "iter_ideal_imu": "ins.sim.trajectory", "body_to_imu_axes": "ins.sim.trajectory",
    "simulate_fixes": "ins.sim.gnss", "scenario": "ins.sim.scenarios", "SCENARIOS": "ins.sim.scenarios",
}


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'ins.sim' has no attribute {name!r}")


__all__ = list(_EXPORTS)
