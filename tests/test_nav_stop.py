"""A car that brakes to a stop inside a GNSS outage, stands and drives off: the filter stays honest.

The failure this guards: a vibration-free moment at the end of braking looks like rest to the
variance test; a ZUPT there forces the velocity to zero while the car still rolls at ~1 m/s, the
remaining deceleration leaves the filter at 1-2 m/s at the real standstill, the speed guard then
skips every ZUPT of the stop and the position runs away with a collapsed σ. Seeded simulation
with road vibration that fades with speed (as on a real car, ins.sim.vibration): before the ZUPT
preconditions (a rest of one detector window, no sustained horizontal acceleration) this window
ended 42 m off at 19.6σ; now its worst epoch is 1.7σ.
"""
import numpy as np

from gnss.geodesy import geodetic_to_ned
from ins.config import loads_profile, resolve_profile
from ins.pipeline import PipelineConfig, run

IMU = resolve_profile("adis16354", "imu")
FILT = resolve_profile("filter", "filter")
CAR = loads_profile('kind = "mounting"\nname = "car"\n[platform]\ntype = "wheeled"\n', "car.toml", "mounting")


def _first_stop(truth, after_s, min_s):
    still = np.linalg.norm(truth.v_ned_mps, axis=1) < 0.01
    t = truth.t_s
    i = int(np.searchsorted(t, t[0] + after_s))
    while i < len(t):
        if still[i]:
            j = i
            while j < len(t) and still[j]:
                j += 1
            if t[j - 1] - t[i] >= min_s:
                return t[i], t[j - 1]
            i = j
        i += 1
    raise AssertionError("the simulated drive has no stop to test")


def test_stop_inside_an_outage_stays_within_3_sigma():
    from ins.sim.trajectory import simulate_drive

    sim = simulate_drive(300.0, 100.0, 1.0, seed=3, noise="adis16354", static_s=30.0,
                         vib_accel_rms_mps2=2.0, vib_gyro_rms_dps=1.5, vib_idle_ratio=0.02)
    a, b = _first_stop(sim.truth, 90.0, 8.0)
    w = (a - 12.0, b + 10.0)  # braking, the whole stop, driving off: all without GNSS
    out = run(PipelineConfig(IMU, FILT, CAR, withheld=[w]), sim.imu, sim.fixes)
    s, tr = out.solution, sim.truth
    k = np.clip(np.searchsorted(tr.t_s, s.t_s), 0, len(tr.t_s) - 1)
    m = (s.t_s >= w[0]) & (s.t_s <= w[1]) & (np.abs(tr.t_s[k] - s.t_s) < 1e-6)
    assert np.count_nonzero(m) > 100 * (w[1] - w[0]) * 0.9  # the window was navigated throughout
    ref = (tr.lat_rad[k[m]][0], tr.lon_rad[k[m]][0], tr.h_m[k[m]][0])
    e = (geodetic_to_ned(s.lat_rad[m], s.lon_rad[m], s.h_m[m], *ref)
         - geodetic_to_ned(tr.lat_rad[k[m]], tr.lon_rad[k[m]], tr.h_m[k[m]], *ref))
    err_h = np.hypot(e[:, 0], e[:, 1])
    sigma_h = np.sqrt((s.sigma[m, 0] ** 2 + s.sigma[m, 1] ** 2) / 2)  # per-axis, as the drills
    # within 3σ at every epoch of the window (the consistency a user reads off the σ); measured
    # worst 1.67σ, so a regression to an overconfident σ shows at once
    assert np.max(err_h / sigma_h) < 3.0, np.max(err_h / sigma_h)
    # once the detector calls the rest (here 7 s into the 18.7 s stop: the variance test waits
    # out the settling) the standstill is held: speed ≤ 0.1 m/s over the stop's last 8 s (ZUPT σ
    # 0.02 m/s; the 0.1 bound is 5σ of it)
    on = [e.t_s for e in out.events if e.kind == "zupt" and "on" in e.text and a <= e.t_s <= b]
    assert on and on[0] < b - 9.0
    held = (s.t_s > b - 9.0) & (s.t_s < b - 1.0)
    assert np.max(np.linalg.norm(s.v_ned_mps[held], axis=1)) < 0.1
