"""Vehicle vibration for the simulated IMU: band-limited random specific force and rate.

A car's engine and road excite the IMU mount at roughly 10–40 Hz with displacements of
micrometres to a millimetre: large in specific force and rate (a logged drive shows the gyro
standard deviation rising tenfold once moving, docs/simulator.md), negligible in position. It
is therefore modelled as a zero-mean, band-limited sensor-level term (4th-order Butterworth
band-pass of white noise, zero-phase, scaled to the requested RMS) under an envelope that follows the speed — the truth
trajectory does not include the micro-motion (its velocity amplitude is RMS/(2π f) ≈ 4 mm/s for
0.5 m/s² at 20 Hz). Seeded through ``rng``.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt


def band_noise(n: int, fs_hz: float, band_hz: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """(n,3) unit-RMS band-limited noise (band-pass of white noise, zero phase)."""
    lo, hi = (float(x) for x in band_hz)
    if not (0.0 < lo < hi < 0.5 * fs_hz):
        raise ValueError(f"vibration band {lo:g}–{hi:g} Hz must lie inside (0, Nyquist = {0.5 * fs_hz:g} Hz)")
    sos = butter(4, [lo, hi], btype="bandpass", fs=fs_hz, output="sos")
    x = sosfiltfilt(sos, rng.standard_normal((n, 3)), axis=0)
    rms = np.sqrt(np.mean(x * x, axis=0))
    return x / np.where(rms > 0, rms, 1.0)


def envelope(speed_mps: np.ndarray, idle_ratio: float = 0.0, full_speed_mps: float = 10.0) -> np.ndarray:
    """Vibration level 0…1: ``idle_ratio`` at rest (engine idling; 0 = engine off), rising
    linearly to 1 at ``full_speed_mps``."""
    return idle_ratio + (1.0 - idle_ratio) * np.clip(np.abs(speed_mps) / full_speed_mps, 0.0, 1.0)


def vibration(speed_mps: np.ndarray, fs_hz: float, rng: np.random.Generator, *, accel_rms_mps2: float,
              gyro_rms_rps: float, band_hz=(10.0, 30.0), idle_ratio: float = 0.0):
    """(gyro (n,3) rad/s, accel (n,3) m/s²) vibration to add to the sensor output; the RMS
    values apply per axis at full envelope."""
    n = len(speed_mps)
    env = envelope(speed_mps, idle_ratio)[:, None]
    g = band_noise(n, fs_hz, band_hz, rng) * gyro_rms_rps * env if gyro_rms_rps > 0 else np.zeros((n, 3))
    a = band_noise(n, fs_hz, band_hz, rng) * accel_rms_mps2 * env if accel_rms_mps2 > 0 else np.zeros((n, 3))
    return g, a
