"""Outputs of a noise characterization: allan.json, the noise-profile TOML the filter reads,
a Kalibr imu.yaml, allan.png and report.md.

Everything inside is SI (rad/s, m/s², rad/√s, …); the TOML and the report convert at the edge to
the units navigation engineers quote (°/√h, °/h, °/h/√h, m/s/√h, mg, m/s/h/√h).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ins.allan import CHANNELS, AllanResult
from ins.config import NOISE_KEYS, Profile, dumps_toml, loads_profile
from ins.earth import G0_MPS2
from ins.noisefit import FLICKER_FLOOR, TERMS, NoiseFit

D2R = math.pi / 180.0
GYRO = CHANNELS[:3]
ACCEL = CHANNELS[3:]

# Edge units (factor: SI value / factor = edge value), the ones the profile keys name.
U_ARW = D2R / 60.0  # °/√h
U_BI_G = D2R / 3600.0  # °/h
U_RRW_G = D2R / 3600.0 / 60.0  # °/h/√h
U_VRW = 1.0 / 60.0  # m/s/√h
U_BI_A = 1e-3 * G0_MPS2  # mg
U_RRW_A = 1.0 / 3600.0 / 60.0  # m/s/h/√h


@dataclass
class ChannelResult:
    name: str  # gx … az
    res: AllanResult
    fit: NoiseFit

    @property
    def is_gyro(self) -> bool:
        return self.name in GYRO

    @property
    def unit(self) -> str:
        return "rad/s" if self.is_gyro else "m/s^2"


@dataclass
class Analysis:
    """The result for one session, or pooled over sessions."""

    label: str
    inputs: list[str]
    tau0_s: float
    n_samples: int
    duration_s: float
    tau_cap_s: float
    channels: dict[str, ChannelResult]
    sampling: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    #: turn-on bias estimate from the record's mean: profile keys → per-axis values (edge units)
    turn_on: dict[str, list[float]] = field(default_factory=dict)


# --- choosing the numbers the filter gets ---------------------------------------------------------
def filter_value(ch: ChannelResult, term: str) -> tuple[float, str]:
    """(SI value, where it came from) for the profile: the fit when identifiable, else the
    read-off for N and B (an upper bound for B), else 0 for an unidentifiable K, Q, R."""
    v = ch.fit.coef(term)
    if v is not None:
        return v, "fit"
    ro = ch.fit.readoffs.get(term)
    if term in ("white", "bias_instability") and ro is not None and ro.value is not None:
        return ro.value, "read-off"
    return 0.0, "not identifiable"


#: The profile's quantization keys hold the quantizer step q (what ins.sim.imu_errors applies);
#: the IEEE-952 coefficient the fit returns is Q = q/√12.
Q_TO_STEP = math.sqrt(12.0)


def _axes(an: Analysis, names, term: str, unit: float) -> list[float]:
    k = Q_TO_STEP if term == "quantization" else 1.0
    return [float(f"{k * filter_value(an.channels[c], term)[0] / unit:.6g}") for c in names]


def noise_section(an: Analysis) -> dict:
    """The ``[noise]`` table (keys of :data:`ins.config.NOISE_KEYS`), edge units, per axis."""
    ch = an.channels
    srcs = {}
    for c in CHANNELS:
        for t in ("white", "bias_instability", "rate_random_walk"):
            srcs.setdefault(t, set()).add(filter_value(ch[c], t)[1])
    g_tc = [float(f"{ch[c].fit.corr_time_s:.6g}") for c in GYRO]
    a_tc = [float(f"{ch[c].fit.corr_time_s:.6g}") for c in ACCEL]
    method = ("ins-allan: overlapping ADEV (NIST SP 1065), IEEE-952 weighted NNLS fit of Q,N,B,K,R; "
              f"N from {'/'.join(sorted(srcs['white']))}, B from {'/'.join(sorted(srcs['bias_instability']))}, "
              f"K from {'/'.join(sorted(srcs['rate_random_walk']))} (0 = not identifiable); "
              "bias correlation time = τ at the Allan minimum (of the fitted model when K or R is identified, "
              "else of the data) / 1.89 (first-order Gauss–Markov peak)")
    sec = {
        "source": f"ins-allan on {', '.join(an.inputs)} ({an.duration_s / 3600:.3g} h, τ0 = {an.tau0_s:g} s, "
                  f"τ ≤ {an.tau_cap_s:g} s)",
        "method": method,
        "created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "sessions": list(an.inputs),
        "gyro_arw_deg_sqrt_h": _axes(an, GYRO, "white", U_ARW),
        "gyro_bias_instability_deg_h": _axes(an, GYRO, "bias_instability", U_BI_G),
        "gyro_bias_corr_time_s": g_tc,
        "gyro_rrw_deg_h_sqrt_h": _axes(an, GYRO, "rate_random_walk", U_RRW_G),
        "gyro_quantization_deg": _axes(an, GYRO, "quantization", D2R),
        "accel_vrw_mps_sqrt_h": _axes(an, ACCEL, "white", U_VRW),
        "accel_bias_instability_mg": _axes(an, ACCEL, "bias_instability", U_BI_A),
        "accel_bias_corr_time_s": a_tc,
        "accel_rrw_mps_h_sqrt_h": _axes(an, ACCEL, "rate_random_walk", U_RRW_A),
        "accel_quantization_mps": _axes(an, ACCEL, "quantization", 1.0),
    }
    assert set(sec) <= set(NOISE_KEYS), set(sec) - set(NOISE_KEYS)
    return sec


def turn_on_section(an: Analysis, base_noise: dict) -> dict:
    """The turn-on bias keys: the record's mean (:func:`ins.static_checks.turn_on_bias`), or the
    base profile's value where that is larger. The prior σ of the filter must cover the bias this
    unit showed, and the base's datasheet spread covers the turn-ons the record did not see."""
    out = {}
    for k, v in an.turn_on.items():
        b = base_noise.get(k)
        if b is not None:
            v = np.maximum(v, np.broadcast_to(np.asarray(b, dtype=float), (3,))).tolist()
        out[k] = [float(f"{x:.6g}") for x in v]
    if not out:  # no record statistics (a library caller): keep the base's
        out = {k: base_noise[k] for k in ("gyro_bias_turn_on_deg_h", "accel_bias_turn_on_mg") if k in base_noise}
    return out


