"""GNSS-outage drills: withhold GNSS over windows, navigate, measure the drift at each window's end.

A drill is a replay (:mod:`ins.nav.feed`, the live code path) that withholds the fixes of its
windows. For one start time a single run
with the longest window answers every shorter length too: a causal filter's solution at
``start + L`` does not depend on whether GNSS would have returned later, so the error after
10 s of a 60 s outage *is* the error of a 10 s outage. Each start is one run, stopped at the end
of its window, branched off a single pass over the log with GNSS (:func:`run_drills`).

Reference at the window's end: ``/truth`` when the log has it (KF-GINS references are IMU-point
trajectories with attitude; a GNSS-derived truth without attitude is treated as antenna point),
else the withheld fixes themselves (antenna point). The solution is an IMU-point solution, so
it is moved to the antenna through the lever arm (``r_ant = r_imu + C_bn · l_b``) before it is
compared with an antenna-point reference.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gnss.geodesy import geodetic_to_ned
from ins.config import mounting
from ins.earth import dpos_ned_to_dllh
from ins.errors import InputError
from ins.nav import feed as F
from ins.nav.layout import X_POS
from ins.nav.withhold import withhold
from ins.replay import LoadedLog, feed
from ins.types import SolutionBatch

#: GNSS speed that counts as "moving" when finding the start of motion, m/s
MOTION_SPEED_MPS = 1.0
#: a reference point must lie within this of the evaluation time, s
REF_TOLERANCE_S = 0.3
#: stop each run this long after its window (the pipeline holds samples for its fix latency)
RUN_MARGIN_S = 2.0


@dataclass
class Reference:
    """Reference positions (GPS s, rad, rad, m) and whether they are antenna points."""

    t_s: np.ndarray
    lat_rad: np.ndarray
    lon_rad: np.ndarray
    h_m: np.ndarray
    antenna: bool
    kind: str  # "truth" | "fixes"


def reference_of(loaded: LoadedLog) -> Reference:
    tr = loaded.truth
    if tr is not None and len(tr):
        has_att = bool(np.all(np.isfinite(tr.rpy_rad)))
        return Reference(tr.t_s, tr.lat_rad, tr.lon_rad, tr.h_m, antenna=not has_att, kind="truth")
    fx = [f for f in loaded.fixes if f.usable]
    if not fx:
        raise InputError(f"{loaded.path}: no usable GNSS fixes and no /truth: nothing to measure drift against")
    return Reference(np.array([f.t_s for f in fx]), np.array([f.lat_rad for f in fx]),
                     np.array([f.lon_rad for f in fx]), np.array([f.h_m for f in fx]), True, "fixes")


def motion_start_s(loaded: LoadedLog) -> float:
    """GPS time at which the vehicle starts moving: the first GNSS epoch at ≥ 1 m/s that stays
    ≥ 1 m/s for 1 s (speed from the fixes' velocity, else from their positions)."""
    fx = [f for f in loaded.fixes if f.usable]
    if len(fx) < 3:
        return float(loaded.imu.t_s[0])
    t = np.array([f.t_s for f in fx])
    v = np.array([f.v_ned_mps for f in fx])
    if np.all(np.isfinite(v[:, :2])):
        spd = np.hypot(v[:, 0], v[:, 1])
    else:
        ned = geodetic_to_ned(np.array([f.lat_rad for f in fx]), np.array([f.lon_rad for f in fx]),
                              np.array([f.h_m for f in fx]), fx[0].lat_rad, fx[0].lon_rad, fx[0].h_m)
        spd = np.r_[0.0, np.hypot(*np.diff(ned[:, :2], axis=0).T) / np.diff(t)]
    moving = spd >= MOTION_SPEED_MPS
    for i in np.nonzero(moving)[0]:
        j = np.searchsorted(t, t[i] + 1.0)
        if np.all(moving[i:j]):
            return float(t[i])
    return float(t[0])


def plan_starts(loaded: LoadedLog, ref: Reference, lengths: list[float], every_s: float | None,
                start_s: float | None, count: int | None = None) -> list[float]:
    """Window starts in seconds from the first IMU sample: ``start_s`` (default 60 s after the
    start of motion), then every ``every_s`` while the longest window still ends on reference."""
    t0_imu = float(loaded.imu.t_s[0])
    if start_s is None:
        start_s = motion_start_s(loaded) - t0_imu + 60.0
    t_end = min(float(ref.t_s[-1]), float(loaded.imu.t_s[-1])) - REF_TOLERANCE_S
    lmax = max(lengths)
    starts = []
    s = float(start_s)
    while t0_imu + s + lmax <= t_end + 1e-9:
        starts.append(s)
        if not every_s or (count is not None and len(starts) >= count):
            break
        s += every_s
    if not starts:
        raise InputError(f"{loaded.path}: no {lmax:g} s window fits: the first would start {start_s:.1f} s "
                         f"after the first IMU sample, the reference ends at {t_end - t0_imu:.1f} s")
    return starts


@dataclass
class WindowRun:
    start_s: float  # from the first IMU sample
    t0_gps_s: float
    curve_t_s: np.ndarray  # time since outage start at each reference point in the window
    curve_h_m: np.ndarray  # horizontal error there
    curve_v_m: np.ndarray  # vertical error (absolute)
    curve_sigma_h_m: np.ndarray  # predicted horizontal 1σ, √((σN² + σE²)/2)
    events: list = field(default_factory=list)


def _body_to_ned(rpy_rad: np.ndarray, v_b: np.ndarray) -> np.ndarray:
    """C_bn(roll, pitch, yaw) · v_b for each row of ``rpy_rad`` (N, 3) → (3, N): the ZYX Euler
    rotations of :func:`ins.rotation.euler_to_dcm` applied one after the other, for all rows at once."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(rpy_rad.T), np.sin(rpy_rad.T)
    x, y, z = v_b[0], cr * v_b[1] - sr * v_b[2], sr * v_b[1] + cr * v_b[2]  # about x (roll)
    x, z = cp * x + sp * z, -sp * x + cp * z  # about y (pitch)
    return np.stack([cy * x - sy * y, sy * x + cy * y, z])  # about z (yaw)


def _solution_at(sol: SolutionBatch, t: np.ndarray, lever_b_m: np.ndarray, antenna: bool):
    """Solution position (antenna point if asked) and σ_N, σ_E at times t (linear in time for
    position, nearest epoch for attitude and σ)."""
    lat = np.interp(t, sol.t_s, sol.lat_rad)
    lon = np.interp(t, sol.t_s, sol.lon_rad)
    h = np.interp(t, sol.t_s, sol.h_m)
    k = np.clip(np.searchsorted(sol.t_s, t), 1, len(sol) - 1)
    k = np.where(np.abs(sol.t_s[k - 1] - t) <= np.abs(sol.t_s[k] - t), k - 1, k)  # nearest epoch
    if antenna and np.any(lever_b_m != 0):
        dllh = dpos_ned_to_dllh(lat, h, _body_to_ned(sol.rpy_rad[k], lever_b_m))
        lat, lon, h = lat + dllh[0], lon + dllh[1], h + dllh[2]
    return lat, lon, h, sol.sigma[k, X_POS], sol.sigma[k, X_POS + 1]


def evaluate_window(sol: SolutionBatch, ref: Reference, t0: float, t1: float, lever_b_m) -> tuple:
    """Errors of the solution against the reference points in [t0, t1] (GPS s)."""
    # up to t1 (+1 ms, the withheld window's own margin): the next fix is fused again
    sel = (ref.t_s >= t0) & (ref.t_s <= t1 + 1e-3)
    if len(sol) < 2:
        e = np.zeros(0)
        return e, e, e, e
    sel &= (ref.t_s >= sol.t_s[0]) & (ref.t_s <= sol.t_s[-1])
    t = ref.t_s[sel]
    if len(t) == 0:
        e = np.zeros(0)
        return e, e, e, e
    lat, lon, h, sn, se = _solution_at(sol, t, np.asarray(lever_b_m, float), ref.antenna)
    rl, ro, rh = ref.lat_rad[sel], ref.lon_rad[sel], ref.h_m[sel]
    # both in one local NED frame at the window's first reference point: over a few km the
    # frame's curvature changes a difference by < 1e-3 of itself
    err = (geodetic_to_ned(lat, lon, h, rl[0], ro[0], rh[0])
           - geodetic_to_ned(rl, ro, rh, rl[0], ro[0], rh[0]))
    # per-axis RMS of the horizontal σ: a consistent filter has |e_h| ≤ 3σ with probability
    # 1 − exp(−4.5) = 98.9 % (Rayleigh), the 2-D reading of "inside 3σ"; √(σN² + σE²) would
    # make that 99.99 % and flatter the filter (tools/drive_study.py uses the same σ)
    return t - t0, np.hypot(err[:, 0], err[:, 1]), np.abs(err[:, 2]), np.sqrt((sn**2 + se**2) / 2)


# --- running ---------------------------------------------------------------------------------
def _window_cfg(loaded: LoadedLog, cfg_kw: dict, t0: float, t1: float):
    from ins.replay import pipeline_config

    # +1 ms: the fix exactly at t0 + lmax is withheld too (windows are [a, b) in the pipeline)
    return pipeline_config(loaded.profiles, withheld=[(t0, t1 + 1e-3)], source=loaded.path, **cfg_kw)


def _window_run(out, ref: Reference, start_s: float, t0: float, t1: float, lever) -> WindowRun:
    sol = out.solution
    sol = sol[(sol.t_s >= t0 - 1.0) & (sol.t_s <= t1 + 1.0)]
    ct, ch, cv, cs = evaluate_window(sol, ref, t0, t1, lever)
    return WindowRun(start_s, t0, ct, ch, cv, cs, [e for e in out.events if t0 - 1 <= e.t_s <= t1 + 1])


def run_window_alone(loaded: LoadedLog, start_s: float, lmax: float, cfg_kw: dict | None = None,
                     ref: Reference | None = None) -> WindowRun:
    """One window replayed from the log's start (what :func:`run_drills` reproduces from its one
    pass, kept as the reference the tests compare it with)."""
    ref = ref or reference_of(loaded)
    t0 = float(loaded.imu.t_s[0]) + start_s
    t1 = t0 + lmax
    cfg = _window_cfg(loaded, cfg_kw or {}, t0, t1)
    out = feed(cfg, loaded.imu, loaded.fixes, t_stop_s=t1 + RUN_MARGIN_S)
    return _window_run(out, ref, start_s, t0, t1, mounting(cfg.mounting_profile).lever_arm_b_m)


def _branch_window(main: F.Feed, loaded: LoadedLog, t0: float, t1: float):
    """Move the GNSS pass up to window [t0, t1]'s first withheld fix, branch off it and run the
    branch to the window's end with the window's fixes withheld; the branch's output."""
    imu = loaded.imu
    # the data a lone run of this window would have: IMU up to its stop, fixes up to that sample
    k = int(np.searchsorted(imu.t_s, t1 + RUN_MARGIN_S, side="right"))
    t_last = (imu.t_s[k - 1] if k else -math.inf) + main.nav.t_offset
    # the pass stops before queueing a fix at or after t0, or before a chunk the lone run cuts short
    F.advance(main, stop_fix_s=t0, stop_sample=k)
    win = [(t0, t1 + 1e-3)]
    fixes = main.fixes[:main.j] + [f for f in withhold(main.fixes[main.j:], win) if f.t_s <= t_last]
    br = F.branch(main, imu[:k], fixes, keep_from_s=t0 - 1.0)
    F.advance(br)
    return F.conclude(br, win)


