"""The CLI habits every command shares: --version, -v/-q through logging, one spelling per option,
exit statuses (0 result, 1 no result, 2 bad input), outputs staged and never mixed with stale
ones, progress bars only for a terminal, the cold-kernel-cache notice. The slow end-to-end
replays (a short real log that never gets a heading) are at the end."""
import importlib
import io
import json
import logging
import math
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest

from ins.cli import common
from ins.errors import InputError, NoResultError, run_main
from ins.types import Event, GnssFix

COMMANDS = ["replay", "outage", "run", "allan", "align", "importer", "log", "emulate"]


@pytest.mark.parametrize("cmd", COMMANDS)
def test_version_on_every_command(cmd, capsys):
    main = importlib.import_module(f"ins.cli.{cmd}").main
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip().endswith(version("ins-gnss"))


def test_version_and_quiet_after_a_subcommand(capsys):
    from ins.cli.log import main

    with pytest.raises(SystemExit) as e:
        main(["info", "--version"])
    assert e.value.code == 0 and version("ins-gnss") in capsys.readouterr().out
    p = common.parser("x", "")
    sub = p.add_subparsers(dest="cmd")
    sub.add_parser("info")
    assert p.parse_args(["info", "-q"]).quiet is True
    assert p.parse_args(["-q", "info"]).quiet is True  # the sub-command's default does not undo it
    assert p.parse_args(["info"]).quiet is False


def _log_lines(capsys, *argv):
    common.parser("ins-x", "").parse_args(list(argv))
    log = common.logger()
    log.debug("dbg")
    log.info("note")
    log.warning("careful")
    log.error("broken")
    return capsys.readouterr().err.splitlines()


def test_quiet_silences_notices_never_warnings_or_errors(capsys):
    assert _log_lines(capsys) == ["ins-x: note", "ins-x: warning: careful", "ins-x: error: broken"]
    assert _log_lines(capsys, "-q") == ["ins-x: warning: careful", "ins-x: error: broken"]
    assert _log_lines(capsys, "-v")[0] == "ins-x: dbg"


def test_progress_only_for_a_terminal_without_quiet(monkeypatch):
    from ins.cli import progress

    class Tty(io.StringIO):
        def isatty(self):
            return True

    common.configure_logging("x")
    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert progress.wanted() is False and progress.bar(10, "t") is None  # a pipe or a log file
    monkeypatch.setattr("sys.stderr", Tty())
    assert progress.wanted() is True
    b = progress.bar(10, "t")
    b.update(10)
    b.close()
    common.configure_logging("x", quiet=True)
    assert progress.wanted() is False
    common.configure_logging("x")


@pytest.mark.parametrize("s, want", [("30", (30.0, None)), ("30,2.5", (30.0, 2.5)), (" -45.5 , 1 ", (-45.5, 1.0))])
def test_heading_spec(s, want):
    assert common.heading_spec(s) == want


@pytest.mark.parametrize("s", ["", "north", "30,0", "30,-1", "nan", "30,2,3", "inf,1"])
def test_heading_spec_refuses(s):
    import argparse

    with pytest.raises(argparse.ArgumentTypeError, match="DEG or DEG,SIGMA_DEG"):
        common.heading_spec(s)


def test_one_spelling_for_heading_and_filter_profile_on_ins_run():
    from ins.cli.run import build_parser

    base = ["--imu", "a", "--gps", "b"]
    p = build_parser()
    a = p.parse_args(base + ["--heading", "30,2", "--filter-profile", "f.toml"])
    assert a.heading == (30.0, 2.0) and a.filter == "f.toml"
    a = p.parse_args(base + ["--heading-deg", "30", "--filter", "g.toml", "--quiet"])  # the old spellings
    assert a.heading == (30.0, None) and a.filter == "g.toml" and a.quiet


def test_heading_sigma_reaches_the_live_pipeline_config():
    from ins.live.config import LiveConfig

    assert "heading_sigma_deg" in LiveConfig.__dataclass_fields__
    src = Path("ins/live/session.py").read_text()
    assert "heading_sigma_deg=cfg.heading_sigma_deg" in src


@pytest.mark.parametrize("cmd", ["replay", "outage"])
def test_bad_heading_is_exit_2(cmd, tmp_path, capsys):
    main = importlib.import_module(f"ins.cli.{cmd}").main
    extra = ["--length", "10"] if cmd == "outage" else []
    with pytest.raises(SystemExit) as e:
        main([str(tmp_path / "x.mcap"), "--heading", "30,0"] + extra)
    assert e.value.code == 2 and "DEG or DEG,SIGMA_DEG" in capsys.readouterr().err


