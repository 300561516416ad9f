"""Make the README screenshot of the rerun viewer from a real replay (docs/img/replay.png).

    PYTHONPATH=. .venv/bin/python tools/screenshot_rerun.py [--rrd FILE | --log LOG.mcap]
        [--via replay|outage|pipeline] [--withhold START_S,LENGTH_S]
        [--out docs/img/replay.png] [--size 1920x1080] [--keep-rrd FILE]

Without ``--rrd`` it makes the .rrd from ``--log`` (default examples/drive-0708.mcap):
``--via replay`` (default) runs ``ins-replay LOG --rrd FILE``; ``--via outage`` runs
``ins-outage LOG --length 30 --every 90 --rrd FILE`` (every 30 s window withheld in one run); ``--via
pipeline`` calls ``ins.pipeline.run`` + :func:`ins.viewer.write_rrd` itself with GNSS withheld
for ``--withhold`` (default 150 s after the first IMU sample, 30 s). With ``--rrd`` it shows
that file.

The picture is the real rerun viewer (``rerun FILE --screenshot-to PNG``) on a virtual X server
with Mesa's software Vulkan (llvmpipe). Needs, outside the venv: ``Xvfb`` and
``mesa-vulkan-drivers`` (Debian: apt-get install xvfb mesa-vulkan-drivers). OpenGL through
llvmpipe does not work (rerun needs R32Float render targets). The map view's tiles would come
from the network: the viewer runs with a dead HTTP(S) proxy, so the map shows the tracks on a
plain background and nothing leaves the machine.
"""
from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def replay_to_rrd(log: Path, rrd: Path, withhold: tuple[float, float] | None) -> None:
    sys.path.insert(0, str(REPO))
    from ins.config import mounting
    from ins.log import LogReader
    from ins.pipeline import PipelineConfig, run
    from ins.viewer import write_rrd

    t = time.perf_counter()
    r = LogReader(str(log))
    imu, fixes, prof = r.imu(), r.fixes(), r.profiles
    windows = []
    if withhold is not None:
        t0 = float(imu.t_s[0]) + withhold[0]
        windows = [(t0, t0 + withhold[1])]
    gate = prof["filter"].get("gnss.gate_prob") if "filter" in prof else 0.9999
    cfg = PipelineConfig(prof["imu"], prof["filter"], prof.get("mounting"), prof.get("gnss"), withheld=windows)
    out = run(cfg, imu, fixes)
    write_rrd(rrd, out.solution, fixes, out.innovations, out.events, outages=windows, truth=r.truth(),
              gate_prob=gate, recording_name=log.stem, lever_arm_b_m=mounting(prof.get("mounting")).lever_arm_b_m)
    print(f"replayed {log}: {len(imu)} IMU samples, {len(fixes)} fixes -> {len(out.solution)} epochs, "
          f"{len(out.innovations)} innovations, {len(out.events)} events in {time.perf_counter() - t:.1f} s -> {rrd}")


def cli_to_rrd(via: str, log: Path, rrd: Path, work: Path) -> None:
    """The .rrd exactly as a user makes it, through the command's own CLI."""
    mod = {"replay": "ins.cli.replay", "outage": "ins.cli.outage"}[via]
    cmd = [sys.executable, "-m", mod, str(log), "--out", str(work / via), "--rrd", str(rrd)]
    if via == "outage":
        cmd[4:4] = ["--length", "30", "--every", "90"]
    env = dict(os.environ, PYTHONPATH=str(REPO), RERUN_ANALYTICS="0")
    t = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if r.returncode != 0 or not rrd.exists():
        raise SystemExit(f"screenshot: {' '.join(cmd[2:])} failed ({r.returncode}):\n{r.stderr[-3000:]}")
    shown = " ".join(["ins-" + via] + cmd[4:])
    print(f"{shown}: {time.perf_counter() - t:.0f} s\n{r.stdout.strip()[-1500:]}")


def free_display() -> int:
    for n in range(90, 140):
        if not Path(f"/tmp/.X{n}-lock").exists() and not Path(f"/tmp/.X11-unix/X{n}").exists():
            return n
    raise SystemExit("screenshot: no free X display number in :90..:139")


#: Where Mesa's software Vulkan driver (lavapipe) registers itself.
LAVAPIPE_ICD = "/usr/share/vulkan/icd.d/lvp_icd.*.json"


