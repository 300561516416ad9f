"""IMU samples lost for 3 s (a serial dropout, the IMU bridge unplugged): the filter stays honest.

The failure this guards: the first sample after a gap carries the whole gap as its interval, and
the filter used to integrate that one sample's rates over it with only the white IMU noise's Q. A
car braking into a stop across the gap then came out moving at metres per second with a σ of
centimetres per second: good fixes gated for seconds, a standing car shown moving, the position
off by many σ. Now the gap is crossed on the rates interpolated between its ends and P grows by a
Brownian bridge of the rates about that line (ins/nav/gap.py).

Seeded simulations (ADIS16354 noise, road vibration fading with speed as on a real car): a
drive levelled at rest, heading from the GNSS course, turns to make it observable, then a firm
stop (10 m/s to 0 over 5 s, peak 4.4 m/s²). Old figures (held rate, before ins/nav/gap.py) are
in docs/navigation.md.
"""
import numpy as np
import pytest

from gnss.geodesy import geodetic_to_ned
from ins.config import loads_profile, resolve_profile
from ins.pipeline import PipelineConfig, run
from ins.sim.faults import with_gap
from ins.sim.trajectory import Trajectory, simulate

IMU = resolve_profile("adis16354", "imu")
FILT = resolve_profile("filter", "filter")
CAR = loads_profile('kind = "mounting"\nname = "car"\n[platform]\ntype = "wheeled"\n', "car.toml", "mounting")
T0_REST, T_BRAKE, T_STOP = 30.0, 87.0, 92.0  # s from the start: levelling rest, braking, standstill
T_TURN = 50.0  # a left turn's yaw-rate ramp starts here (s from the start)


def _drive():
    """30 s rest, 0 → 10 m/s, a right and a left 90° turn, cruise, brake to rest at 92 s, stand."""
    yr = [(40.0, 1.5, 15.0), (44.5, 1.5, -15.0), (T_TURN, 1.5, -15.0), (T_TURN + 4.5, 1.5, 15.0)]
    return Trajectory.from_profiles(140.0, speed_ramps=[(T0_REST, 5.0, 10.0), (T_BRAKE, 5.0, -10.0)],
                                    yaw_rate_ramps=yr, name="brake-drive")


def _navigate(gap_from_s, gnss_hz, outage=None, seed=11, filt=FILT):
    """Run the drive with a 3 s IMU gap from ``gap_from_s`` (s from the start); ``outage``: GNSS
    withheld over (a, b) s from the start. Returns (output, truth, gap window in GPS s)."""
    tr = _drive()
    sim = simulate(tr, 100.0, gnss_hz, seed, "adis16354", vib_accel_rms_mps2=2.0, vib_gyro_rms_dps=1.5,
                   vib_idle_ratio=0.02)
    i0 = int(np.searchsorted(sim.imu.t_s, tr.t0_s + gap_from_s))
    imu = with_gap(sim.imu, i0, 300)  # 300 samples at 100 Hz: 3 s
    gap = (float(imu.t_s[i0 - 1]), float(imu.t_s[i0]))
    withheld = [] if outage is None else [(tr.t0_s + outage[0], tr.t0_s + outage[1])]
    out = run(PipelineConfig(IMU, filt, CAR, withheld=withheld), imu, sim.fixes)
    return out, sim.truth, gap


def _errors(out, truth, a, b):
    """At the solution rows in [a, b]: horizontal error (m), horizontal σ (m), speed (m/s), yaw
    error and σ (rad), row times."""
    s = out.solution
    k = np.clip(np.searchsorted(truth.t_s, s.t_s), 0, len(truth.t_s) - 1)
    m = (s.t_s >= a) & (s.t_s <= b) & (np.abs(truth.t_s[k] - s.t_s) < 1e-6)
    k = k[m]
    ref = (truth.lat_rad[k][0], truth.lon_rad[k][0], truth.h_m[k][0])
    e = (geodetic_to_ned(s.lat_rad[m], s.lon_rad[m], s.h_m[m], *ref)
         - geodetic_to_ned(truth.lat_rad[k], truth.lon_rad[k], truth.h_m[k], *ref))
    # the horizontal σ: the RMS the horizontal error of an honest filter has, √(σ_N² + σ_E²)
    sig_h = np.sqrt(s.sigma[m, 0] ** 2 + s.sigma[m, 1] ** 2)
    yaw_err = np.angle(np.exp(1j * (s.rpy_rad[m, 2] - truth.rpy_rad[k, 2])))
    return (np.hypot(e[:, 0], e[:, 1]), sig_h, np.linalg.norm(s.v_ned_mps[m], axis=1), yaw_err,
            s.sigma[m, 8], s.t_s[m])


