"""What a live session reports: the status line, the run's summary (``--stats`` JSON) and the
``live_summary`` metadata of its log. Functions of a :class:`ins.live.session.LiveSession`."""
from __future__ import annotations

import math

import numpy as np

from ins.live.config import LiveStats
from ins.nav.navigator import installation_of
from ins.states import ATT, POS
from ins.types import FIX_3D


def status_line(sess, now: float) -> str:
    """The 1 Hz status line at host time ``now``."""
    el = now - sess.t_start
    fx = sess.last_fix
    if fx is None or now - sess.last_fix_host > 3.0:
        fix_s = "fix none"
    else:
        fix_s = f"fix {'3D' if fx.fix_type >= FIX_3D and fx.valid else 'no'} sv {fx.num_sv:2d} hAcc {fx.h_acc_m:.1f} m"
    # the real-time state (the predictor at the newest sample), else the delayed filter's; σ of
    # the horizontal position and of the tilt about D (the heading, for a level vehicle)
    s = sess.rt.newest_state()
    if s is None and sess.nav is not None:
        s = sess.nav.state
    if s is not None:
        v = np.asarray(s.v_ned_mps)
        sig = s.sigma
        nav_s = (f"{float(np.hypot(v[0], v[1])):5.2f} m/s hdg {math.degrees(s.rpy_rad[2]) % 360:5.1f}° "
                 f"σpos {float(np.linalg.norm(sig[POS][0:2])):.2f} m σhdg {math.degrees(sig[ATT][2]):.2f}°")
    else:
        nav_s = _phase(sess)
    dec = sess.imu_reader.decoder.stats
    ports = "".join(_port(p, now) for p in (sess.imu_state, sess.gps_state))
    tb = sess.tb.status()
    tb_s = f"tb ±{tb.sigma_s * 1e3:.2f} ms" if tb.gps_locked and math.isfinite(tb.sigma_s) else "tb unlocked"
    return (f"[{el:6.1f} s] {fix_s} | {nav_s} | imu {sess.stats.imu_samples} lost {imu_lost(sess)} "
            f"(crc {dec.crc_errors}) flagged {sess.stats.imu_flagged} | {tb_s}{ports}")


def imu_lost(sess) -> int:
    """Samples lost: the sequence's gaps within each bridge session, and across each unplug the
    frames in flight (estimated), those the replugged bridge sent before the host read its port,
    and those dropped while it was reconfigured (ins/live/imu_loss.py): a sequence that restarts
    at a replug is a gap, not a reset."""
    return int(sum(imu_lost_causes(sess).values()))


def imu_lost_causes(sess) -> dict:
    """``imu_lost`` per cause, under the summary's keys (``imu_lost_*``)."""
    loss = getattr(sess.imu_reader, "loss", None)
    return {"imu_lost_sequence_gaps": int(sess.imu_reader.decoder.stats.samples_lost),
            **(loss.as_dict() if loss is not None else {})}


#: the end-of-run words for each cause of ``imu_lost_causes``
LOST_WORDS = {"imu_lost_sequence_gaps": "sequence gaps",
              "imu_lost_unplug_in_flight_estimated": "in flight at unplugs (estimated)",
              "imu_lost_replug_unread": "sent before the replugged port was read",
              "imu_lost_replug_discarded": "dropped while reconfiguring"}


def lost_text(summary: dict) -> str:
    """'3 lost: 1 sequence gaps, 2 dropped while reconfiguring' (causes with a count only)."""
    parts = [f"{summary[k]} {w}" for k, w in LOST_WORDS.items() if summary.get(k)]
    return f"{summary['imu_lost']} lost" + (": " + ", ".join(parts) if parts else "")


def _phase(sess) -> str:
    """The navigator's phase, with the alignment's stage once it has levelled."""
    phase = str(getattr(sess.nav, "phase", "aligning"))
    stage = getattr(getattr(sess, "console", None), "stage", "")
    return f"{phase} ({stage})" if stage and phase == "aligning" else phase


def _port(p, now: float) -> str:
    """'' for a port delivering; else how long it has been gone (or that it was never there)."""
    if p.connected:
        return ""
    if math.isfinite(p.lost_host_s):
        return f" {p.name} DOWN {now - p.lost_host_s:.0f} s"
    return f" {p.name} DOWN"


