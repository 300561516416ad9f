"""Run ``ins-emulate`` and ``ins-run`` as the user would (subprocesses on real ptys)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

FAST_FILTER = """kind = "filter"
name = "test-fast-align"
source = "tests: a 4 s alignment window so a 20 s run navigates"
[alignment]
window_s = 4.0
block_s = 2.0
yaw_sigma_limit_deg = 5.0
cog_min_speed_mps = 3.0
stationary_threshold_sigma = 5.0
"""


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    e["RERUN_ANALYTICS"] = "0"
    return e


class Emu:
    """A running emulator: ``imu``/``gps`` are stable symlinks in ``d`` (kept across reopens)."""

    def __init__(self, d: Path, *args: str) -> None:
        self.d = d
        self.report_path = d / "emu.json"
        self.truth_path = d / "truth.npz"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "ins.cli.emulate", *args, "--report", str(self.report_path),
             "--truth", str(self.truth_path), "--link-dir", str(d)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(), cwd=d)
        line1 = self.proc.stdout.readline().strip()
        line2 = self.proc.stdout.readline().strip()
        if not line2:
            self.proc.wait(timeout=10)
        # the contract: two lines, flushed, before anything is sent
        assert line1.startswith("imu: /dev/pts/"), (line1, self.proc.stderr.read() if self.proc.poll() is not None else "")
        assert line2.startswith("gps: /dev/pts/"), line2
        self.imu_pts, self.gps_pts = line1.split()[1], line2.split()[1]
        self.imu, self.gps = str(d / "imu"), str(d / "gps")

    def stop(self) -> dict:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        return self.report()

    def report(self) -> dict:
        return json.loads(self.report_path.read_text())


def start_run(d: Path, emu: Emu, *args: str, duration: float | None = 20.0, name: str = "run") -> subprocess.Popen:
    (d / "filter-fast.toml").write_text(FAST_FILTER)
    cmd = [sys.executable, "-m", "ins.cli.run", "--imu", emu.imu, "--gps", emu.gps, "--imu-rate-hz", "100",
           "--record", str(d / f"{name}.mcap"), "--stats", str(d / f"{name}.json"),
           "--filter", str(d / "filter-fast.toml"), *args]
    if duration is not None:
        cmd += ["--duration", str(duration)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(), cwd=d)


def finish(proc: subprocess.Popen, timeout: float = 180.0, tail: "LineTail | None" = None) -> tuple[int, str, str]:
    """Wait for ``proc``; its (returncode, stdout, stderr). With a :class:`LineTail` reading
    stdout, stdout comes from the tail (two readers of one pipe would split the lines)."""
    if tail is not None:
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        return proc.returncode, tail.text(), proc.stderr.read()
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    return proc.returncode, out, err


class LineTail:
    """Collect a process's stdout lines in a thread (so a test can wait for a status line)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        import threading

        self.lines: list[str] = []
        self.proc = proc
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def text(self) -> str:
        self.t.join(timeout=5)
        return "\n".join(self.lines)


def wait_for(pred, timeout: float, step: float = 0.1) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(step)
    return False