def noise_profile_toml(an: Analysis, name: str, base: Profile | None = None) -> str:
    """An IMU profile whose ``[noise]`` is this analysis: ``base`` (if given) with its noise
    replaced, else a profile with only the noise. Validated before it is returned."""
    data: dict = {}
    if base is not None:
        data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.data.items()}
    data["kind"] = "imu"
    data["name"] = name
    data.setdefault("model", base.get("model", "") if base is not None else "")
    data["source"] = f"noise measured by ins-allan ({', '.join(an.inputs)})"
    noise = dict(data.get("noise", {})) if base is not None else {}
    keep = {k: noise[k] for k in ("gyro_scale_factor_ppm", "accel_scale_factor_ppm") if k in noise}
    data["noise"] = {**noise_section(an), **turn_on_section(an, noise), **keep}
    # put [noise] last so the generated table is easy to find
    data = {k: v for k, v in data.items() if k != "noise"} | {"noise": data["noise"]}
    header = ("# Generated by ins-allan. [noise] feeds the filter's process noise as is (ins.config.noise_model).\n"
              "# Units by key suffix: °/√h, °/h, °/h/√h, m/s/√h, mg, m/s/h/√h, s. A value of 0 for rrw or\n"
              "# quantization means the record could not identify the term (see allan.json for bounds).\n"
              "# quantization keys are the quantizer step q = sqrt(12)·Q (IEEE-952 Q is in allan.json).\n"
              "# Turn-on bias: the record's mean per axis (gyro |mean|, with the Earth-rate component; accel the\n"
              "# excess of |mean f| over g0 along gravity), or the base profile's where larger.\n")
    text = header + dumps_toml(data)
    loads_profile(text, f"{name}.toml", "imu")  # never write a profile the filter would refuse
    return text


#: Shortest record whose random walks imu.yaml states: below 30 min the τ range (T/10 = 3 min)
#: ends before a MEMS bias-instability floor, so any random walk would be an extrapolation.
KALIBR_MIN_RECORD_S = 1800.0


