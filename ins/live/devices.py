"""When the live log is made and when a run with both devices gone ends."""
from __future__ import annotations

import math

from ins.types import Event


class DeviceWatch:
    """The log is made once both devices have answered (or one has for ``one_device_s``); the run
    ends cleanly once both have been gone for ``stop_when_gone_s``."""

    def __init__(self, session) -> None:
        self.s = session
        self.first_answer_host = math.nan

    def answered(self, st) -> None:
        """A device's first bytes."""
        s = self.s
        st.answered = True
        if not math.isfinite(self.first_answer_host):
            self.first_answer_host = s.clock.now()
        if s.imu_state.answered and s.gps_state.answered:
            self.open_log("both devices answered")

    def open_log(self, why: str) -> None:
        s = self.s
        if getattr(s.writer, "opened", True):
            return
        s.writer.open()
        s.console.say(f"{why}: recording to {s.cfg.record_path}")

    def check(self, now: float) -> None:
        """One device only for a while: the log is made anyway. Both gone for
        ``stop_when_gone_s``: the run ends (cleanly, the log finished)."""
        s, cfg = self.s, self.s.cfg
        if math.isfinite(self.first_answer_host) and now - self.first_answer_host >= cfg.one_device_s:
            mute = [p.name for p in (s.imu_state, s.gps_state) if not p.answered]
            self.open_log(f"no answer from the {' and '.join(mute)} device after {cfg.one_device_s:g} s")
        gone = [now - p.lost_host_s for p in (s.imu_state, s.gps_state)]
        lim = cfg.stop_when_gone_s
        if lim > 0 and all(math.isfinite(g) and g >= lim for g in gone) and not s.stopping.is_set():
            s._event(Event(s.host_to_gps(now), "devices_gone", f"both devices gone for {min(gone):.1f} s: "
                           "ending the run", "warning"))
            s.stopping.set()