def _check_honest(out, truth, gap, stop_t=None):
    """The acceptance of every case, from the gap's start to 30 s after its end."""
    a, b = gap[0], gap[1] + 30.0
    err_h, sig_h, speed, yaw_e, yaw_s, t = _errors(out, truth, a, b)
    assert len(t) > 100 * 30 * 0.9  # navigated throughout (the gap itself has no rows)
    # within 3σ of the filter's own σ at every epoch: the consistency a user reads off the σ
    assert np.max(err_h / sig_h) < 3.0, f"horizontal error {np.max(err_h / sig_h):.1f}σ"
    assert np.max(np.abs(yaw_e) / yaw_s) < 3.0, f"yaw error {np.max(np.abs(yaw_e) / yaw_s):.1f}σ"
    if stop_t is not None:
        # the standing car is shown standing within a few seconds of the later of the stop and
        # the gap's end: ≤ 0.1 m/s is 5σ of the ZUPT's 0.02 m/s. 5 s: the rest detector's own
        # latency after a stop on the settling suspension is 2-3.6 s across seeds 11-15
        held = t > max(stop_t, gap[1]) + 5.0
        assert np.max(speed[held]) < 0.1, f"speed at the standstill {np.max(speed[held]):.2f} m/s"
    return np.max(err_h / sig_h)


def _gated_after(out, gap, t_until):
    """Times of the position fixes gated after the gap's end."""
    return [i.t_s for i in out.innovations
            if i.kind == "gnss_pos" and not i.accepted and gap[1] <= i.t_s <= t_until]


@pytest.mark.parametrize("gnss_hz", [5.0, 1.0])
def test_gap_while_braking_to_a_stop(gnss_hz):
    """A 3 s gap from 1.5 s into the braking (8.7 m/s, 4 m/s² decelerating) to 0.5 s before the
    stop, GNSS on. Fixes after it are taken (no gated position fix beyond 1 s after the gap),
    the standstill is held, the errors stay inside 3σ."""
    out, truth, gap = _navigate(T_BRAKE + 1.5, gnss_hz)
    _check_honest(out, truth, gap, stop_t=truth.t_s[0] + T_STOP)
    gated = _gated_after(out, gap, gap[1] + 30.0)
    assert not gated or max(gated) - gap[1] <= 1.0, f"fixes gated until {max(gated) - gap[1]:.1f} s after the gap"
    ev = [e for e in out.events if e.kind == "imu_gap"]
    assert len(ev) == 1 and "covariance inflated" in ev[0].text and "gap of 3.0" in ev[0].text


def test_gap_while_braking_inside_a_gnss_outage():
    """The same gap with GNSS withheld from 1 s before it to 10 s after it: the stop is found by
    the ZUPT alone, which must not be refused because P grew."""
    t_gap = T_BRAKE + 1.5
    out, truth, gap = _navigate(t_gap, 5.0, outage=(t_gap - 1.0, t_gap + 13.0))
    _check_honest(out, truth, gap, stop_t=truth.t_s[0] + T_STOP)
    zupt_on = [e.t_s for e in out.events if e.kind == "zupt" and "on" in e.text and e.t_s >= gap[1]]
    assert zupt_on and zupt_on[0] < gap[1] + 3.0


def test_gap_at_rest():
    """A 3 s gap 10 s into the standstill (rest detected before and after it), GNSS on: the car
    stays standing, the heading's σ stays honest (what a replug at rest must not spoil)."""
    out, truth, gap = _navigate(T_STOP + 10.0, 5.0)
    _check_honest(out, truth, gap, stop_t=truth.t_s[0] + T_STOP)
    gated = _gated_after(out, gap, gap[1] + 30.0)
    assert not gated or max(gated) - gap[1] <= 1.0