def kalibr_refusal(an: Analysis) -> str | None:
    """Why imu.yaml must not be written for ``an``, or None. Its random walks need, on every
    axis, a fitted rate random walk K or a resolved bias-instability floor B (whose Gauss–Markov
    equivalent :func:`kalibr_yaml` writes), and a record of at least 30 min."""
    if an.duration_s < KALIBR_MIN_RECORD_S - 0.5 * an.tau0_s:
        return (f"the record lasts {an.duration_s:.4g} s, shorter than the {KALIBR_MIN_RECORD_S / 60:g} min "
                f"needed to identify the random walks (τ reaches {an.tau_cap_s:g} s); record longer, or "
                f"pass --no-kalibr")
    bad = [c for c in CHANNELS
           if an.channels[c].fit.coef("rate_random_walk") is None and an.channels[c].fit.coef("bias_instability") is None]
    if bad:
        return (f"the random walk of {', '.join(bad)} is not identified: neither a rate random walk nor a "
                f"bias-instability floor is resolved for τ ≤ {an.tau_cap_s:g} s; record longer, or pass --no-kalibr")
    return None


def kalibr_yaml(an: Analysis, topic: str = "/imu") -> str:
    """Kalibr / OpenVINS imu.yaml: continuous-time densities, one value per sensor (the worst
    axis). A rate random walk the record cannot identify is replaced by the driving noise of the
    Gauss–Markov bias the fit implies, B·√(2/τ_c) (its short-time random-walk equivalent)."""
    def worst(names, term):
        return max(filter_value(an.channels[c], term)[0] for c in names)

    def rw(names):
        vals, how = [], set()
        for c in names:
            ch = an.channels[c]
            k = ch.fit.coef("rate_random_walk")
            if k is not None:
                vals.append(k)
                how.add("fitted K")
            else:
                b = filter_value(ch, "bias_instability")[0]
                vals.append(b * math.sqrt(2.0 / max(ch.fit.corr_time_s, 1e-9)))
                how.add("B·sqrt(2/tau_c) (K not identifiable)")
        return max(vals), "; ".join(sorted(how))

    g_rw, g_how = rw(GYRO)
    a_rw, a_how = rw(ACCEL)
    rate = 1.0 / an.tau0_s
    return (
        f"# Kalibr IMU noise model from ins-allan ({', '.join(an.inputs)}); worst axis of each sensor.\n"
        f"# Continuous-time values: multiply densities by sqrt(rate) for a discrete sample sigma.\n"
        f"rostopic: {topic}\n"
        f"update_rate: {rate:.6g}  # Hz\n"
        f"accelerometer_noise_density: {worst(ACCEL, 'white'):.6e}  # m/s^2/sqrt(Hz)  (VRW N)\n"
        f"accelerometer_random_walk: {a_rw:.6e}  # m/s^3/sqrt(Hz)  ({a_how})\n"
        f"gyroscope_noise_density: {worst(GYRO, 'white'):.6e}  # rad/s/sqrt(Hz)  (ARW N)\n"
        f"gyroscope_random_walk: {g_rw:.6e}  # rad/s^2/sqrt(Hz)  ({g_how})\n"
    )


# --- allan.json ---------------------------------------------------------------------------------
def _finite(v):
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def channel_json(ch: ChannelResult) -> dict:
    r, f = ch.res, ch.fit
    fit = f.as_dict()
    fit = {k: (_finite(v) if isinstance(v, (float, int)) and not isinstance(v, bool) else v) for k, v in fit.items()}
    for k in ("sigma", "estimate", "upper_bound"):
        fit[k] = {t: _finite(v) for t, v in fit[k].items()}
    fit["units"] = ({"white": "rad/s/sqrt(Hz)", "bias_instability": "rad/s", "rate_random_walk": "rad/s/sqrt(s)",
                     "quantization": "rad", "rate_ramp": "rad/s^2"} if ch.is_gyro else
                    {"white": "m/s^2/sqrt(Hz)", "bias_instability": "m/s^2", "rate_random_walk": "m/s^2/sqrt(s)",
                     "quantization": "m/s", "rate_ramp": "m/s^3"})
    return {
        "unit": ch.unit,
        "tau_s": r.tau_s.tolist(),
        "adev": r.adev.tolist(),
        "adev_lo": r.adev_lo.tolist(),
        "adev_hi": r.adev_hi.tolist(),
        "n_terms": r.n_terms.tolist(),
        "edf": r.edf.tolist(),
        "noise_alpha": f.alpha.tolist() if len(f.alpha) == len(r.tau_s) else r.alpha.tolist(),
        "fit": fit,
    }


