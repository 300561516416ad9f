"""What ins-run prints between status lines: the filter's own verdicts, not the receiver's."""
import io

from ins.live.console import Console
from ins.nav.timing import late_part
from ins.types import Event


def _said(ev: Event) -> str:
    out = io.StringIO()
    Console(out).event(ev)
    return out.getvalue()


def test_late_fixes_gaps_and_reanchors_reach_the_console():
    late = late_part("pos", 10.0, 10.612, 0.5, 9.0, 10.7)  # arrived 0.612 s after its time
    assert "fix not fused: pos of fix 0.612 s late" in _said(Event(1.0, "fix_rejected", late, "warning"))
    assert _said(Event(1.0, "imu_gap", "IMU gap of 3.010 s (nominal 10.0 ms): …", "warning")).startswith(
        "ins-run: IMU gap:")
    assert "re-anchored at rest" in _said(Event(1.0, "zupt_reanchor", "velocity re-anchored", "warning"))
    assert "GNSS gated" in _said(Event(1.0, "nis_gate", "5 s of gated fixes", "warning"))
    # --estimate: when the states open, and the end's estimate with its verdict
    assert "installation: heading converged" in _said(Event(1.0, "installation", "heading converged: estimating", "info"))
    # an invalid fix is the receiver's verdict, already in the status line
    assert _said(Event(1.0, "fix_rejected", "fix not usable (valid=False, fix_type=0): not fused", "warning")) == ""