def run_drills(loaded: LoadedLog, lengths: list[float], starts: list[float], *, jobs: int = 1,
               cfg_kw: dict | None = None, ref: Reference | None = None) -> list[WindowRun]:
    """One run per start, withholding GNSS for ``max(lengths)``; the runs in the order of ``starts``.

    The log is navigated once with GNSS; at each window's start that pass is copied and the copy
    runs on to the window's end without the window's fixes: the same calls, in the same order,
    as a run of the window alone from the log's start (:func:`run_window_alone`), so the same
    numbers, at the cost of one replay plus the windows themselves. ``jobs`` is accepted for
    callers and ignored: the pass is sequential, and one process already does less work than
    the former per-window processes did in parallel.
    """
    from ins.replay import pipeline_config

    del jobs
    ref = ref or reference_of(loaded)
    cfg_kw = cfg_kw or {}
    lmax = max(lengths)
    t_imu0 = float(loaded.imu.t_s[0])
    cfg = pipeline_config(loaded.profiles, source=loaded.path, **cfg_kw)
    lever = mounting(cfg.mounting_profile).lever_arm_b_m
    main = F.begin(cfg, loaded.imu, loaded.fixes)
    runs = {}
    for s in sorted(set(float(x) for x in starts)):
        t0 = t_imu0 + s
        out = _branch_window(main, loaded, t0, t0 + lmax)
        runs[s] = _window_run(out, ref, s, t0, t0 + lmax, lever)
        main.outs = F.recent(main.outs, t0 - 1.0)  # later windows start later: no need for older output
    return [runs[float(s)] for s in starts]