def analysis_json(an: Analysis) -> dict:
    d = {
        "label": an.label,
        "inputs": an.inputs,
        "tau0_s": an.tau0_s,
        "rate_hz": 1.0 / an.tau0_s,
        "n_samples": an.n_samples,
        "duration_s": an.duration_s,
        "tau_cap_s": an.tau_cap_s,
        "estimator": "overlapping Allan deviation (NIST SP 1065 eq. 11)",
        "confidence": "χ² interval at 68.3 % from SP 1065 Table 5 EDF, noise type per τ from the fitted model",
        "sampling": an.sampling,
        "notes": an.notes,
    }
    for c in CHANNELS:
        d[c] = channel_json(an.channels[c])
    return d


def write_json(path: str | Path, combined: Analysis, sessions: list[Analysis], tau_cap_rule: str) -> None:
    d = {"tool": "ins-allan", "tau_cap_rule": tau_cap_rule}
    d |= analysis_json(combined)
    d["sessions"] = [analysis_json(s) for s in sessions] if len(sessions) > 1 else []
    Path(path).write_text(json.dumps(d, indent=1, allow_nan=False))


# --- allan.png ----------------------------------------------------------------------------------
def preload(plot: bool = True):
    """Import what the intervals and the plot need (scipy.special, matplotlib's Agg stack: the
    bulk of the start-up imports) in a background thread, to overlap with reading the input,
    which spends its time in GIL-free file reads and compiled extraction."""
    import threading

    def work():
        try:
            import scipy.special  # noqa: F401
            if plot:
                import matplotlib.backends.backend_agg  # noqa: F401
                import matplotlib.figure  # noqa: F401
                import matplotlib.ticker  # noqa: F401
        except Exception:  # pragma: no cover - the real import reports a broken install itself
            pass

    th = threading.Thread(target=work, name="ins-allan-preload", daemon=True)
    th.start()
    return th


def plot_png(path: str | Path, an: Analysis) -> None:
    """Six log-log panels (gyro in °/h, accel in mg): ADEV with its CI band, the fitted model and
    its identified terms, the −½/+½ slope lines and the read-off points."""
    # Figure + Agg canvas directly: no pyplot (its import and backend machinery cost ~0.7 s)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import LogLocator, NullFormatter, NullLocator

    fig = Figure(figsize=(15, 9))
    FigureCanvasAgg(fig)
    axs = fig.subplots(2, 3, sharex=True)
    term_style = {"quantization": ":", "white": "--", "bias_instability": "-.", "rate_random_walk": (0, (5, 1, 1, 1)),
                  "rate_ramp": (0, (1, 2))}
    for ax, c in zip(axs.ravel(), CHANNELS):
        ch = an.channels[c]
        k = 1.0 / U_BI_G if ch.is_gyro else 1.0 / U_BI_A
        unit = "°/h" if ch.is_gyro else "mg"
        r, f = ch.res, ch.fit
        t = r.tau_s
        if not np.any(r.adev > 0):
            ax.set_title(f"{c}: {f.note or 'zero Allan deviation'}", fontsize=9)
            continue
        ax.fill_between(t, r.adev_lo * k, r.adev_hi * k, color="C0", alpha=0.25, lw=0, label="68 % CI")
        ax.loglog(t, r.adev * k, "o-", ms=3, color="C0", label="overlapping ADEV")
        tt = np.logspace(np.log10(t[0]), np.log10(t[-1]), 200)
        ax.loglog(tt, f.model_adev(tt) * k, color="k", lw=1.2, label="IEEE-952 fit")
        for j, term in enumerate(TERMS):
            if f.identifiable[j]:
                ax.loglog(tt, f.model_adev(tt, only=term) * k, ls=term_style[term], color="0.4", lw=0.9,
                          label=term.replace("_", " "))
        ro = f.readoffs
        w = ro["white"]
        if w.value is not None:
            ax.loglog(tt, w.value / np.sqrt(tt) * k, color="C2", lw=0.7, alpha=0.7)
            ax.plot([1.0], [w.value * k], "s", color="C2", label="N at 1 s (−½ line)")
        b = ro["bias_instability"]
        if b.value is not None:
            ax.plot([b.tau_s], [b.value * FLICKER_FLOOR * k], "v", color="C3", label="σ_min (B = σ_min/0.664)")
        kk = ro["rate_random_walk"]
        if kk.value is not None:
            ax.loglog(tt, kk.value * np.sqrt(tt / 3.0) * k, color="C4", lw=0.7, alpha=0.7)
            ax.plot([3.0], [kk.value * k], "^", color="C4", label="K at 3 s (+½ line)")
        ax.set_title(c)
        ax.set_ylabel(f"σ(τ), {unit}")
        # Minor log ticks are most of the drawing time (~100 per panel): τ gets decades only,
        # σ gridlines at 2 and 5 per decade, enough to read a value off the graph.
        ax.xaxis.set_minor_locator(NullLocator())
        ax.yaxis.set_minor_locator(LogLocator(subs=(2.0, 5.0)))
        ax.yaxis.set_minor_formatter(NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
    for ax in axs[1]:
        ax.set_xlabel("τ, s")
    axs[0, 0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"Allan deviation — {an.label} ({an.duration_s / 3600:.3g} h, τ ≤ {an.tau_cap_s:g} s)")
    # fixed margins: tight_layout costs seconds on six log-log panels
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.07, top=0.93, wspace=0.22, hspace=0.15)
    fig.savefig(path, dpi=100)