def test_run_main_exit_statuses(capsys):
    def raiser(exc):
        def fn(_argv):
            raise exc
        return fn

    assert run_main(lambda _a: None) == 0
    assert run_main(raiser(InputError("x.csv: line 3: bad"))) == 2
    assert run_main(raiser(NoResultError("log.mcap: no solution: because"))) == 1
    assert run_main(raiser(PermissionError(13, "Permission denied", "/root/out"))) == 2
    err = capsys.readouterr().err
    assert "error: x.csv: line 3: bad" in err and "error: log.mcap: no solution" in err
    assert "error: /root/out: Permission denied" in err and "Traceback" not in err
    with pytest.raises(OSError):  # an OSError about no named file is a bug: keep its traceback
        run_main(raiser(OSError("boom")))


@pytest.mark.parametrize("cmd, extra", [("replay", []), ("outage", ["--length", "10"]),
                                        ("allan", []), ("align", [])])
def test_out_naming_a_file_is_one_sentence(cmd, extra, tmp_path, capsys):
    main = importlib.import_module(f"ins.cli.{cmd}").main
    src = Path("examples/drive-0708.mcap").resolve()
    f = tmp_path / "notadir"
    f.write_text("mine")
    assert main([str(src), "--out", str(f)] + extra) == 2
    err = capsys.readouterr().err
    assert f"--out {f}: is a file, not a directory" in err and "Traceback" not in err
    assert f.read_text() == "mine"  # never overwritten


def test_staged_dir_replaces_removes_stale_and_keeps_old_on_failure(tmp_path):
    from ins.cli.outputs import staged_dir

    out = tmp_path / "o"
    out.mkdir()
    for n, t in (("a.json", "old"), ("b.png", "stale"), ("user.txt", "keep")):
        (out / n).write_text(t)
    with staged_dir(out, ("a.json", "b.png")) as st:
        (st / "a.json").write_text("new")
        assert (out / "a.json").read_text() == "old"  # not visible until all are written
    assert (out / "a.json").read_text() == "new" and not (out / "b.png").exists()
    assert (out / "user.txt").read_text() == "keep"  # not one of the command's files
    with pytest.raises(RuntimeError):
        with staged_dir(out, ("a.json", "b.png")) as st:
            (st / "a.json").write_text("half")
            raise RuntimeError("the command failed")
    assert (out / "a.json").read_text() == "new"
    assert sorted(p.name for p in out.iterdir()) == ["a.json", "user.txt"]  # no staging left behind


def test_allan_no_plot_removes_a_stale_plot(tmp_path):
    from ins.cli.allan import main
    from ins.imu_csv import write_imu_csv
    from ins.types import ImuBatch

    rng = np.random.default_rng(3)
    n, fs = 30_000, 50.0  # 10 min: enough τ for the fit; imu.yaml may be refused (status 1)
    g = rng.normal(0, 1e-4, (n, 3))
    a = rng.normal(0, 1e-3, (n, 3)) + [0, 0, -9.80665]
    p = tmp_path / "s.csv"
    write_imu_csv(p, ImuBatch.from_rates(1000 + np.arange(n) / fs, g, a))
    out = tmp_path / "o"
    out.mkdir()
    (out / "allan.png").write_bytes(b"a plot of another record")
    assert main([str(p), "--out", str(out), "--no-plot", "-q"]) in (0, 1)
    assert not (out / "allan.png").exists() and (out / "allan.json").is_file()
    assert not any(x.name.startswith(".ins-") for x in out.iterdir())


def test_import_never_replaces_a_log_or_its_input_without_force(tmp_path, capsys):
    from ins.cli.importer import main

    imu = tmp_path / "imu.csv"
    imu.write_text("t,gx,gy,gz,ax,ay,az\n" + "".join(f"{1e9 + k * 0.01:.2f},0,0,0,0,0,-9.8\n" for k in range(50)))
    out = tmp_path / "x.mcap"
    assert main(["csv", "--imu", str(imu), "--out", str(out)]) == 0
    before = out.read_bytes()
    assert main(["csv", "--imu", str(imu), "--out", str(out)]) == 2
    assert "exists; give --force" in capsys.readouterr().err and out.read_bytes() == before
    assert main(["csv", "--imu", str(imu), "--out", str(out), "--force"]) == 0
    assert main(["csv", "--imu", str(imu), "--out", str(imu), "--force"]) == 2
    assert "is the input --imu" in capsys.readouterr().err and imu.read_text().startswith("t,gx")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["imu.csv", "x.mcap"]  # no temporary left


