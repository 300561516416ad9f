"""Receive buffer and discarded byte runs shared by the incremental framers.

:class:`drivers.adis16354.AdisDecoder` (ADIS16354 bridge) and :class:`gnss.ubx_framing.UbxFramer`
(u-blox) resynchronize the same way: bytes that cannot begin a frame are dropped one run at a time,
and a run ends when a good frame follows (or the stream ends). The run's stream offset, length and
first reason are kept, bounded, so hours of a noisy line cannot grow memory.

It lives in ``ins`` because both the ``drivers`` and the ``gnss`` packages already import ``ins``
(errors, data model), and ``ins`` imports neither of them: no import cycle. Standard library only.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass
class Discard:
    """A discarded run of bytes: where (stream offset of its first byte), how long, why (first
    reason seen in the run)."""

    offset: int
    length: int
    reason: str


class DiscardingBuffer:
    """Base of an incremental framer: ``_buf`` holds the bytes received but not framed yet,
    ``_buf_offset`` the stream offset of ``_buf[0]``; :attr:`discards` the last ``max_discards``
    closed runs.

    The subclass sets ``self.stats`` (with a ``garbage_bytes`` counter) and says in
    :meth:`_count_run` which of its counters a closed run adds to.
    """

    def __init__(self, max_discards: int = 1000, start_offset: int = 0):
        self.discards: deque[Discard] = deque(maxlen=max_discards)
        self._buf = bytearray()
        self._buf_offset = start_offset  # stream offset of _buf[0]
        self._run_start = -1  # stream offset where the current discarded run began, -1: none
        self._run_reason = ""

    def _drop(self, n: int, reason: str) -> None:
        """Discard the first ``n`` bytes of the buffer, joining them to the current run."""
        if n <= 0:
            return
        if self._run_start < 0:
            self._run_start, self._run_reason = self._buf_offset, reason
        self.stats.garbage_bytes += n
        del self._buf[:n]
        self._buf_offset += n

    def _close_run(self) -> None:
        """End the current discarded run (a good frame or the end of the stream follows)."""
        if self._run_start >= 0:
            self.discards.append(Discard(self._run_start, self._buf_offset - self._run_start, self._run_reason))
            self._count_run()
            self._run_start = -1

    def _count_run(self) -> None:
        raise NotImplementedError
