"""`make run`: the bundled example is in the repository and the example job writes its outputs."""
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from ins.example import EXAMPLE_LOG, main as example_main
from ins.log import LogReader, LogWriter

REPO = Path(__file__).resolve().parents[1]


def test_bundled_log_is_small_licensed_and_complete():
    assert EXAMPLE_LOG.is_file() and EXAMPLE_LOG.parent == REPO / "examples"
    assert EXAMPLE_LOG.stat().st_size < 15e6  # the budget for the bundled file
    lic = (REPO / "examples" / "LICENSE-drive-0708.txt").read_text()
    assert "BSD 3-Clause" in lic and "rtklibexplorer" in lic
    r = LogReader(EXAMPLE_LOG)
    assert r.complete and not r.warning
    assert r.count("/imu") == 54860 and r.count("/gnss/solution") == 2197
    p = r.profiles
    assert set(p) >= {"imu", "mounting", "filter", "gnss"}
    assert p["imu"].name == "drive-0708-imu" and p["gnss"].name == "drive-0708-rtk"
    assert p["mounting"].get("imu.imu_to_body_rpy_deg") == [180.0, -6.79, 185.35]
    assert p["gnss"].get("timing.velocity_lag_s") == 0.13
    # the bundled log carries the repository's current profiles: a profile changed without
    # rebuilding the example (tools/make_example.py) would make `make run` show stale figures
    from ins.config import resolve_profile

    for kind, name in (("imu", "drive-0708-imu"), ("mounting", "drive-0708"), ("gnss", "drive-0708-rtk"),
                       ("filter", "filter")):
        assert p[kind].data == resolve_profile(name, kind).data, f"examples/drive-0708.mcap has a stale {kind} profile"
    fx = r.fixes()
    # ellipsoidal heights (MSL 1601.47 m − 21.39 m) in the log, not the .pos file's MSL
    assert fx[0].h_m == pytest.approx(1580.08, abs=0.01)


def test_example_job_writes_everything(tmp_path, capsys):
    """The example job on the first 110 s of the bundled log (one 5/10 s window: the full job
    takes about 40 CPU-s and is `make run` itself)."""
    r = LogReader(EXAMPLE_LOG)
    imu, fixes = r.imu(), r.fixes()
    t_end = imu.t_s[0] + 110.0
    log = tmp_path / "short.mcap"
    with LogWriter(log, profiles=r.profiles, source="test", crash_safe=False) as w:
        w.write_imu(imu[: int(np.searchsorted(imu.t_s, t_end))])
        for f in fixes:
            if f.t_s < t_end:
                w.write_fix(f)
    out = tmp_path / "ex"
    assert example_main(["--log", str(log), "--out", str(out), "--lengths", "5,10", "--every", "0"]) == 0
    text = capsys.readouterr().out
    assert "GNSS fixes:" in text and "mean_m" in text
    for name in ("trajectory.csv", "nav.mcap", "summary.json", "replay.rrd", "outages.json", "outages.png",
                 "drift_table.txt", "drill.rrd"):
        assert (out / name).stat().st_size > 0, name
    j = json.loads((out / "outages.json").read_text())
    assert list(j["summary"]) == ["5", "10"] and len(j["outages"]) == 2
    # the headline sweep (--every 0: its one window, at 45 s) and the long windows, which do not
    # fit on 110 s of data and say so instead of failing the job
    d = json.loads((out / "outages-dense.json").read_text())
    assert [(r["start_s"], r["length_s"]) for r in d["outages"]] == [(45.0, 5.0), (45.0, 10.0)]
    assert text.index("headline") < text.index("every 90 s")
    assert "120 s windows: none fits" in text and "360 s windows: none fits" in text
    assert "headline" in (out / "drift_table.txt").read_text()
    import rerun.chunk as rrc

    ents = Counter(ch.entity_path for ch in rrc.RrdReader(str(out / "drill.rrd")).stream())
    assert len(ents) > 5
