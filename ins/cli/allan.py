"""`ins-allan`: overlapping Allan deviation and IEEE-952 noise fit of static IMU recordings.

    ins-allan INPUT... --out DIR [--gaps error|split|fill] [--tau-max S] [--per-decade K]

INPUT is a project MCAP log (/imu topic) or an IMU CSV (t,gx,gy,gz,ax,ay,az in s, rad/s, m/s²).
Several inputs are sessions of one sensor: each is analysed alone and all are pooled. DIR gets
allan.json, noise.toml (an IMU profile the filter reads, with the record's mean as the turn-on
bias), imu.yaml (Kalibr), allan.png, report.md.

A record whose magnitudes say it is not SI (|f̄| ≈ 1: g; gyro noise 57× any MEMS part: °/s) is
refused naming the column and the flag (--accel-unit, --gyro-unit). Shocks (0.1 s bursts far
above the white noise) are refused with their times; --gaps split cuts them out. A record too
short to identify the random walks gets no imu.yaml and exit status 1.
"""
from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ins.allan import CHANNELS, GAP_POLICIES, combine_sums, spool_imu, spool_parts, tau_grid
from ins.allan_report import (Analysis, ChannelResult, kalibr_refusal, kalibr_yaml, noise_profile_toml, plot_png,
                              preload, report_md, write_json)
from ins.cli.common import logger, parser, run_main
from ins.cli.outputs import out_dir, staged_dir
from ins.config import ProfileError, resolve_profile
from ins.earth import G0_MPS2
from ins.errors import InputError
from ins.noisefit import fit_noise
from ins.static_checks import SHOCK_SIGMA, cut_spans, record_stats, turn_on_bias, unit_problems

#: Unit flag value → factor to SI.
GYRO_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180.0}
ACCEL_UNITS = {"m/s2": 1.0, "g": G0_MPS2, "mg": 1e-3 * G0_MPS2}
#: what ins-allan writes into DIR (one not written this run is removed: no stale plot or imu.yaml)
OUTPUTS = ("allan.json", "noise.toml", "imu.yaml", "report.md", "allan.png")
#: A fit worse than this reduced χ² is flagged on the console (the IEEE-952 terms do not
#: describe the curve: a bump, a filter, a temperature cycle).
CHI2_WARN = 5.0


def _batches(path: Path, chunk: int):
    """IMU batches of one input, and the sample count when known (for the progress bar)."""
    from ins.imu_csv import iter_imu_csv

    with open(path, "rb") as fh:
        head = fh.read(8)
    if head.startswith(b"\x89MCAP"):
        from ins.log.stream import count_imu, stream_imu_columns

        # streamed in windows: a 24 h log (≈ 3.9 GB) never sits in memory
        n = count_imu(path)
        if n == 0:
            raise InputError(f"{path}: MCAP log has no /imu samples")
        return stream_imu_columns(path, chunk), n  # times + the six channels only, channel-major
    return iter_imu_csv(path, chunk), None  # streamed: one chunk in memory


def _progress(total, desc):
    from ins.cli.progress import bar, update_fn

    b = bar(total, desc)
    return b, update_fn(b)


