"""alignment.json and report.md from an :class:`~ins.align.AlignmentResult` (degrees at this edge).

The report's first table follows the paper's Tables 2–3 (per session: set angle, mean, min, max,
variance and standard deviation of the block attitudes), with our predicted block σ beside the
measured one and, when the true tilt is known (``--expected-roll/--expected-pitch``), the error
of the mean.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ins.align import AlignmentResult

_R2D = 180.0 / math.pi


def _deg(x):
    return None if x is None or not math.isfinite(x) else x * _R2D


def _clean(o):
    """JSON-safe: numpy → Python, NaN/inf → null, tuples → lists."""
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o


def result_dict(res: AlignmentResult, expected_roll_deg: float | None = None,
                expected_pitch_deg: float | None = None, extra: dict | None = None) -> dict:
    """The alignment.json content (contract keys first, then context)."""
    stats = dict(res.stats)
    if expected_roll_deg is not None:
        stats["roll_expected_deg"] = expected_roll_deg
        stats["roll_error_deg"] = res.roll_rad * _R2D - expected_roll_deg
        if stats.get("roll"):
            stats["roll"] = dict(stats["roll"], error_of_mean_deg=stats["roll"]["mean_deg"] - expected_roll_deg)
    if expected_pitch_deg is not None:
        stats["pitch_expected_deg"] = expected_pitch_deg
        stats["pitch_error_deg"] = res.pitch_rad * _R2D - expected_pitch_deg
        if stats.get("pitch"):
            stats["pitch"] = dict(stats["pitch"], error_of_mean_deg=stats["pitch"]["mean_deg"] - expected_pitch_deg)
    d = {
        "roll_deg": _deg(res.roll_rad),
        "pitch_deg": _deg(res.pitch_rad),
        "yaw_deg": _deg(res.yaw_rad),
        "roll_sigma_deg": _deg(res.roll_sigma_rad),
        "pitch_sigma_deg": _deg(res.pitch_sigma_rad),
        "yaw_sigma_deg": _deg(res.yaw_sigma_rad),
        "gyrocompass_feasible": bool(res.gyrocompass_feasible),
        "heading_source": res.heading_source,
        "verdict": res.verdict,
        "blocks": res.blocks,
        "stats": stats,
        "stationary": bool(res.stationary),
        "roll_sigma_total_deg": _deg(res.roll_sigma_total_rad),
        "pitch_sigma_total_deg": _deg(res.pitch_sigma_total_rad),
        "t0_s": res.t0_s,
        "t1_s": res.t1_s,
        "motion_s": [(a - res.t0_s, c - res.t0_s) for a, c in res.motion],
    }
    if extra:
        d.update(extra)
    return _clean(d)


def _f(x, nd=4):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{nd}f}"


def _g(x):
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.3g}"


def report_md(d: dict) -> str:
    """report.md from the alignment.json dict (so the two can never disagree)."""
    s = d["stats"]
    L = ["# Static alignment", ""]
    if d.get("input"):
        L += [f"Input: `{d['input']}`; window {_f(d.get('window_start_s'), 2)} s + {_f(s.get('window_s'), 1)} s "
              f"({s.get('samples_used', s.get('samples'))} samples at {_f(s.get('rate_hz'), 1)} Hz); "
              f"IMU profile `{d.get('imu_profile', '?')}`, mounting `{d.get('mounting_profile', '?')}`.", ""]
    L += ["**Verdict.** " + d["verdict"], ""]
    L += ["## Leveling: block statistics (paper Tables 2–3 layout)", "",
          f"{s.get('blocks')} blocks of {_g(s.get('block_s'))} s.", "",
          "| angle | set / expected (°) | mean (°) | min (°) | max (°) | variance (°²) | std (°) "
          "| predicted block σ (°) | error of mean (°) |",
          "|---|---|---|---|---|---|---|---|---|"]
    pb = s.get("predicted_block_sigma_deg", {})
    for ang in ("pitch", "roll"):
        st = s.get(ang) or {}
        L.append(f"| {ang} | {_f(s.get(ang + '_expected_deg'), 5)} | {_f(st.get('mean_deg'))} | {_f(st.get('min_deg'))} "
                 f"| {_f(st.get('max_deg'))} | {_g(st.get('variance_deg2'))} | {_f(st.get('std_deg'))} "
                 f"| {_f(pb.get(ang))} | {_f(st.get('error_of_mean_deg'))} |")
    if s.get("yaw"):
        st = s["yaw"]
        L.append(f"| yaw | – | {_f(st.get('mean_deg'))} | {_f(st.get('min_deg'))} | {_f(st.get('max_deg'))} "
                 f"| {_g(st.get('variance_deg2'))} | {_f(st.get('std_deg'))} | – | – |")
    L += ["", "## Attitude over the whole window", "",
          "| quantity | value (°) | predicted σ (°) | σ incl. accelerometer turn-on bias (°) |", "|---|---|---|---|",
          f"| roll | {_f(d['roll_deg'])} | {_f(d['roll_sigma_deg'])} | {_f(d.get('roll_sigma_total_deg'))} |",
          f"| pitch | {_f(d['pitch_deg'])} | {_f(d['pitch_sigma_deg'])} | {_f(d.get('pitch_sigma_total_deg'))} |",
          f"| yaw ({d['heading_source']}) | {_f(d['yaw_deg'], 3)} | {_f(d['yaw_sigma_deg'], 3)} | – |", ""]
    gc = s.get("gyrocompass")
    if gc:
        L += ["## Gyrocompassing budget", "",
              "| term | value |", "|---|---|",
              f"| horizontal Earth rate ω_e·cos L at {_f(s.get('lat_deg'), 3)}° | {_g(gc['horizontal_earth_rate_deg_h'])} °/h |",
              f"| gyro turn-on bias (σ0) | {_g(gc['turn_on_bias_deg_h'])} °/h |",
              f"| bias instability floor (0.664·B) | {_g(gc['bias_instability_floor_deg_h'])} °/h |",
              f"| white noise over the window (N/√T) | {_g(gc['white_deg_h'])} °/h |",
              f"| total rate error across north | {_g(gc['gyro_rate_sigma_deg_h'])} °/h |",
              f"| tilt term (σ_tilt·tan L) | {_g(gc['tilt_term_deg'])} ° |",
              f"| gyrocompass yaw | {_f(gc['yaw_deg'], 3)} ° |",
              f"| predicted σ_yaw | {_g(gc['yaw_sigma_deg'])} ° (limit {_g(gc['yaw_sigma_limit_deg'])} °) |",
              f"| feasible | {'yes' if d['gyrocompass_feasible'] else 'no'} |", ""]
    if s.get("gnss_cog"):
        c = s["gnss_cog"]
        L += [f"GNSS course over ground: {_f(c['yaw_deg'], 2)}° ± {_f(c['sigma_deg'], 2)}° at "
              f"{_f(c['t_rel_s'], 2)} s (speed {_f(c['speed_mps'], 2)} m/s).", ""]
    L += ["## Stationarity check", "",
          f"Window {_g(s.get('stationary_window_s'))} s, threshold {_g(s.get('stationary_threshold_sigma'))} σ "
          f"(family-wise over the whole window: {_f(s.get('stationary_family_sigma'), 2)} σ).", "",
          "| sensor | max window std (x, y, z) | threshold (x, y, z) |", "|---|---|---|",
          f"| gyro (°/s) | {', '.join(_f(v, 3) for v in s.get('max_window_gyro_std_dps', []))} "
          f"| {', '.join(_f(v, 3) for v in s.get('stationary_gyro_threshold_dps', []))} |",
          f"| accel (m/s²) | {', '.join(_f(v, 4) for v in s.get('max_window_accel_std_mps2', []))} "
          f"| {', '.join(_f(v, 4) for v in s.get('stationary_accel_threshold_mps2', []))} |", ""]
    if d.get("motion_s"):
        L += ["Motion at (s from the window start): " + ", ".join(f"{a:.2f}–{b:.2f}" for a, b in d["motion_s"][:20]), ""]
    if s.get("transients_s"):
        L += ["Short disturbances dropped (s): " + ", ".join(f"{a:.2f}–{b:.2f}" for a, b in s["transients_s"]), ""]
    if d.get("stationary_segments_s"):
        L += ["Stationary segments of the input (s from its start, ≥ 5 s): "
              + ", ".join(f"{a:.1f}–{b:.1f}" for a, b in d["stationary_segments_s"][:20]), ""]
    if d["blocks"]:
        L += ["## Blocks", "", "| t0 (s) | roll (°) | pitch (°) | yaw (°) |", "|---|---|---|---|"]
        for b in d["blocks"]:
            L.append(f"| {_f(b['t0_s'], 2)} | {_f(b['roll_deg'])} | {_f(b['pitch_deg'])} | {_f(b['yaw_deg'], 3)} |")
        L.append("")
    return "\n".join(L)


def write_outputs(out_dir: str | Path, d: dict) -> tuple[Path, Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pj, pm = out / "alignment.json", out / "report.md"
    pj.write_text(json.dumps(d, indent=2, ensure_ascii=False, allow_nan=False) + "\n", encoding="utf-8")
    pm.write_text(report_md(d), encoding="utf-8")
    return pj, pm
