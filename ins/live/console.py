"""What a live session tells its user between status lines: the log being made, the filter's
own verdicts (GNSS gated, re-anchored, lost), ports lost and back, the alignment's stages."""
from __future__ import annotations

import sys

from ins.types import Event

#: event kinds worth a console line as they happen (the rest are in the log's /events)
SHOWN = {
    "aligned": "levelled",
    "heading": "heading",
    "nis_gate": "GNSS gated",
    "zupt_reanchor": "re-anchored at rest",
    "fix_lost": "GNSS lost",
    "fix_regained": "GNSS back",
    "fix_rejected": "fix not fused",
    "port_lost": "port lost",
    "reconnect": "port back",
    "devices_gone": "devices gone",
    "time_unlocked": "time base",
    "imu_gap": "IMU gap",
    "installation": "installation",
}


class Console:
    """``stream``: where lines go (stdout when None); ``events``: print the :data:`SHOWN` events."""

    def __init__(self, stream=None, events: bool = True) -> None:
        self.stream = stream
        self.events = events
        self.stage = ""  # the alignment's stage after levelling, for the status line


    def say(self, text: str) -> None:
        print(f"ins-run: {text}", file=self.stream or sys.stdout, flush=True)

    def event(self, ev: Event) -> None:
        if ev.kind == "aligned":
            self.stage = "levelled; heading from the GNSS course once moving"
        elif ev.kind == "heading":
            self.stage = ""
        label = SHOWN.get(ev.kind)
        if label is None or not self.events:
            return
        if ev.kind == "fix_rejected" and "hold_s" not in ev.text:
            return  # invalid fixes are the receiver's, already in the status line; late ones are ours
        self.say(f"{label}: {ev.text}")