def test_cold_kernel_cache_notice(tmp_path, monkeypatch, capsys):
    import ins
    from ins.cli import kernels

    cache = tmp_path / "ins-0123456789abcdef"
    cache.mkdir()
    monkeypatch.setattr(ins, "KERNEL_CACHE_DIR", cache)
    common.configure_logging("ins-x")
    with kernels.compile_notice() as cold:
        assert cold
    err = capsys.readouterr().err
    assert "ins-x: compiling navigation kernels (first run only, a minute or more)" in err
    assert float((tmp_path / kernels.TIMING_FILE).read_text()) >= 0.0  # kept for the next notice
    for src in kernels.kernel_modules():  # every navigator kernel module indexed: warm
        sub = cache / f"{src.parent.name}_0"
        sub.mkdir(exist_ok=True)
        (sub / f"{src.stem}.fn-10.py311.nbi").write_bytes(b"")
    assert kernels.kernel_modules() and not kernels.notice_if_cold()
    assert "compiling" not in capsys.readouterr().err
    common.configure_logging("ins-x", quiet=True)
    (tmp_path / kernels.TIMING_FILE).write_text("88.0\n")
    for p in cache.glob("*/kernels.*.nbi"):
        p.unlink()
    assert kernels.notice_if_cold() and capsys.readouterr().err == ""  # -q: silent
    common.configure_logging("ins-x")
    kernels.notice_if_cold()
    assert "about 88 s" in capsys.readouterr().err


def _fix(t, v):
    return GnssFix(t_s=t, lat_rad=0.7, lon_rad=0.2, h_m=10.0, v_ned_mps=np.asarray(v, float),
                   fix_type=3, valid=True, h_acc_m=1.0, v_acc_m=1.0, s_acc_mps=0.1)


def test_no_solution_reasons_name_the_missing_input():
    from ins.cli.nosolution import no_solution_reason
    from ins.config import resolve_profile

    fp = resolve_profile("filter", "filter")
    aligned = [Event(1.0, "aligned", "levelled")]
    nan3 = [math.nan] * 3
    r = no_solution_reason(aligned, [_fix(2.0, nan3), _fix(3.0, nan3)], fp)
    assert "the fixes carry no velocity" in r and "alignment.cog_min_speed_mps" in r and "--heading DEG[,SIGMA_DEG]" in r
    r = no_solution_reason(aligned, [_fix(2.0, [1.3, 0.0, 0.0]), _fix(3.0, [0.0, 0.5, 0.0])], fp)
    assert "1.30 m/s" in r and "--heading" in r  # the fastest fix named, and the way out
    r = no_solution_reason([], [_fix(2.0, [0, 0, 0])], fp)
    assert "never at rest long enough to level" in r
    bad = _fix(2.0, [0, 0, 0])
    bad.valid = False
    assert "none of the 1 GNSS fixes is usable" in no_solution_reason(aligned, [bad], fp)


# --- end to end: a real log that levels but never gets a heading -------------------------------
@pytest.fixture(scope="module")
def parked_log(tmp_path_factory):
    """The example drive's first 35 s (the car parked): it levels, then no course over ground."""
    from ins.cli.importer import write_log
    from ins.replay import load_log

    src = load_log(Path("examples/drive-0708.mcap").resolve())
    t_end = src.imu.t_s[0] + 35.0
    imu = src.imu[np.flatnonzero(src.imu.t_s <= t_end)]
    fixes = [f for f in src.fixes if f.t_s <= t_end]
    d = tmp_path_factory.mktemp("parked")
    p = d / "parked.mcap"
    write_log(p, imu, fixes, None, src.profiles, source="test", config={})
    return p


def test_replay_without_a_heading_exits_1_and_names_the_option(parked_log, tmp_path, capsys):
    from ins.cli.replay import main

    out = tmp_path / "r"
    assert main([str(parked_log), "--out", str(out), "--no-mcap", "-q"]) == 1
    err = capsys.readouterr().err
    assert "no heading: the GNSS speed never reached alignment.cog_min_speed_mps" in err
    assert "give --heading DEG[,SIGMA_DEG]" in err and "Traceback" not in err
    assert json.loads((out / "summary.json").read_text())["solution_epochs"] == 0
    # the option the message names gives a solution; a stale nav.mcap does not survive --no-mcap
    (out / "nav.mcap").write_bytes(b"another run's")
    assert main([str(parked_log), "--out", str(out), "--no-mcap", "--heading", "90,5", "-q"]) == 0
    assert json.loads((out / "summary.json").read_text())["solution_epochs"] > 0
    assert not (out / "nav.mcap").exists()


def test_replay_of_a_cut_log_exits_1_naming_the_damage(parked_log, tmp_path, capsys):
    from ins.cli.replay import main

    cut = tmp_path / "cut.mcap"
    data = parked_log.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.97)])
    assert main([str(cut), "--out", str(tmp_path / "r"), "--no-mcap", "--heading-deg", "90", "-q"]) == 1
    err = capsys.readouterr().err
    assert "the log is damaged" in err and "Traceback" not in err
    assert (tmp_path / "r" / "trajectory.csv").is_file()  # the part before the damage is kept
