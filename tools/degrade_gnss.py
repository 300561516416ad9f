"""Turn a log's RTK fixes into LEA-6T-grade standalone fixes, keeping the RTK as /truth.

    PYTHONPATH=. .venv/bin/python tools/degrade_gnss.py LOG.mcap --out OUT.mcap [--rate 1]
        [--sigma-gm-m 1.8] [--tau-s 120] [--white-m 0.5] [--jump-every-s 0] [--seed 0] [--force]

The new log holds the input's IMU samples and profiles unchanged, except that its GNSS profile
is ``config/gnss/lea-6t.toml`` (so the filter uses that receiver's accuracy floors); its GNSS
fixes are :func:`ins.sim.degrade.degrade_fixes` of the input's (defaults from the profile's
``[degrade]`` section, each overridable here); its /truth is the input's usable RTK fixes at
their own rate as an antenna-point trajectory (attitude NaN), which is what
:func:`ins.outage.reference_of` then measures against. A log that already has /truth (a
simulated one) keeps it: that truth is better than its fixes. Metadata "degrade" records the
parameters, the seed and the source log. The source's raw frames (/imu/raw, /gnss/ubx) and
/events are not copied: raw UBX would contradict the degraded fixes.

If the source GNSS profile declares a velocity lag (``timing.velocity_lag_s``) the lag is kept
in the new profile: the degraded velocity is the RTK velocity plus noise and still lags.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from ins.config import dumps_toml, resolve_profile  # noqa: E402
from ins.errors import InputError  # noqa: E402
from ins.sim.degrade import DegradeParams, degrade_fixes, horizontal_error_m, truth_batch  # noqa: E402

GNSS_PROFILE = "lea-6t"


def gnss_profile(source_gnss):
    """The LEA-6T profile (a Profile, or TOML text when the source's velocity lag is carried)."""
    lea = resolve_profile(GNSS_PROFILE, "gnss")
    lag = float(source_gnss.get("timing.velocity_lag_s", 0.0)) if source_gnss is not None else 0.0
    if lag == 0.0:
        return lea
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in lea.data.items()}
    data.setdefault("timing", {})["velocity_lag_s"] = lag
    data["source"] = (f"{lea.get('source', '')}; timing.velocity_lag_s = {lag:g} s kept from the source log's "
                      f"profile '{source_gnss.name}' (the degraded velocity is its velocity plus noise)")
    return dumps_toml(data)


def params(a) -> DegradeParams:
    rate = 1.0 / a.jump_every_s if a.jump_every_s else None
    lea = resolve_profile(GNSS_PROFILE, "gnss")
    max_rate = float(lea.get("rates.max_nav_rate_hz", 5.0))
    if a.rate is not None and a.rate > max_rate:
        raise InputError(f"--rate {a.rate:g}: the {lea.get('model', GNSS_PROFILE)} navigates at {max_rate:g} Hz at most")
    try:
        return DegradeParams.from_profile(lea, rate_hz=a.rate,
                                          sigma_gm_m=a.sigma_gm_m, tau_s=a.tau_s, white_m=a.white_m,
                                          jump_rate_hz=rate)
    except ValueError as e:
        raise InputError(str(e)) from None


def write(a, loaded, d, p: DegradeParams, out_tmp: str) -> str:
    from ins.log import LogWriter

    rtk = sorted((f for f in loaded.fixes if f.usable), key=lambda f: f.t_s)
    kept = loaded.truth is not None and len(loaded.truth) > 0
    truth = loaded.truth if kept else truth_batch(rtk)
    prof = dict(loaded.profiles)
    prof["gnss"] = gnss_profile(loaded.profiles.get("gnss"))
    meta = {f.name: repr(getattr(p, f.name)) for f in dataclasses.fields(p)}
    meta.update(seed=str(a.seed), source_log=str(a.log), rtk_fixes=str(len(rtk)), fixes=str(len(d.fixes)),
                truth="the source log's /truth" if kept else "the source log's RTK fixes (antenna point)",
                jumps=str(len(d.jumps)))
    with LogWriter(out_tmp, profiles=prof, config={"command": "tools/degrade_gnss.py " + " ".join(a.argv)},
                   source=f"degraded GNSS ({GNSS_PROFILE}) from {a.log}", crash_safe=False) as w:
        w.write_metadata("degrade", meta)
        for k in range(0, len(loaded.imu), 100_000):
            w.write_imu(loaded.imu[k:k + 100_000])
        for f in d.fixes:
            w.write_fix(f)
        w.write_truth(truth)
    return meta["truth"]


def run(a) -> int:
    from ins.replay import load_log

    out = Path(a.out)
    if out.exists() and not a.force:
        raise InputError(f"{out}: exists; give --force to overwrite it")
    if not out.parent.is_dir():
        raise InputError(f"{out}: directory {out.parent} does not exist")
    if out.resolve() == Path(a.log).resolve():
        raise InputError(f"{out}: the output would overwrite the input log")
    p = params(a)
    loaded = load_log(a.log)
    if not any(f.usable for f in loaded.fixes):
        raise InputError(f"{a.log}: no usable GNSS fixes (/gnss/solution) to degrade")
    d = degrade_fixes(loaded.fixes, p, np.random.default_rng(a.seed))
    if not d.fixes:
        raise InputError(f"{a.log}: no GNSS fix lies within {p.grid_tolerance_s:g} s of a {p.rate_hz:g} Hz "
                         "epoch (whole-second grid): nothing to degrade")
    tmp = str(out) + ".part"
    try:
        truth = write(a, loaded, d, p, tmp)
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    e_h = horizontal_error_m(d.fixes, d.truth)
    h_acc = np.array([f.h_acc_m for f in d.fixes])
    print(f"wrote {out}: {len(d.fixes)} fixes at {p.rate_hz:g} Hz from {sum(f.usable for f in loaded.fixes)} RTK fixes "
          f"(GM {p.sigma_gm_m:g} m τ {p.tau_s:g} s + white {p.white_m:g} m, {len(d.jumps)} multipath jumps, seed {a.seed}); "
          f"truth: {truth}")
    print(f"  horizontal error vs RTK: RMS {np.sqrt(np.mean(e_h**2)):.2f} m, median {np.median(e_h):.2f} m, "
          f"max {e_h.max():.2f} m; median hAcc {np.median(h_acc):.2f} m, |e_h| ≤ hAcc on {np.mean(e_h <= h_acc):.0%}")
    return 0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(prog="degrade_gnss.py", description=__doc__.splitlines()[0])
    ap.add_argument("log", help="input .mcap with RTK fixes")
    ap.add_argument("--out", required=True, help="output .mcap")
    ap.add_argument("--rate", type=float, default=None, help="output fixes per second, 1 or 5 (default: profile, 1)")
    ap.add_argument("--sigma-gm-m", type=float, default=None, help="horizontal Gauss–Markov σ per axis, m (1.8)")
    ap.add_argument("--tau-s", type=float, default=None, help="its correlation time, s (120)")
    ap.add_argument("--white-m", type=float, default=None, help="horizontal white σ per axis, m (0.5)")
    ap.add_argument("--jump-every-s", type=float, default=0.0, help="mean time between multipath jumps, s (0: none)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--force", action="store_true", help="overwrite an existing output")
    a = ap.parse_args(argv)
    a.argv = argv
    if a.jump_every_s < 0:
        ap.error(f"--jump-every-s must be ≥ 0, got {a.jump_every_s:g}")
    from ins.cli.common import run_main

    return run_main(lambda _argv: run(a), argv)


if __name__ == "__main__":
    sys.exit(main())