def missing() -> str:
    """One sentence saying what this machine lacks for a headless screenshot, "" if nothing."""
    rerun = Path(sys.executable).with_name("rerun")
    if shutil.which("Xvfb") is None:
        return "screenshot: no X server to render into: Xvfb is not installed (apt-get install xvfb)."
    if not list(Path("/").glob(LAVAPIPE_ICD.lstrip("/"))):
        return ("screenshot: no software Vulkan driver for rerun's renderer: Mesa's lavapipe is not installed "
                "(apt-get install mesa-vulkan-drivers).")
    if not rerun.exists():
        return f"screenshot: no rerun viewer binary at {rerun} (it comes with the rerun-sdk wheel of the venv)."
    return ""


def screenshot(rrd: Path, png: Path, size: str, timeout_s: float = 240.0) -> None:
    rerun = Path(sys.executable).with_name("rerun")
    w, h = (int(v) for v in size.lower().split("x"))
    disp = free_display()
    with tempfile.TemporaryDirectory() as run_dir:
        xvfb = subprocess.Popen(["Xvfb", f":{disp}", "-screen", "0", f"{w}x{h}x24", "-nolisten", "tcp"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            for _ in range(50):  # the server is up when its socket exists
                if Path(f"/tmp/.X11-unix/X{disp}").exists():
                    break
                time.sleep(0.1)
            env = dict(os.environ, DISPLAY=f":{disp}", WGPU_BACKEND="vulkan", RERUN_ANALYTICS="0",
                       XDG_RUNTIME_DIR=run_dir, HTTP_PROXY="http://127.0.0.1:9", HTTPS_PROXY="http://127.0.0.1:9",
                       http_proxy="http://127.0.0.1:9", https_proxy="http://127.0.0.1:9", NO_PROXY="")
            raw = Path(run_dir) / "raw.png"
            t = time.perf_counter()
            # Own session: .venv/bin/rerun is a launcher whose child is the viewer; on a timeout
            # the whole group goes, not just the launcher.
            viewer = subprocess.Popen([str(rerun), str(rrd), "--window-size", f"{w}x{h}", "--screenshot-to", str(raw)],
                                      env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      start_new_session=True)
            try:
                _, err = viewer.communicate(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(viewer.pid, signal.SIGKILL)
                viewer.communicate()
                raise SystemExit(f"screenshot: the viewer did not finish within {timeout_s:.0f} s") from None
            if viewer.returncode != 0 or not raw.exists():
                tail = "\n".join(l for l in err.splitlines() if "tile.openstreetmap" not in l)[-3000:]
                raise SystemExit(f"screenshot: rerun exited {viewer.returncode} without a picture:\n{tail}")
            print(f"rerun rendered in {time.perf_counter() - t:.1f} s")
        finally:
            xvfb.terminate()
            xvfb.wait(timeout=10)
        from PIL import Image, ImageStat

        img = Image.open(raw).convert("RGB")
        if img.width > w:  # rendered at 2 pixels per point: scale to the requested size
            img = img.resize((w, round(img.height * w / img.width)), Image.LANCZOS)
        spread = max(ImageStat.Stat(img).stddev)
        if spread < 5.0:  # an all-black or all-grey frame: the renderer drew nothing
            raise SystemExit(f"screenshot: the picture is blank (pixel σ {spread:.1f}); not written")
        png.parent.mkdir(parents=True, exist_ok=True)
        img.save(png, optimize=True)
        print(f"wrote {png} ({img.width}x{img.height}, {png.stat().st_size / 1e3:.0f} kB)")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--rrd", type=Path, help="an existing .rrd to show")
    src.add_argument("--log", type=Path, default=REPO / "examples" / "drive-0708.mcap", help="an MCAP log to replay")
    ap.add_argument("--via", choices=("replay", "outage", "pipeline"), default="replay",
                    help="how to make the .rrd from --log (default: ins-replay LOG --rrd FILE)")
    ap.add_argument("--withhold", default="150,30", help="--via pipeline: START_S,LENGTH_S of GNSS withheld ('' for none)")
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "img" / "replay.png")
    ap.add_argument("--size", default="1920x1080")
    ap.add_argument("--keep-rrd", type=Path, help="also keep the replay's .rrd here")
    a = ap.parse_args(argv)
    os.environ.setdefault("RERUN_ANALYTICS", "0")
    if missing():  # before the replay: minutes of work for a picture that cannot be taken
        raise SystemExit(missing())
    if a.rrd is not None:
        screenshot(a.rrd, a.out, a.size)
        return
    withhold = tuple(float(v) for v in a.withhold.split(",")) if a.withhold else None
    with tempfile.TemporaryDirectory() as d:
        rrd = a.keep_rrd or Path(d) / "replay.rrd"
        if a.via == "pipeline":
            replay_to_rrd(a.log, rrd, withhold)
        else:
            cli_to_rrd(a.via, a.log.resolve(), rrd.resolve(), Path(d))
        screenshot(rrd, a.out, a.size)


if __name__ == "__main__":
    main()