def test_gap_while_turning():
    """A 3 s gap across the entry of a 90° left turn at 10 m/s (yaw rate 0 → 15 °/s inside the
    gap), GNSS at 5 Hz: the heading comes out within 3σ and the position within 3σ."""
    out, truth, gap = _navigate(T_TURN - 0.5, 5.0)
    _check_honest(out, truth, gap)
    gated = _gated_after(out, gap, gap[1] + 30.0)
    assert not gated or max(gated) - gap[1] <= 1.0


def test_reanchor_after_a_gap_the_psds_underrate():
    """The backstop when the gap's PSDs are set too low (here 0: no inflation at all): at the
    standstill the ZUPT is tried despite the speed the gap left (the speed guard is off after a
    gap), refused by the gate, and after the profile's 2 s of refused rest the velocity is
    re-anchored. Before, the speed guard skipped every ZUPT of the stop and no re-anchor came."""
    filt = loads_profile(FILT.text().replace("jerk_psd_m2ps5 = 8.0", "jerk_psd_m2ps5 = 0.0")
                         .replace("angular_accel_psd_rad2ps3 = 0.01", "angular_accel_psd_rad2ps3 = 0.0"),
                         "filter-no-gap-psd", "filter")
    assert filt.si("imu_gap.jerk_psd_m2ps5") == 0.0
    t_gap = T_BRAKE + 1.5
    out, truth, gap = _navigate(t_gap, 5.0, outage=(t_gap - 1.0, t_gap + 13.0), filt=filt)
    assert any(e.kind == "zupt_reanchor" for e in out.events)
    _, _, speed, _, _, t = _errors(out, truth, gap[1], gap[1] + 30.0)
    # measured: 4.7 m/s until +4.5 s, 0.004 m/s at +5 s; 0.1 m/s is 5σ of the ZUPT's σ
    assert np.max(speed[t > gap[1] + 6.0]) < 0.1, np.max(speed[t > gap[1] + 6.0])


def test_flagged_samples_over_seconds_are_a_gap_not_a_held_rate(monkeypatch):
    """3 s of samples flagged unusable (over-range on a rough stretch, a sensor alarm) while
    braking, GNSS on: they are no measurement, so they are crossed as a gap (interpolated rates,
    P grown) instead of holding the last good rate over them. Measured: held rate 29.6σ (the
    same failure as a lost-sample gap before the gap model); crossed as a gap 2.2σ."""
    from ins.types import FLAG_SATURATED

    tr = _drive()
    sim = simulate(tr, 100.0, 5.0, 11, "adis16354", vib_accel_rms_mps2=2.0, vib_gyro_rms_dps=1.5,
                   vib_idle_ratio=0.02)
    i0 = int(np.searchsorted(sim.imu.t_s, tr.t0_s + T_BRAKE + 1.5))
    imu = sim.imu[:]
    imu.flags = imu.flags.copy()
    imu.flags[i0:i0 + 300] |= FLAG_SATURATED
    out = run(PipelineConfig(IMU, FILT, CAR), imu, sim.fixes)
    gap = (float(imu.t_s[i0 - 1]), float(imu.t_s[i0 + 299]))
    _check_honest(out, sim.truth, gap, stop_t=sim.truth.t_s[0] + T_STOP)
    assert any(e.kind == "imu_bad" and "crossed as an IMU gap" in e.text for e in out.events)
    # live, the run arrives in reads of a few samples: each batch alone is short, the run is not
    from ins.nav import feed as F

    monkeypatch.setattr(F, "CHUNK_S", 0.05)
    live = run(PipelineConfig(IMU, FILT, CAR), imu, sim.fixes)
    _check_honest(live, sim.truth, gap, stop_t=sim.truth.t_s[0] + T_STOP)
    assert any(e.kind == "imu_gap" and "gap of 3.0" in e.text for e in live.events)
    assert any(e.kind == "imu_gap" and "covariance inflated" in e.text for e in out.events)
