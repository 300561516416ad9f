"""Scheduling priority of the live session's background threads.

The real-time path (the serial readers stamping arrivals, the main loop mapping time and
running the output predictor) must not wait for the CPU behind work that may be late: the
delayed filter (its 50 ms runs release the GIL inside the compiled kernels, so they compete for
a core, not for the interpreter) and the log writer. On Linux a thread is a task with its own
nice value (``setpriority(PRIO_PROCESS, tid)``, man 7 sched: "the nice value is a per-thread
attribute"), so those two threads lower their own priority; the readers and the main loop keep
the process's. Elsewhere, or where the system refuses, nothing changes.
"""
from __future__ import annotations

import os
import threading

#: nice increment of the background threads: at +10 the kernel's CFS weight is ~1/9 of a
#: nice-0 task's, so a busy core is shared ~9:1 in the real-time path's favour
BACKGROUND_NICE = 10


def lower_this_thread(increment: int = BACKGROUND_NICE) -> bool:
    """Raise the calling thread's nice value by ``increment``; True if it took effect."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + increment)
        return True
    except (AttributeError, OSError):  # not Linux/BSD, or not permitted: leave it
        return False
