"""The live session's background threads lower their own scheduling priority, not the process's."""
import os
import sys
import threading

import pytest

from ins.live.priority import BACKGROUND_NICE, lower_this_thread


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread nice values are Linux's")
def test_a_thread_lowers_only_itself():
    main_nice = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    seen = {}

    def body():
        tid = threading.get_native_id()
        before = os.getpriority(os.PRIO_PROCESS, tid)
        seen["ok"] = lower_this_thread()
        seen["delta"] = os.getpriority(os.PRIO_PROCESS, tid) - before

    t = threading.Thread(target=body)
    t.start()
    t.join()
    # nice saturates at 19: a test runner already at ≥ 10 sees a smaller step
    assert seen["ok"] and seen["delta"] == min(BACKGROUND_NICE, 19 - main_nice)
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == main_nice  # the caller kept its own
