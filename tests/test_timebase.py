"""Time base: bridge clock → host → GPS under simulated USB jitter, stalls and clock drift."""
import numpy as np
import pytest

from ins.timebase import EnvelopeFit, TimeBase


def _usb_latency(rng, n, floor_s=0.2e-3):
    """USB-serial latency: a floor, exponential jitter (1 ms polling + scheduler, mean 1.5 ms),
    and 1 % stalls of 10-60 ms (a busy host): heavier than a quiet full-speed port."""
    lat = floor_s + rng.exponential(1.5e-3, n)
    stall = rng.random(n) < 0.01
    lat[stall] += rng.uniform(10e-3, 60e-3, stall.sum())
    return lat


def _scenario(seed, duration_s=300.0, rate_hz=819.2, bridge_ppm=80.0, host_ppm=-15.0,
              gnss_latency_s=0.060, chunk=16):
    rng = np.random.default_rng(seed)
    n = int(duration_s * rate_hz)
    gps0 = 1.4e9  # GPS seconds of the first sample
    t_true = gps0 + np.arange(n) / rate_hz  # true GPS time of each data-ready edge
    # bridge clock runs fast by bridge_ppm and started at 123.456 s; host clock = GPS·(1+host_ppm)
    # plus 0.37 s (its NTP-less error)
    dev = 123.456 + (t_true - gps0) * (1 + bridge_ppm * 1e-6)
    host_of_gps = lambda t: gps0 + 0.37 + (t - gps0) * (1 + host_ppm * 1e-6)  # noqa: E731
    arrive = host_of_gps(t_true) + 36 * 10 / 500000 + _usb_latency(rng, n)
    # the host reads the port in chunks: every frame of a chunk gets the read's time
    arrive = np.maximum.accumulate(arrive)
    h_imu = arrive.copy()
    for i in range(0, n, chunk):
        h_imu[i:i + chunk] = arrive[i:i + chunk].max()
    # GNSS at 1 Hz: NAV messages leave the receiver gnss_latency_s after the epoch (the known
    # part, from the profile), plus its own 0-2 ms variation, the CDC-ACM port's 1 ms USB frame
    # polling and 1 % stalls
    t_fix = gps0 + np.arange(0, duration_s, 1.0)
    nf = len(t_fix)
    stall = np.where(rng.random(nf) < 0.01, rng.uniform(10e-3, 60e-3, nf), 0.0)
    h_fix = host_of_gps(t_fix) + gnss_latency_s + rng.uniform(0, 2e-3, nf) + 0.1e-3 \
        + rng.uniform(0, 1e-3, nf) + stall
    return t_true, dev, h_imu, t_fix, h_fix


def _run_online(seed, **kw):
    """Feed the time base as the live session does (1 s of IMU, then the fixes that arrived),
    and map each chunk with the fit available at that moment (causal)."""
    t_true, dev, h_imu, t_fix, h_fix = _scenario(seed, **kw)
    tb = TimeBase(gnss_latency_s=0.060, imu_transport_s=36 * 10 / 500000)
    mapped = np.full(len(dev), np.nan)
    sig = np.full(len(dev), np.nan)
    step = 819
    j = 0
    for i in range(0, len(dev), step):
        sl = slice(i, i + step)
        tb.add_imu(dev[sl], h_imu[sl])
        while j < len(t_fix) and h_fix[j] <= h_imu[sl][-1]:
            tb.add_fix(t_fix[j], h_fix[j])
            j += 1
        mapped[sl] = tb.imu_to_gps(dev[sl])
        sig[sl] = tb.sigma_s(dev[sl])
    return t_true, mapped, sig, tb


@pytest.mark.parametrize("seed", [1, 2])
def test_imu_time_within_1ms_with_jitter_and_drift(seed):
    t_true, mapped, sig, tb = _run_online(seed)
    err = mapped - t_true
    settled = t_true - t_true[0] > 60.0  # 60 fixes into the run
    # Issue 5 acceptance: IMU time on the GPS time base within 1 ms, despite 1.5 ms mean USB
    # jitter, 1 % stalls up to 60 ms, 80 ppm bridge drift and a host clock 0.37 s / 15 ppm off.
    # (After 30 s it is within 1.3 ms: the 1 Hz fixes' jitter sets the pace, see docs/live.md.)
    assert np.max(np.abs(err[settled])) < 1e-3, np.max(np.abs(err[settled]))
    assert np.max(np.abs(err[t_true - t_true[0] > 30.0])) < 1.5e-3
    # the drift estimate: 80 ppm bridge vs −15 ppm host → (1+80e-6)/(1−15e-6) − 1 ≈ 95 ppm of
    # host per bridge second... the fit sees host/bridge = (1−15e-6)/(1+80e-6)
    expect_ppm = ((1 - 15e-6) / (1 + 80e-6) - 1) * 1e6
    assert tb.status().imu_drift_ppm == pytest.approx(expect_ppm, abs=1.0)  # 1 ppm = 0.3 ms/300 s
    assert tb.status().gnss_drift_ppm == pytest.approx(-15.0, abs=5.0)  # 5 ppm over the 300 s window of 1 Hz fixes
    # the reported σ is honest: the error stays within 3σ plus the USB latency floor difference
    # (0.2 ms − 0.1 ms, a bias no fit can see: see the module docstring) nearly always
    assert np.mean(np.abs(err[settled]) <= 3 * sig[settled] + 0.1e-3) > 0.95
    assert np.all(sig[settled] < 1e-3)


def test_without_fix_gps_time_is_host_estimate_and_sigma_large():
    t_true, dev, h_imu, _, _ = _scenario(3, duration_s=20.0)
    tb = TimeBase()
    tb.add_imu(dev, h_imu)
    assert not tb.gps_locked
    # unlocked: GPS ≈ host clock, off by the host's own 0.37 s error, and the σ says so
    err = tb.imu_to_gps(dev) - t_true
    assert np.all(np.abs(err - 0.37) < 2e-3)
    assert np.all(tb.sigma_s(dev) >= 1.0)


def test_envelope_ignores_a_long_stall():
    # 5 s during which every frame was 40 ms late (USB hub reset): a mean fit would move 7 ms
    rng = np.random.default_rng(4)
    x = np.arange(0, 60, 0.01)
    h = 10.0 + x * (1 + 50e-6) + 0.3e-3 + rng.exponential(1e-3, len(x))
    h[(x > 20) & (x < 25)] += 40e-3
    f = EnvelopeFit(block_s=1.0)
    f.add(x, h)
    pred = f.h_of_x(x)
    true_floor = 10.0 + x * (1 + 50e-6) + 0.3e-3
    # within 0.2 ms of the floor: block minima of exponential(1 ms) with 100 frames lie ~10 µs up
    assert np.max(np.abs(pred - true_floor)) < 0.2e-3
    assert f.fit.drift * 1e6 == pytest.approx(50.0, abs=2.0)


def test_gap_in_stream_and_bad_values():
    f = EnvelopeFit(block_s=1.0)
    x = np.concatenate([np.arange(0, 10, 0.01), np.arange(100, 110, 0.01)])  # 90 s unplugged
    h = x + 5.0
    h[3] = np.nan  # a NaN host time must not poison the fit
    f.add(x, h)
    assert f.h_of_x(105.0) == pytest.approx(110.0, abs=1e-6)
    with pytest.raises(ValueError):
        EnvelopeFit().h_of_x(1.0)