def _args(argv):
    p = parser("ins-allan", __doc__)
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="MCAP logs or IMU CSV files (sessions of one sensor)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--gaps", choices=GAP_POLICIES, default="error",
                   help="non-uniform sampling: error (default), split into uniform segments and pool, "
                        "or fill short gaps by interpolation")
    p.add_argument("--tau-max", type=float, metavar="S", help="longest τ (default T/10 of the longest segment)")
    p.add_argument("--max-frac", type=float, default=0.1, metavar="F", help="τ cap as a fraction of T (default 0.1)")
    p.add_argument("--per-decade", type=float, default=10.0, metavar="K", help="τ per decade (default 10)")
    p.add_argument("--name", help="name of the generated IMU profile (default: <first input>-allan)")
    p.add_argument("--imu-profile", metavar="NAME|PATH",
                   help="copy the other sections (device, ranges, turn-on bias) from this IMU profile")
    p.add_argument("--reference", metavar="NAME|PATH",
                   help="IMU profile whose [paper]/[datasheet] values the report compares with "
                        "(default: --imu-profile, else adis16354)")
    p.add_argument("--gyro-unit", choices=tuple(GYRO_UNITS), default="rad/s", help="unit of the gyro columns (default rad/s)")
    p.add_argument("--accel-unit", choices=tuple(ACCEL_UNITS), default="m/s2",
                   help="unit of the accelerometer columns (default m/s2)")
    p.add_argument("--shock-sigma", type=float, default=SHOCK_SIGMA, metavar="K",
                   help=f"a 0.1 s block whose RMS exceeds K × the white noise is a shock (default {SHOCK_SIGMA:g}; 0: off)")
    p.add_argument("--no-kalibr", action="store_true", help="skip imu.yaml")
    p.add_argument("--topic", default="/imu", help="rostopic written into imu.yaml")
    p.add_argument("--chunk", type=int, default=262144, help=argparse_hidden())
    p.add_argument("--no-plot", action="store_true", help="skip allan.png")
    return p.parse_args(argv)


def _scaled(batches, k_gyro: float, k_accel: float):
    """The batches with the gyro channels × ``k_gyro`` and the accelerometer channels ×
    ``k_accel`` (the --gyro-unit/--accel-unit factors to SI), in place: each batch is fresh."""
    for b in batches:
        y = getattr(b, "y", None)  # ins.log.stream.ImuColumns: channel-major
        if y is not None:
            y[0:3] *= k_gyro
            y[3:6] *= k_accel
        else:
            b.omega_ib_b_rps *= k_gyro
            b.f_ib_b_mps2 *= k_accel
        yield b


def _spool_all(paths, work: str, a) -> list:
    """Every input checked and spooled to ``work``; all must share one sample period (1 %)."""
    spools = []
    k_g, k_a = GYRO_UNITS[a.gyro_unit], ACCEL_UNITS[a.accel_unit]
    for x in paths:
        batches, n = _batches(x, a.chunk)
        if k_g != 1.0 or k_a != 1.0:
            batches = _scaled(batches, k_g, k_a)
        bar, upd = _progress(n, x.name)
        try:
            spools.append(spool_imu(batches, work, str(x), a.gaps, progress=upd, csv=n is None))
        finally:
            if bar is not None:
                bar.close()
    tau0 = spools[0].tau0_s
    for s in spools[1:]:
        if abs(s.tau0_s / tau0 - 1) > 0.01:
            raise InputError(f"{s.name}: sample period {s.tau0_s:g} s differs from {spools[0].name}'s "
                             f"{tau0:g} s; analyse sessions of different rates separately")
    return spools


def _check_records(spools, a) -> list:
    """Each spool's :class:`ins.static_checks.RecordStats`. A record whose magnitudes say it is
    not SI is refused (for a sensor whose unit flag was left at SI); shocks are refused under
    --gaps error, else cut out of the spool's segments (and reported by :func:`_analysis`)."""
    out = []
    for s in spools:
        st = record_stats(s, CHANNELS, a.shock_sigma)
        probs = [q for q in unit_problems(st.mean, st.sigma_w, s.tau0_s)
                 if (a.gyro_unit == "rad/s" if q.startswith("column g") else a.accel_unit == "m/s2")]
        if probs:
            raise InputError(f"{s.name}: " + "; ".join(probs))
        if st.shocks:
            if a.gaps == "error":
                raise InputError(f"{s.name}: {_shock_text(st.shocks, s.tau0_s)}; choose --gaps split to cut "
                                 f"them out and pool the rest (or --shock-sigma 0 to keep them)")
            s.segments = cut_spans(s.segments, [(sh.i0, sh.i1) for sh in st.shocks])
        out.append(st)
    return out