def results(runs: list[WindowRun], lengths: list[float]) -> list[dict]:
    """One entry per (window, length), the error at the reference point nearest start + length."""
    rows = []
    for w in runs:
        for L in lengths:
            if len(w.curve_t_s) == 0:
                continue
            j = int(np.argmin(np.abs(w.curve_t_s - L)))
            if abs(w.curve_t_s[j] - L) > REF_TOLERANCE_S:
                continue
            rows.append({"start_s": round(w.start_s, 3), "length_s": float(L),
                         "horizontal_error_m": round(float(w.curve_h_m[j]), 4),
                         "vertical_error_m": round(float(w.curve_v_m[j]), 4),
                         "predicted_horizontal_sigma_m": round(float(w.curve_sigma_h_m[j]), 4)})
    return rows


def length_key(L: float) -> str:
    return f"{L:g}"


def summarize(rows: list[dict], lengths: list[float]) -> dict:
    out = {}
    for L in lengths:
        r = [x for x in rows if x["length_s"] == float(L)]
        if not r:
            continue
        h = np.array([x["horizontal_error_m"] for x in r])
        s = np.array([x["predicted_horizontal_sigma_m"] for x in r])
        ratio = np.where(s > 0, h / np.where(s > 0, s, 1.0), np.inf)
        out[length_key(L)] = {"windows": len(r),
                              "mean_horizontal_m": round(float(h.mean()), 4),
                              "median_horizontal_m": round(float(np.median(h)), 4),
                              "p95_horizontal_m": round(float(np.percentile(h, 95)), 4),
                              "max_horizontal_m": round(float(h.max()), 4),
                              "rms_horizontal_m": round(float(np.sqrt(np.mean(h**2))), 4),
                              "within_3sigma_fraction": round(float(np.mean(h <= 3 * s)), 4),
                              "beyond_5sigma": int(np.sum(ratio > 5.0)),
                              "worst_error_over_sigma": round(float(ratio.max()), 3),
                              "worst_start_s": float(r[int(np.argmax(ratio))]["start_s"]),
                              "mean_predicted_sigma_m": round(float(s.mean()), 4)}
    return out


