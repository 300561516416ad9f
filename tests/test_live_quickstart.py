"""The README's live block, run as written on a cold kernel cache (a fresh ``NUMBA_CACHE_DIR``):
the emulator waits for ins-run's start-up, the drive has rest then motion, and ins-run reaches
a navigation solution, then ends by itself once the emulator has gone."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from ins.log import LogReader
from live_helpers import REPO, env

#: the one change to the README's commands: a shorter drive than the default rest + 90 s (the
#: car sets off at 33 s and passes the 3 m/s of a GNSS heading at 39 s with seed 0)
SHORTER = "--sim drive --duration 100"


def _readme_block() -> str:
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```sh\n(.*?)```", text, flags=re.S)
    live = [b for b in blocks if "ins-emulate" in b and "ins-run" in b]
    assert len(live) == 1, "the README has one live block with ins-emulate and ins-run"
    return live[0]


def test_readme_live_block_navigates_from_a_cold_cache(tmp_path):
    block = _readme_block()
    assert "--sim drive" in block
    dev = tmp_path / "dev"  # the README's /tmp/dev, private to this test
    script = block.replace("/tmp/dev", str(dev)).replace("--sim drive", SHORTER, 1) + "\nwait\n"
    venv = Path(sys.executable).parent.parent
    os.symlink(venv, tmp_path / ".venv")
    e = env()
    e["NUMBA_CACHE_DIR"] = str(tmp_path / "numba-cold")
    p = subprocess.run(["bash", "-c", script], cwd=tmp_path, env=e, capture_output=True, text=True, timeout=900)
    out = p.stdout
    assert p.returncode == 0, (out[-3000:], p.stderr[-3000:])
    assert "compiling the navigation kernels" in out and "kernels compiled in" in out, out[:2000]
    assert "both devices answered: recording to run.mcap" in out
    assert "devices gone" in out, out[-2000:]  # ended by itself once the emulator had finished
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    r = LogReader(tmp_path / "run.mcap")
    assert r.complete
    kinds = [ev.kind for ev in r.events()]
    assert "aligned" in kinds and "heading" in kinds, sorted(set(kinds))
    sol = r.nav()
    assert sol is not None
    # a solution over the drive: at least the last 40 s of the 100 s at 10 Hz (less the
    # alignment and the heading hand-over, which start after the 30 s rest)
    assert len(sol) >= 400, len(sol)
    v = np.hypot(sol.v_ned_mps[:, 0], sol.v_ned_mps[:, 1])
    assert v.max() > 5.0, v.max()  # it follows the car moving (the drive reaches > 10 m/s)
    assert (tmp_path / "run.rrd").stat().st_size > 0  # --viewer save: beside the log
