"""RTS smoother (ins/smoother.py): during an outage it must beat the forward filter, elsewhere
not be worse, and its σ must shrink between the two ends of the outage."""
import numpy as np

from gnss.geodesy import geodetic_to_ned
from ins.config import resolve_profile
from ins.pipeline import PipelineConfig, run
from ins.smoother import smooth

IMU = resolve_profile("adis16354", "imu")
FILT = resolve_profile("filter", "filter")


def _eh(sol, tr):
    idx = np.searchsorted(tr.t_s, sol.t_s - 1e-9)
    o = (tr.lat_rad[0], tr.lon_rad[0], tr.h_m[0])
    e = geodetic_to_ned(sol.lat_rad, sol.lon_rad, sol.h_m, *o) - geodetic_to_ned(tr.lat_rad[idx], tr.lon_rad[idx],
                                                                                   tr.h_m[idx], *o)
    return np.linalg.norm(e[:, :2], axis=1)


def test_smoother_beats_forward_filter_in_an_outage():
    from ins.sim.trajectory import simulate_drive

    sim = simulate_drive(240.0, 50.0, 1.0, seed=2, noise="adis16354")
    t0 = sim.fixes[0].t_s
    w = [(t0 + 120.0, t0 + 150.0)]
    cfg = PipelineConfig(IMU, FILT, None, withheld=w)
    fwd = run(cfg, sim.imu, sim.fixes)
    sm = smooth(cfg, sim.imu, sim.fixes)
    assert any(e.kind == "smoothed" for e in sm.events)
    assert len(sm.solution) == len(fwd.solution)
    ef, es = _eh(fwd.solution, sim.truth), _eh(sm.solution, sim.truth)
    t = fwd.solution.t_s
    inw = (t >= w[0][0]) & (t <= w[0][1])
    out = ~inw & (t > t[0] + 20.0)
    rms = lambda x: float(np.sqrt(np.mean(x**2)))  # noqa: E731
    # bounded from both ends, the smoothed error in the outage is a fraction of the forward drift
    # (measured 1.0 m against 14 m for this seed); 0.3× leaves room for other seeds' geometry
    assert rms(es[inw]) < 0.3 * rms(ef[inw])
    assert rms(es[out]) <= rms(ef[out]) + 0.05  # and no worse where GNSS is there (m)
    mid = np.nonzero(inw)[0][np.count_nonzero(inw) // 2]
    assert sm.solution.sigma[mid, 0] < 0.5 * fwd.solution.sigma[mid, 0]
