"""IMU samples lost across bridge unplugs, per cause, from what the host itself sees.

Within one bridge session the decoder counts sequence gaps (``AdisStats.samples_lost``). Across
an unplug the sequence restarts with the bridge's power, which is no reset: the bridge sent
frames that never reached the log, and this book counts them (docs/live.md, "Lost samples"):

- ``unplug_in_flight`` (an estimate): frames sent after the last one read and before the cable
  went, lost with the adapter's and the driver's buffers. Nothing says how many; the host time
  from the last frame read to the port vanishing, at the configured rate, does. A frame sampled
  within the host's detection delay of the unplug may or may not have been sent: ±1 per unplug.
- ``replug_unread``: frames the replugged bridge sent before the host read its port (pyserial
  flushes the input at open). The bridge's sequence starts at 0 at power-up and counts every
  sample, so the first sequence number read after the replug is exactly their count.
- ``replug_discarded``: frames read after the replug while the bridge was reconfigured, dropped
  (they predate START and its rate and range).

A bridge that was not power-cycled (its clock runs on, by the decoder's own test) keeps its
sequence: everything from the last frame read to the first read after the replug is then the
sequence gap, exact, and counted as ``replug_unread`` (no estimate in flight).
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from drivers import adis16354 as adis

#: how far the bridge clock may disagree with the host's across a reconnect and still be the same
#: clock running on: the decoder's threshold (drivers/adis16354.py ``_data_frame``)
SAME_CLOCK_TOL_S = 0.25


@dataclass
class ImuLoss:
    """The counts per cause, and what the host knows of the frames at the last unplug."""

    unplug_in_flight: int = 0  # estimated
    replug_unread: int = 0
    replug_discarded: int = 0
    last_seq: int = -1  # last frame read: sequence, raw bridge clock (µs), host time (s)
    last_clock_us: int = -1
    last_host_s: float = math.nan
    in_flight_guess: int = 0  # made when the port vanished; kept once the replug shows a power cycle
    awaiting: bool = False  # replugged, until the first frame read from the new bridge session

    @property
    def total(self) -> int:
        return self.unplug_in_flight + self.replug_unread + self.replug_discarded

    def as_dict(self) -> dict:
        """The per-cause counts under their summary keys."""
        return {"imu_lost_unplug_in_flight_estimated": self.unplug_in_flight,
                "imu_lost_replug_unread": self.replug_unread, "imu_lost_replug_discarded": self.replug_discarded}


def _clock_us(frame: adis.AdisFrame) -> int:
    """The raw (wrapping) bridge clock of a data frame (protocol: u32 at byte 6)."""
    return struct.unpack_from("<I", frame.raw, 6)[0]


def frames_read(book: ImuLoss, frames: list, host_s: float) -> None:
    """Frames of the streaming session read at host time ``host_s`` (in order)."""
    if not frames:
        return
    if book.awaiting:
        _settle(book, frames[0], host_s, discarded=0)
    f = frames[-1]
    book.last_seq, book.last_clock_us, book.last_host_s = f.seq, _clock_us(f), host_s


def port_lost(book: ImuLoss, host_s: float, rate_hz: float) -> None:
    """The port vanished at ``host_s``: the frames sampled since the last one read, at the
    nominal ``rate_hz``, were in flight (floor: a sample is sent a period after the one before)."""
    if math.isfinite(book.last_host_s) and rate_hz > 0:
        book.in_flight_guess = max(0, math.floor((host_s - book.last_host_s) * rate_hz))
    book.awaiting = book.last_seq >= 0


def reconfigured(book: ImuLoss, pending: list) -> None:
    """After a replug: ``pending``, the frames read while configuring (dropped; each with its host
    read time). With none, the first frame after START settles the count."""
    if book.awaiting and pending:
        _settle(book, pending[0], pending[0].host_time_s, discarded=len(pending))


def _settle(book: ImuLoss, first, host_s: float, discarded: int) -> None:
    """The first frame read from the replugged bridge: the count of what was lost across."""
    d_clock_s = ((_clock_us(first) - book.last_clock_us) % adis.CLOCK_WRAP_US) * 1e-6
    d_host_s = host_s - book.last_host_s
    same_clock = math.isfinite(d_host_s) and abs(d_clock_s - d_host_s) <= max(SAME_CLOCK_TOL_S, 0.01 * d_host_s)
    if same_clock:
        # the same bridge session running on: the sequence gap is exact, in flight included
        book.replug_unread += (first.seq - book.last_seq - 1) % adis.SEQ_WRAP
    else:
        book.unplug_in_flight += book.in_flight_guess
        book.replug_unread += first.seq
    book.replug_discarded += discarded
    book.in_flight_guess = 0
    book.awaiting = False