def _shock_text(shocks, tau0_s: float, limit: int = 5) -> str:
    more = f" and {len(shocks) - limit} more" if len(shocks) > limit else ""
    return (f"{len(shocks)} shock(s) (0.1 s bursts above the white noise) at "
            f"{'; '.join(sh.describe(tau0_s) for sh in shocks[:limit])}{more}, s from the first sample")


def _session_sums(spools, m: np.ndarray) -> dict:
    """Each session's sums on the common grid m, per channel: one phase array in memory at a time."""
    parts = {c: [] for c in CHANNELS}
    bar, upd = _progress(6 * len(spools), "ADEV")
    for s in spools:
        for ci, c in enumerate(CHANNELS):
            parts[c].append(spool_parts(s, ci, m))
            if upd:
                upd(1)
    if bar is not None:
        bar.close()
    return parts


def _sampling_notes(ss, gaps: str) -> tuple[list, list]:
    """(sampling rows for allan.json, warnings) of the spools ``ss``."""
    sampling, notes = [], []
    for s in ss:
        sr = s.sampling
        sampling.append({"input": s.name, "tau0_s": sr.tau0_s, "samples_in": sr.n, "samples_used": s.n,
                         "gaps": len(sr.gaps), "repeats_dropped": s.dropped, "filled": s.filled,
                         "segments": len(s.segments), "jitter_rel": sr.jitter_rel, "policy": gaps})
        if not sr.uniform:
            notes.append(sr.describe(s.name) + f" — handled by --gaps {gaps}: {len(s.segments)} "
                         f"segment(s), {s.filled} sample(s) filled, {s.dropped} repeat(s) dropped")
        if sr.jitter_rel > 0.05:
            notes.append(f"{s.name}: sample spacing jitters by {100 * sr.jitter_rel:.1f} % of τ0: the ADEV "
                         f"assumes uniform sampling")
    return sampling, notes


def _analysis(label: str, idx, spools, parts: dict, m: np.ndarray, cap: float, a, checks) -> Analysis:
    """ADEV and noise fit of the sessions ``idx`` pooled, τ capped for their longest segment."""
    tau0 = spools[0].tau0_s
    ss = [spools[i] for i in idx]
    seg_longest = max(z - a_ for s in ss for a_, z in s.segments)
    cap_s = cap if a.tau_max else min(cap, np.floor(a.max_frac * seg_longest) * tau0)
    keep = m * tau0 <= cap_s + 1e-9
    chans = {}
    for c in CHANNELS:
        pp = [(sm[keep], cn[keep], L) for i in idx for (sm, cn, L) in parts[c][i]]
        r = combine_sums(m[keep], tau0, pp, cap_s)
        if len(r.tau_s) < 3:
            raise InputError(f"{label}: record too short for an Allan analysis: {len(r.tau_s)} τ below "
                             f"the cap {cap_s:g} s (need ≥ 3)")
        f = fit_noise(r)
        if len(f.alpha) == len(r.tau_s):  # intervals for the noise type the fit found
            r = r.with_alpha(f.alpha)
        chans[c] = ChannelResult(c, r, f)
    sampling, notes = _sampling_notes(ss, a.gaps)
    for i in idx:
        if checks[i].shocks:
            notes.append(f"{spools[i].name}: {_shock_text(checks[i].shocks, tau0)} — cut out by --gaps {a.gaps}")
    for c in CHANNELS:
        f = chans[c].fit
        if f.note:
            notes.append(f"{label}: channel {c}: {f.note}; its profile values are 0")
        elif f.chi2_red > CHI2_WARN:
            notes.append(f"{label}: channel {c}: poor fit, reduced χ² = {f.chi2_red:.3g} (> {CHI2_WARN:g}): the "
                         f"IEEE-952 terms do not describe its Allan curve; check allan.png before using its values")
    n = sum(z - a_ for s in ss for a_, z in s.segments)
    # each session is one turn-on: the largest mean of any of them bounds the turn-on bias
    g_on, a_on = zip(*(turn_on_bias(checks[i].mean) for i in idx))
    turn_on = {"gyro_bias_turn_on_deg_h": np.max(g_on, axis=0).tolist(),
               "accel_bias_turn_on_mg": np.max(a_on, axis=0).tolist()}
    return Analysis(label, [s.name for s in ss], tau0, n, n * tau0, cap_s, chans, sampling, notes, turn_on)


