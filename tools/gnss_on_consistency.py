"""How honest the filter's σ is with GNSS on: the replay of a log against its /truth.

    PYTHONPATH=. .venv/bin/python tools/gnss_on_consistency.py LOG.mcap [LOG2.mcap …] [--skip-s 60]
        [--filter-profile NAME|PATH]

For a log with /truth (a simulated one, or one made by ``tools/degrade_gnss.py``, whose truth is
the withheld RTK) it runs the replay's pipeline once with every fix and prints, over the epochs
of the truth from ``--skip-s`` after the first solution on:

- the fixes' own horizontal RMS error against the truth, and the solution's;
- the fraction of epochs with |e_h| ≤ 3σ, σ the per-axis RMS of σ_N, σ_E (the Rayleigh reading:
  98.9 % for a consistent filter, as ``ins.outage.evaluate_window`` counts it);
- the σ ratio √mean(σ_N² + σ_E²) / √mean(e_N² + e_E²): 1 for a consistent filter, above 1
  conservative, below 1 overconfident.

The skip leaves out the alignment and the first convergence (a heading still being resolved).
With several logs (say one drive degraded with several seeds) a last line pools their epochs: a
9-minute drive holds only a few correlation times of a τ = 120 s receiver error, so one
realization's RMS scatters by a factor of two about the model's, and the pooled ratio is the one
that says whether σ is honest.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

from ins.errors import InputError  # noqa: E402


def consistency(loaded, cfg, skip_s: float = 60.0) -> dict:
    """The figures above for one run of ``cfg`` on ``loaded`` (dict of floats)."""
    from ins.config import mounting
    from ins.earth import radii
    from ins.outage import evaluate_window, reference_of
    from ins.replay import feed

    ref = reference_of(loaded)
    if ref.kind != "truth":
        raise InputError(f"{loaded.path}: no /truth to measure the solution against")
    out = feed(cfg, loaded.imu, loaded.fixes)
    sol = out.solution
    if len(sol) < 2:
        raise InputError(f"{loaded.path}: the run gave no solution")
    lever = mounting(cfg.mounting_profile).lever_arm_b_m
    t0 = float(sol.t_s[0]) + skip_s
    _, e_h, _, sig = evaluate_window(sol, ref, t0, float(sol.t_s[-1]), lever)
    fx = [f for f in loaded.fixes if f.usable and t0 <= f.t_s <= ref.t_s[-1]]
    t = np.array([f.t_s for f in fx])
    lat = np.interp(t, ref.t_s, ref.lat_rad)
    R_N, R_E = radii(lat)
    dn = (np.array([f.lat_rad for f in fx]) - lat) * R_N
    de = (np.array([f.lon_rad for f in fx]) - np.interp(t, ref.t_s, ref.lon_rad)) * R_E * np.cos(lat)
    e_fix = np.hypot(dn, de)  # the fixes against the truth (both antenna points), small-offset NED
    return {"epochs": int(len(e_h)), "fix_rms_m": float(np.sqrt(np.mean(e_fix**2))) if len(e_fix) else float("nan"),
            "rms_m": float(np.sqrt(np.mean(e_h**2))), "inside_3sigma": float(np.mean(e_h <= 3.0 * sig)),
            "sigma_ratio": float(np.sqrt(np.mean(2.0 * sig**2)) / np.sqrt(np.mean(e_h**2))),
            "median_sigma_h_m": float(np.median(np.sqrt(2.0) * sig)),
            "sum_e2_m2": float(np.sum(e_h**2)), "sum_sigma2_m2": float(np.sum(2.0 * sig**2))}


def pooled(runs: list[dict]) -> dict:
    """The epochs of several runs together: their inside-3σ fraction and σ ratio."""
    n = sum(r["epochs"] for r in runs)
    return {"epochs": n, "inside_3sigma": sum(r["inside_3sigma"] * r["epochs"] for r in runs) / n,
            "sigma_ratio": float(np.sqrt(sum(r["sum_sigma2_m2"] for r in runs) / sum(r["sum_e2_m2"] for r in runs)))}


def print_run(name: str, c: dict, skip_s: float) -> None:
    print(f"{name}: {c['epochs']} truth epochs from {skip_s:g} s after the first solution")
    print(f"  fixes' horizontal RMS {c['fix_rms_m']:.2f} m; solution's {c['rms_m']:.2f} m")
    print(f"  |e_h| <= 3 sigma on {100 * c['inside_3sigma']:.1f} % of epochs; sigma / RMS {c['sigma_ratio']:.2f} "
          f"(median horizontal sigma {c['median_sigma_h_m']:.2f} m)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("log", nargs="+")
    ap.add_argument("--skip-s", type=float, default=60.0, help="seconds after the first solution left out")
    ap.add_argument("--filter-profile", help="instead of the log's (a bundled name or a path)")
    a = ap.parse_args(argv)
    from ins.replay import load_log, pipeline_config

    runs = []
    for path in a.log:
        try:
            loaded = load_log(path)
            cfg = pipeline_config(loaded.profiles, source=path, filter_profile=a.filter_profile)
            c = consistency(loaded, cfg, a.skip_s)
        except InputError as e:
            print(f"error: {e}", file=sys.stderr)
            return 1
        print_run(path, c, a.skip_s)
        runs.append(c)
    if len(runs) > 1:
        p = pooled(runs)
        print(f"pooled over {len(runs)} logs ({p['epochs']} epochs): |e_h| <= 3 sigma on "
              f"{100 * p['inside_3sigma']:.1f} %; sigma / RMS {p['sigma_ratio']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
