"""``ins-log recover`` and ``ins-run --record`` never destroy a recording: each refused case
leaves the old file byte-identical, and a recovered log appears only under its final name."""
from __future__ import annotations

from pathlib import Path

import pytest

from ins.log import LogReader, LogWriter
from ins.types import Event


def _log(path: Path, n: int = 50) -> Path:
    with LogWriter(path, source="recover test") as w:
        for i in range(n):
            w.write_event(Event(1.0e9 + i, "tick", f"event {i}", "info"))
    return path


def _cut(src: Path, dst: Path) -> Path:
    raw = src.read_bytes()
    dst.write_bytes(raw[: int(len(raw) * 0.7)])
    return dst


@pytest.fixture
def logs(tmp_path):
    good = _log(tmp_path / "good.mcap")
    cut = _cut(_log(tmp_path / "src.mcap"), tmp_path / "cut.mcap")
    return tmp_path, good, cut


def _recover(args, capsys):
    from ins.cli.log import main

    rc = main(["recover", *map(str, args)])
    return rc, capsys.readouterr()


def test_recover_refuses_its_own_input(logs, capsys):
    d, _good, cut = logs
    before = cut.read_bytes()
    rc, out = _recover([cut, cut], capsys)
    assert rc == 2 and "input itself" in out.err and "Traceback" not in out.err
    assert cut.read_bytes() == before
    # the same file under another spelling
    rc, out = _recover([cut, d / "." / "cut.mcap"], capsys)
    assert rc == 2 and cut.read_bytes() == before


def test_recover_never_replaces_a_complete_log_even_with_force(logs, capsys):
    _d, good, cut = logs
    before = good.read_bytes()
    for extra in ([], ["--force"]):
        rc, out = _recover([cut, good, *extra], capsys)
        assert rc == 2 and "complete log" in out.err and "Traceback" not in out.err
        assert good.read_bytes() == before


def test_recover_replaces_an_incomplete_file_only_with_force(logs, capsys):
    d, _good, cut = logs
    other = _cut(_log(d / "o.mcap", 80), d / "other.mcap")
    before = other.read_bytes()
    rc, out = _recover([cut, other], capsys)
    assert rc == 2 and "--force" in out.err
    assert other.read_bytes() == before
    rc, out = _recover([cut, other, "--force"], capsys)
    assert rc == 0, out.err
    assert LogReader(other).complete
    assert not list(d.glob(".*.part"))  # the temporary name is gone


def test_recover_into_a_missing_folder_is_one_sentence(logs, capsys):
    d, _good, cut = logs
    rc, out = _recover([cut, d / "no" / "such" / "fixed.mcap"], capsys)
    assert rc == 2 and "no such folder" in out.err and "Traceback" not in out.err
    assert len(out.err.strip().splitlines()) == 1


def test_recovered_log_holds_the_complete_messages(logs, capsys):
    d, _good, cut = logs
    rc, out = _recover([cut, d / "fixed.mcap"], capsys)
    assert rc == 0, out.err
    r = LogReader(d / "fixed.mcap")
    assert r.complete
    # a 70 % cut of 50 small events: most are still whole (not all: the cut lands in one)
    n = r.summary().get("/events", (0,))[0]
    assert 20 <= n < 50, n


def test_run_refuses_an_existing_record_unless_forced(logs, capsys):
    from ins.cli.run import main

    _d, good, _cut = logs
    before = good.read_bytes()
    rc = main(["--imu", "/dev/nonexistent-imu", "--gps", "/dev/nonexistent-gps", "--record", str(good)])
    err = capsys.readouterr().err
    assert rc == 2 and "exists" in err and "--force" in err and "Traceback" not in err
    assert good.read_bytes() == before


def test_run_refuses_an_existing_viewer_file(logs, capsys):
    from ins.cli.run import main

    d, _good, _cut = logs
    rrd = d / "new.rrd"
    rrd.write_bytes(b"an earlier viewer recording")
    rc = main(["--imu", "a", "--gps", "b", "--record", str(d / "new.mcap"), "--viewer", "save"])
    err = capsys.readouterr().err
    assert rc == 2 and "new.rrd: exists" in err
    assert rrd.read_bytes() == b"an earlier viewer recording"
    assert not (d / "new.mcap").exists()