def _write(stage: Path, out: Path, combined: Analysis, sessions: list, a, base, ref) -> int:
    """The output files (into ``stage``, renamed into ``out`` by the caller), the warnings, the
    summary lines; status 1 when imu.yaml was refused."""
    name = a.name or (Path(a.inputs[0]).stem + "-allan")
    rule = f"tau <= {a.tau_max:g} s (--tau-max)" if a.tau_max else f"tau <= {a.max_frac:g} * T of the longest uniform segment"
    write_json(stage / "allan.json", combined, sessions, rule)
    (stage / "noise.toml").write_text(noise_profile_toml(combined, name, base))
    refusal = None if a.no_kalibr else kalibr_refusal(combined)
    kalibr = not a.no_kalibr and refusal is None
    if kalibr:  # one not written is removed from DIR with the staging: never a stale one beside new results
        (stage / "imu.yaml").write_text(kalibr_yaml(combined, a.topic))
    (stage / "report.md").write_text(report_md(combined, sessions, ref))
    if not a.no_plot:
        plot_png(stage / "allan.png", combined)
    for note in combined.notes:
        logger().warning(note)
    g = combined.channels
    print(f"ins-allan: {combined.n_samples} samples, {combined.duration_s / 3600:.3g} h, τ ≤ {combined.tau_cap_s:g} s; "
          f"wrote {out}/allan.json, noise.toml" + (", imu.yaml" if kalibr else "") + ", report.md"
          + ("" if a.no_plot else ", allan.png"))
    for c in CHANNELS:
        f = g[c].fit
        print(f"  {c}: N = {f.value[1]:.4g}, B = {f.value[2]:.4g}" +
              (f", K = {f.value[3]:.3g}" if f.identifiable[3] else ", K n.i.") + f"  (SI, {g[c].unit})")
    if refusal:
        logger().error(f"imu.yaml not written: {refusal}")
        return 1
    return 0


def _main(argv=None):
    a = _args(argv)
    paths = [Path(x) for x in a.inputs]
    for x in paths:
        if not x.is_file():
            raise InputError(f"{x}: no such file")
    if not (0 < a.max_frac <= 0.5):
        raise InputError(f"--max-frac {a.max_frac}: must be in (0, 0.5]")
    base = resolve_profile(a.imu_profile, "imu") if a.imu_profile else None
    try:
        ref = resolve_profile(a.reference or a.imu_profile or "adis16354", "imu")
    except ProfileError:
        if a.reference:
            raise
        ref = None
    out = out_dir(a.out)
    preload(plot=not a.no_plot)
    work = tempfile.mkdtemp(prefix=".ins-allan-", dir=out)
    try:
        spools = _spool_all(paths, work, a)
        checks = _check_records(spools, a)
        tau0 = spools[0].tau0_s
        longest = max(z - a_ for s in spools for a_, z in s.segments)
        where = spools[0].name if len(spools) == 1 else "inputs"
        m = tau_grid(longest, tau0, a.per_decade, a.max_frac, a.tau_max, name=where)
        cap = float(m.max() * tau0)
        parts = _session_sums(spools, m)
        sessions = [_analysis(Path(s.name).name, [i], spools, parts, m, cap, a, checks) for i, s in enumerate(spools)]
        combined = sessions[0] if len(spools) == 1 else _analysis(
            f"{len(spools)} sessions pooled", list(range(len(spools))), spools, parts, m, cap, a, checks)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    with staged_dir(out, OUTPUTS) as stage:
        return _write(stage, out, combined, sessions, a, base, ref)


def argparse_hidden():
    import argparse

    return argparse.SUPPRESS


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