def write_json(path, rows: list[dict], summary: dict) -> None:
    Path(path).write_text(json.dumps({"outages": rows, "summary": summary}, indent=1) + "\n")


def format_table(rows: list[dict], summary: dict, ref_kind: str) -> str:
    lines = [f"GNSS outage drills (reference: {'/truth' if ref_kind == 'truth' else 'the withheld fixes'}; "
             "errors at the window's end)",
             f"{'start_s':>8} {'length_s':>8} {'horiz_m':>9} {'vert_m':>8} {'pred_1σ_h_m':>11} {'err/σ':>6}"]
    for r in rows:
        ratio = r["horizontal_error_m"] / r["predicted_horizontal_sigma_m"] if r["predicted_horizontal_sigma_m"] > 0 else math.inf
        lines.append(f"{r['start_s']:8.1f} {r['length_s']:8g} {r['horizontal_error_m']:9.2f} "
                     f"{r['vertical_error_m']:8.2f} {r['predicted_horizontal_sigma_m']:11.2f} {ratio:6.1f}")
    lines.append(summary_table(summary))
    return "\n".join(lines)


def summary_table(summary: dict) -> str:
    """Per length: windows, mean, median, p95, max, the mean predicted 1σ, the fraction ending inside
    3σ, how many beyond 5σ, the worst err/σ and where."""
    lines = [f"{'length_s':>8} {'n':>4} {'mean_m':>7} {'median_m':>8} {'p95_m':>7} {'max_m':>7} {'mean_1σ_m':>9} "
             f"{'≤3σ':>6} {'>5σ':>4} {'worst err/σ':>11}"]
    for k, s in summary.items():
        lines.append(f"{k:>8} {s['windows']:4d} {s['mean_horizontal_m']:7.2f} {s['median_horizontal_m']:8.2f} "
                     f"{s['p95_horizontal_m']:7.2f} {s['max_horizontal_m']:7.2f} {s['mean_predicted_sigma_m']:9.2f} "
                     f"{s['within_3sigma_fraction']:6.1%} {s['beyond_5sigma']:4d} {s['worst_error_over_sigma']:7.1f} "
                     f"@{s['worst_start_s']:g}")
    return "\n".join(lines)