# --- report.md ----------------------------------------------------------------------------------
def _fmt(v, unit, digits=3):
    return "—" if v is None else f"{v / unit:.{digits}g}"


def _fit_cell(ch: ChannelResult, term: str, unit: float) -> str:
    f = ch.fit
    j = TERMS.index(term)
    if not f.identifiable[j]:
        return f"n.i. (< {f.upper[j] / unit:.3g})"
    s = f.sigma[j]
    return f"{f.value[j] / unit:.3g} ± {s / unit:.2g}" if math.isfinite(s) else f"{f.value[j] / unit:.3g}"


def _ro_cell(ch: ChannelResult, term: str, unit: float) -> str:
    ro = ch.fit.readoffs[term]
    if ro.value is None:
        return "n.i."
    return f"{ro.value / unit:.3g} [{ro.lo / unit:.3g}, {ro.hi / unit:.3g}]"


def ref_bias_stability(ref: Profile | None, section: str, sensor: str) -> np.ndarray | None:
    """(3,) SI bias stability a reference profile quotes in ``[section]`` for ``sensor``
    ("gyro" or "accel"), whatever unit its key carries (``gyro_bias_stability_dps``,
    ``accel_bias_stability_mg``, …), or None when it quotes none."""
    if ref is None:
        return None
    keys = sorted(k for k in (ref.get(section) or {}) if k.startswith(f"{sensor}_bias_stability_"))
    return ref.axis(f"{section}.{keys[0]}") if keys else None


def _sensor_rows(an: Analysis, names, refv, white_key: str, ref_bias, units) -> list[str]:
    """Table rows of one sensor triad (gyros or accelerometers) of :func:`report_md`.

    ``white_key``: profile key of the white-noise density (paper per axis, datasheet one value),
    already in edge units; ``ref_bias``: (paper, datasheet) bias stability, (3,) SI or None;
    ``units``: the edge units (factors) of white noise, bias instability and rate random walk.
    """
    u_white, u_bias, u_rrw = units
    pb, db = ref_bias
    rows = []
    for i, c in enumerate(names):
        ch = an.channels[c]
        rows.append(f"| {c} | {_fit_cell(ch, 'white', u_white)} | {_ro_cell(ch, 'white', u_white)} | "
                    f"{_fmt(refv('paper', white_key, i), 1)} | {_fmt(refv('datasheet', white_key), 1)} | "
                    f"{_fit_cell(ch, 'bias_instability', u_bias)} | {_ro_cell(ch, 'bias_instability', u_bias)} | "
                    f"{_fmt(None if pb is None else pb[i], u_bias)} | {_fmt(None if db is None else db[i], u_bias)} | "
                    f"{_fit_cell(ch, 'rate_random_walk', u_rrw)} | {_ro_cell(ch, 'rate_random_walk', u_rrw)} | "
                    f"{ch.fit.corr_time_s:.4g} |")
    return rows


def _reference_note(ref: Profile | None) -> str:
    """Where the paper and datasheet columns come from: the reference profile's own sources."""
    if ref is None:
        return "No reference profile: the paper and datasheet columns are empty (pass --imu-profile or --reference)."
    parts = [f"{sec.capitalize()}: {ref.get(sec + '.source')}." for sec in ("paper", "datasheet")
             if ref.get(sec + ".source")]
    missing = [sec for sec in ("paper", "datasheet") if not ref.get(sec)]
    if missing:
        parts.append(f"The profile `{ref.name}` has no [{'], ['.join(missing)}] section: those columns are empty.")
    parts.append("A datasheet or paper bias stability is usually the Allan minimum itself: compare it with "
                 "σ_min = 0.664·B (the read-off column), not with B.")
    return " ".join(parts)