def log_summary(sess) -> dict:
    """The ``live_summary`` metadata record: counts, decoder and framer counters, time base."""
    dec = sess.imu_reader.decoder.stats.as_dict()
    ubx = sess.gps_reader.framer.stats.as_dict()
    st = sess.tb.status()
    return {
        "imu_samples": sess.stats.imu_samples, "imu_flagged": sess.stats.imu_flagged, "imu_lost": imu_lost(sess),
        **imu_lost_causes(sess),
        "fixes": sess.stats.fixes, "fixes_usable": sess.stats.fixes_usable,
        "imu_reconnects": sess.imu_state.reconnects, "gps_reconnects": sess.gps_state.reconnects,
        "imu_decoder": str(dec), "ubx_framer": str(ubx),
        "timebase_sigma_s": st.sigma_s, "timebase_imu_drift_ppm": st.imu_drift_ppm,
        "timebase_host_minus_gps_s": st.gnss_offset_s, "gnss_firmware": sess.gps_reader.firmware}


def run_summary(sess) -> dict:
    """A session's figures (counts, latency percentiles): ``ins-run --stats`` JSON, benchmarks."""
    dec = sess.imu_reader.decoder.stats
    st, tb = sess.stats, sess.tb.status()
    return {
        "imu_samples": sess.stats.imu_samples, "imu_lost": imu_lost(sess), **imu_lost_causes(sess),
        "imu_crc_errors": dec.crc_errors,
        "imu_flagged": sess.stats.imu_flagged, "fixes": sess.stats.fixes, "fixes_usable": sess.stats.fixes_usable,
        "imu_reconnects": sess.imu_state.reconnects, "gps_reconnects": sess.gps_state.reconnects,
        "ubx_checksum_errors": sess.gps_reader.framer.stats.checksum_errors,
        **latency_summary(sess.stats),
        "predictor_reseeds": sess.rt.pred.reseeds, "predictor_advanced_samples": sess.rt.pred.advanced,
        "rt_from_recheck_reads": sess.stats.rt_from_recheck,
        "log_thread_busy_s": sess.log_thread.busy_s,
        "reads_per_filter_run": float(np.mean(st.process_batches)) if st.process_batches else math.nan,
        "samples_per_batch": float(st.imu_samples / max(len(st.proc_s), 1)),
        "timebase_sigma_ms": tb.sigma_s * 1e3, "timebase_imu_drift_ppm": tb.imu_drift_ppm,
        **_percentiles("timebase_sigma", [x for x in st.timebase_sigma_s if math.isfinite(x)]),
        "phase": getattr(sess.nav, "phase", ""),
        # the augmented filter's installation estimate (--estimate), None otherwise
        "installation": _installation(sess.nav),
    }


def _installation(nav) -> dict | None:
    est = installation_of(nav) if hasattr(nav, "filter") else None
    return est.as_dict() if est is not None else None


def latency_summary(stats: LiveStats) -> dict:
    """The latency and filter-run percentiles of a run's :class:`LiveStats` (ms)."""
    lat = np.asarray(stats.latency_s, dtype=float)
    proc = np.asarray(stats.proc_s, dtype=float)
    return {
        "latency_p50_ms": float(np.percentile(lat, 50) * 1e3) if len(lat) else math.nan,
        "latency_p99_ms": float(np.percentile(lat, 99) * 1e3) if len(lat) else math.nan,
        "latency_max_ms": float(lat.max() * 1e3) if len(lat) else math.nan,
        "latency_batches": int(len(lat)),
        "proc_p50_ms": float(np.percentile(proc, 50) * 1e3) if len(proc) else math.nan,
        "proc_p99_ms": float(np.percentile(proc, 99) * 1e3) if len(proc) else math.nan,
        "proc_batches": int(len(proc)),
        **_percentiles("state_latency", stats.state_latency_s),
        **_percentiles("rt_latency", stats.latency_rt_s),
        **_percentiles("queue_wait", stats.queue_wait_s),
        **{k: v for name, x in stats.part_s.items() for k, v in _percentiles(f"part_{name}", x).items()},
    }


def _percentiles(name: str, x) -> dict:
    """{name_p50_ms, name_p99_ms, name_max_ms, name_n} of a list of seconds."""
    a = np.asarray(x, dtype=float)
    if not len(a):
        return {f"{name}_p50_ms": math.nan, f"{name}_p99_ms": math.nan, f"{name}_max_ms": math.nan, f"{name}_n": 0}
    return {f"{name}_p50_ms": float(np.percentile(a, 50) * 1e3), f"{name}_p99_ms": float(np.percentile(a, 99) * 1e3),
            f"{name}_max_ms": float(a.max() * 1e3), f"{name}_n": int(len(a))}