#: above this many windows the plot draws them thin, coloured by start, without a legend entry each
PLOT_LEGEND_MAX = 10


def plot_growth(path, runs: list[WindowRun], lengths: list[float], title: str = "") -> None:
    """Horizontal error against time since the outage began, one curve per window, each with its
    predicted 3σ envelope (dashed); log scale. A dense sweep (many windows) is drawn thin and
    coloured by start time: a legend of dozens of entries would cover the plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(8, 5), dpi=110)
    drawn = [w for w in runs if len(w.curve_t_s)]
    dense = len(drawn) > PLOT_LEGEND_MAX
    cmap = plt.get_cmap("viridis" if dense else "tab10")
    s0, s1 = (min(w.start_s for w in drawn), max(w.start_s for w in drawn)) if drawn else (0.0, 1.0)
    if dense:  # two collections draw in a fraction of the time of two lines a window
        from matplotlib.collections import LineCollection

        c = [cmap((w.start_s - s0) / max(s1 - s0, 1e-9)) for w in drawn]
        ax.add_collection(LineCollection([np.column_stack([w.curve_t_s, np.maximum(w.curve_h_m, 1e-3)])
                                          for w in drawn], colors=c, linewidths=0.7))
        ax.add_collection(LineCollection([np.column_stack([w.curve_t_s, 3 * w.curve_sigma_h_m]) for w in drawn],
                                         colors=c, linewidths=0.4, linestyles="--"))
        ax.autoscale_view()
    for i, w in enumerate([] if dense else drawn):
        ax.plot(w.curve_t_s, np.maximum(w.curve_h_m, 1e-3), color=cmap(i % 10), lw=1.6, label=f"start {w.start_s:.0f} s")
        ax.plot(w.curve_t_s, 3 * w.curve_sigma_h_m, color=cmap(i % 10), lw=1.0, ls="--")
    for L in lengths:
        ax.axvline(L, color="0.6", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("time since GNSS was withheld (s)")
    ax.set_ylabel("horizontal error (m); dashed: predicted 3σ")
    ax.set_title(title or "GNSS outage drills: error growth")
    ax.grid(True, which="both", alpha=0.3)
    if dense:
        ax.legend([Line2D([], [], color=cmap(0.0)), Line2D([], [], color=cmap(1.0))],
                  [f"first window ({s0:.0f} s)", f"last of {len(drawn)} ({s1:.0f} s)"], fontsize=8, loc="lower right")
    elif drawn:
        ax.legend(fontsize=8, loc="lower right")
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.1, top=0.93)  # fixed: tight_layout costs more than the drawing
    fig.savefig(path)
    plt.close(fig)


def drill(loaded: LoadedLog, lengths: list[float], *, every_s: float | None = None,
          start_s: float | None = None, count: int | None = None, jobs: int | None = None,
          cfg_kw: dict | None = None, out_dir=None, rrd: str | None = None, stem: str = "outages") -> dict:
    """Plan, run, evaluate and write a drill (``out_dir/<stem>.json``, ``.png``); returns {"rows",
    "summary", "runs", "table", ...}."""
    ref = reference_of(loaded)
    lengths = sorted(set(float(x) for x in lengths))
    starts = plan_starts(loaded, ref, lengths, every_s, start_s, count)
    runs = run_drills(loaded, lengths, starts, jobs=jobs or 1, cfg_kw=cfg_kw, ref=ref)
    rows = results(runs, lengths)
    summ = summarize(rows, lengths)
    table = format_table(rows, summ, ref.kind)
    missing = [w.start_s for w in runs if len(w.curve_t_s) == 0]
    if missing:
        table += ("\nno solution in the window(s) starting at " + ", ".join(f"{x:.1f}" for x in missing)
                  + " s (the filter was not navigating yet, or no reference there): left out")
    if out_dir is not None:
        out_dir = Path(out_dir)
        write_json(out_dir / f"{stem}.json", rows, summ)
        plot_growth(out_dir / f"{stem}.png", runs, lengths,
                    f"{Path(loaded.path).name}: GNSS withheld {', '.join(f'{x:g}' for x in lengths)} s")
    if rrd:
        write_drill_rrd(rrd, loaded, starts, max(lengths), cfg_kw or {})
    return {"rows": rows, "summary": summ, "runs": runs, "table": table, "starts": starts,
            "reference": ref.kind}


def write_drill_rrd(path, loaded: LoadedLog, starts: list[float], length_s: float, cfg_kw: dict) -> None:
    """One run with every window withheld at once (when they do not overlap), for the viewer."""
    from ins import viewer as V
    from ins.replay import pipeline_config

    t0 = float(loaded.imu.t_s[0])
    wins = []
    for s in starts:
        a, b = t0 + s, t0 + s + length_s
        if wins and a < wins[-1][1] + 5.0:
            continue  # overlapping (or no time to re-converge): keep the earlier one
        wins.append((a, b))
    cfg = pipeline_config(loaded.profiles, withheld=wins, source=loaded.path, **cfg_kw)
    out = feed(cfg, loaded.imu, loaded.fixes)
    gate = float(cfg.filter_profile.get("gnss.gate_prob", 0.9999))
    V.write_rrd(path, out.solution, loaded.fixes, out.innovations, out.events, outages=wins,
                truth=loaded.truth, gate_prob=gate, recording_name=f"{Path(loaded.path).name} drill",
                lever_arm_b_m=mounting(cfg.mounting_profile).lever_arm_b_m)