def report_md(an: Analysis, sessions: list[Analysis], ref: Profile | None) -> str:
    """Measured values beside the paper's Table 1–2 and the datasheet, edge units."""
    L = [f"# Noise characterization: {an.label}", ""]
    L.append(f"Inputs: {', '.join(an.inputs)}. {an.n_samples} samples, {an.duration_s / 3600:.3g} h at "
             f"{1 / an.tau0_s:.6g} Hz; τ from {an.tau0_s:g} s to {an.tau_cap_s:g} s (the cap: T/10 of the "
             f"longest uniform segment unless --tau-max). Overlapping ADEV (NIST SP 1065); intervals are 68 % "
             f"χ² intervals from the equivalent degrees of freedom; fit = IEEE-952 weighted NNLS "
             f"(± 1σ, correlation-inflated); read-off = classic graph reading with the ADEV interval at its τ. "
             f"n.i. = not identifiable from this record (bound given).")
    if ref is not None:
        L.append("")
        L.append(f"Reference columns (paper, datasheet) from the IMU profile `{ref.name}` ({ref.path}).")
    L.append("")
    for note in an.notes:
        L.append(f"- {note}")
    if an.notes:
        L.append("")

    def refv(sec, key, i=None):
        if ref is None:
            return None
        v = ref.get(f"{sec}.{key}")
        if isinstance(v, list):
            return v[i] if i is not None and i < len(v) else None
        return v

    bias = {t: (ref_bias_stability(ref, "paper", t), ref_bias_stability(ref, "datasheet", t)) for t in ("gyro", "accel")}
    L += ["## Gyroscopes", "",
          "| axis | ARW fit °/√h | ARW read-off °/√h [68 %] | paper | datasheet | B fit °/h | B = σ_min/0.664 °/h [68 %] | "
          "paper σ_min °/h | datasheet bias stability °/h | K fit °/h/√h | K read-off | τ_c s |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    L += _sensor_rows(an, GYRO, refv, "gyro_arw_deg_sqrt_h", bias["gyro"], (U_ARW, U_BI_G, U_RRW_G))
    L += ["", "## Accelerometers", "",
          "| axis | VRW fit m/s/√h | VRW read-off m/s/√h [68 %] | paper | datasheet | B fit mg | B = σ_min/0.664 mg [68 %] | "
          "paper mg | datasheet bias stability mg | K fit m/s/h/√h | K read-off | τ_c s |",
          "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    L += _sensor_rows(an, ACCEL, refv, "accel_vrw_mps_sqrt_h", bias["accel"], (U_VRW, U_BI_A, U_RRW_A))
    L += ["", _reference_note(ref), ""]
    if len(sessions) > 1:
        L += ["## Per session", "", "| session | hours | ARW gx/gy/gz °/√h | B gx/gy/gz °/h | VRW ax/ay/az m/s/√h | B ax/ay/az mg |",
              "|---|---|---|---|---|---|"]
        for s in sessions:
            g = lambda names, t, u: " / ".join(_fmt(filter_value(s.channels[c], t)[0], u) for c in names)  # noqa: E731
            L.append(f"| {s.label} | {s.duration_s / 3600:.3g} | {g(GYRO, 'white', U_ARW)} | "
                     f"{g(GYRO, 'bias_instability', U_BI_G)} | {g(ACCEL, 'white', U_VRW)} | {g(ACCEL, 'bias_instability', U_BI_A)} |")
        L.append("")
    L += ["## Fit quality", "", "| channel | χ²_red | τ at minimum s | identifiable terms |", "|---|---|---|---|"]
    for c in CHANNELS:
        f = an.channels[c].fit
        ids = ", ".join(t for j, t in enumerate(TERMS) if f.identifiable[j]) or "none"
        L.append(f"| {c} | {f.chi2_red:.2f} | {f.tau_min_s:.4g} | {ids} |")
    L.append("")
    L.append("Correlation time τ_c of the Gauss–Markov bias model (noise.toml): τ at the Allan minimum / 1.89 "
             "(a first-order Gauss–Markov process has its ADEV peak at 1.89 τ_c, IEEE 952 C.6); the minimum of "
             "the fitted model when K or R is identified, else of the data.")
    edge = [c for c in CHANNELS if "lower bound" in an.channels[c].fit.corr_time_note]
    if edge:
        L.append(f"For {', '.join(edge)} the minimum is at the longest τ analysed: τ_c there is a lower bound.")
    return "\n".join(L) + "\n"
