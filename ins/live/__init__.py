"""The live session behind ``ins-run``: two serial readers, one time base, the recorder, the
pipeline with its output predictor, a status line, the viewer.

Modules: :mod:`~ins.live.session` (:class:`LiveSession`: queue, main loop, status, the end of a
run), :mod:`~ins.live.readers` (reader threads), :mod:`~ins.live.timemap` (clock and time base),
:mod:`~ins.live.realtime` (predictor, /nav/state_rt, viewer feed), :mod:`~ins.live.navworker`
(navigator thread), :mod:`~ins.live.logthread` (log thread), :mod:`~ins.live.report` (status
line, summaries), :mod:`~ins.live.config` (the session's dataclasses), :mod:`~ins.live.warmup`.

Threads and data flow::

    ImuReader  (thread) ─ port → AdisDecoder → ImuBatch (bridge clock + host receive time) ─┐
                          (then the raw frames → log)                                        │
    GnssReader (thread) ─ port → UbxFramer → UbxEpochAssembler → GnssFix (+ host time) ──────┤ queue
                                                                                              ▼
    main loop: TimeBase (bridge clock → GPS) → output predictor over the new samples
               (the real-time state, /nav/state_rt) → 1 Hz status line, viewer
                  │ batches, fixes (in order)
                  ▼
    navigator thread: every 50 ms (and at each fix) Navigator (the delayed filter, 0.5 s
               behind) → predictor re-check (re-seed after an update) → /nav/state, innovations
                  │
                  ▼
    log thread: /imu, /nav/state, /nav/state_rt, /nav/innovation written in order

Each reader owns its port: it reads whatever is waiting, stamps it with the host monotonic
clock, queues the decoded samples, then writes the raw frames to the log (the log is
thread-safe and crash-safe). A vanished port (USB unplug: read error) is closed and reopened
every ``retry_s`` until it returns; the gap is an event in the log and the navigator keeps
going on whatever still arrives (INS only while the receiver is away). The bridge loses power
with its USB cable, so after a reconnect its clock and sequence restart: the decoder and the
bridge-clock fit are reset.

Latency (docs/live.md has the figures): a read's samples have a real-time state when the main
loop has run the predictor over them; nothing slower runs on the main loop. The delayed filter
and the log encoding are in their own threads; the interpreter hands the main loop the GIL
within its switch interval (``sys.setswitchinterval``).

IMU samples are held (at most ``max_unlocked_s``) until the first fixes put the time base on GPS
time, so /imu and the filter only ever see GPS time. The mapped times are slewed (at most
500 ppm) rather than stepped when the fit moves by less than ``step_s``, because the pipeline
takes each sample's interval from consecutive stamps.
"""
from ins.live.config import LiveConfig, LiveStats, PortState  # noqa: F401
from ins.live.logthread import _LogThread  # noqa: F401
from ins.live.readers import GnssReader, ImuReader  # noqa: F401
from ins.live.report import _percentiles, latency_summary, run_summary, status_line  # noqa: F401
from ins.live.session import LiveSession, _coalesce  # noqa: F401
from ins.live.timemap import SLEW_MAX, STEP_S  # noqa: F401
from ins.live.warmup import warm_up_pipeline  # noqa: F401
