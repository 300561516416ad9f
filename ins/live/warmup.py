"""Warm-up of the live path: every numba kernel a live run meets, loaded before the ports open."""
from __future__ import annotations

import numpy as np

from ins.log.solution import encode_nav_state
from ins.predictor import PredictorState, advance_navigator, extend
from ins.predictor import solution as predicted_solution
from ins.types import GnssFix, ImuBatch


def kernels_cached() -> bool:
    """Whether numba's cache for this checkout holds kernels already (else the warm-up compiles)."""
    from pathlib import Path

    import ins

    d = getattr(ins, "KERNEL_CACHE_DIR", None)
    try:
        return d is not None and any(Path(d).rglob("*.nbi"))
    except OSError:
        return False


def warm_up_pipeline(imu_profile, filter_profile, mounting_profile, gnss_profile, hold_s: float = 0.5) -> list[str]:
    """Take every code path a live run meets once, on synthetic data in small pushes.

    The first call of a numba kernel in a process is a cache load (or a compilation after an
    edit), and the alignment steps run once per session: at the first sample, at the end of
    levelling (gyrocompass), at the heading hand-over (first filter and GNSS-update kernels) and
    at the first GNSS rejection (the Python update path) a live run would stall for one long
    push each (docs/live.md has the figures). The script, at 100 samples/s whatever the live
    rate (kernels are compiled per argument type, not per rate, and a higher rate would only
    make the warm-up longer): 6 s at rest (levelling; the gyrocompass is tried), 4 s at 1 m/s² north, 3 s at
    4 m/s (heading from the course over ground, navigating, GNSS updates in the compiled loop,
    one fix 200 m off: NIS gate and the event-by-event path), 4 s braking and 5 s at rest
    (ZUPT), fixes at 5 Hz. Returns the kinds of the events it produced (a test checks that it
    reached each stage).
    """
    from ins.pipeline import Navigator, PipelineConfig

    g = 9.80
    dt = 0.01
    t_rel = np.arange(1, int(22.0 / dt) + 1) * dt
    acc = np.where(t_rel < 6.0, 0.0, np.where(t_rel < 10.0, 1.0, np.where(t_rel < 13.0, 0.0,
                                                                          np.where(t_rel < 17.0, -1.0, 0.0))))
    n = len(t_rel)
    # sensor noise, and road vibration while moving (else the variance test sees rest throughout)
    rng = np.random.default_rng(0)
    moving = ((t_rel >= 6.0) & (t_rel < 17.0))[:, None]
    w = rng.normal(0.0, 1e-4, (n, 3)) + moving * rng.normal(0.0, 0.02, (n, 3))
    f = np.column_stack([acc, np.zeros(n), np.full(n, -g)]) + rng.normal(0.0, 1e-3, (n, 3)) \
        + moving * rng.normal(0.0, 0.3, (n, 3))
    t0 = 1.0e9
    b = ImuBatch(t_s=t0 + t_rel, dt_s=np.full(n, dt), omega_ib_b_rps=w, f_ib_b_mps2=f,
                 flags=np.full(n, 1, dtype=np.uint16))
    v = np.cumsum(acc) * dt
    x = np.cumsum(v) * dt
    lat0, lon, h = 0.9, 0.35, 100.0
    fixes = []
    for tf in np.arange(0.2, 22.0, 0.2):
        i = min(int(round(tf / dt)) - 1, n - 1)
        outlier = 200.0 if abs(tf - 12.0) < 0.01 else 0.0
        fixes.append(GnssFix(t_s=t0 + tf, lat_rad=lat0 + (x[i] + outlier) / 6.37e6, lon_rad=lon, h_m=h,
                             v_ned_mps=np.array([v[i], 0.0, 0.0]), h_acc_m=2.0, v_acc_m=3.0, s_acc_mps=0.2,
                             num_sv=8))
    nav = Navigator(PipelineConfig(imu_profile, filter_profile, mounting_profile, gnss_profile, hold_s=hold_s,
                                   output_rate_hz=10.0))
    k, j = 2, 0  # small pushes, as the reader delivers them
    kinds: list[str] = []
    # the output predictor too: its kernel's first call in a process is a compile or a cache
    # load, which once stalled a live run's main loop at the heading hand-over
    pst = PredictorState()
    for i in range(0, n, k):
        kinds += [e.kind for e in nav.push_imu(b[i:i + k]).events]
        rt_t, rt_nom = advance_navigator(pst, nav)
        if len(rt_t):
            encode_nav_state(predicted_solution(rt_t, rt_nom, pst.sigma))
        while j < len(fixes) and fixes[j].t_s <= b.t_s[min(i + k, n) - 1] - 0.05:
            kinds += [e.kind for e in nav.push_fix(fixes[j]).events]
            advance_navigator(pst, nav)
            j += 1
    if pst.valid:  # the live fast path (ins.predictor.extend) on one more sample
        extend(pst, np.array([pst.t_s + dt]), np.array([dt]), np.zeros((1, 3)), np.array([[0.0, 0.0, -g]]), True)
    kinds += [e.kind for e in nav.finish().events]
    if pst.reseeds:
        kinds.append("predictor")
    return kinds


def warm_up_session(session) -> None:
    """Run throwaway navigators before the ports open: numba loads (or compiles) every kernel of
    the live path now, not while the first real samples wait (see :func:`warm_up_pipeline`)."""
    import sys

    cfg = session.cfg
    cold = not kernels_cached()
    if cold:
        session.console.say("first run of this checkout: compiling the navigation kernels (a few minutes "
                            "on a slow machine; once, they are cached); the devices wait")
    t0 = session.clock.now()
    try:
        warm_up_pipeline(cfg.imu_profile, cfg.filter_profile, cfg.mounting_profile, cfg.gnss_profile, cfg.hold_s)
    except Exception as e:  # a warm-up problem is not the user's: say so and go on
        print(f"ins-run: warning: pipeline warm-up failed ({type(e).__name__}: {e})", file=sys.stderr)
    if cold:
        session.console.say(f"kernels compiled in {session.clock.now() - t0:.0f} s")
