"""Benchmark of the navigation filter and of a whole replay from an MCAP log. Prints its figures.

Figures (IMU epochs per CPU-second and per wall-second):
- kernel: the numba loop alone (mechanization + covariance propagation + NHC/ZUPT), no GNSS;
- filter: ``ins.pipeline.run`` on in-memory streams (everything the pipeline does);
- replay: ``LogReader(path)`` → imu()/fixes()/profiles → ``run`` (what ``ins-replay`` does);
on drive-0708 (../shared/data; without it the bundled examples/drive-0708.mcap, said loudly) and
on a 1 h simulated 200 Hz drive with 1 Hz GNSS. Cold start (numba compilation into an empty cache,
in a child process) is reported apart, and so is the fixed cost of a command (child processes:
the interpreter, the imports of ``ins-replay``, a whole ``ins-replay`` of 40 s of data), with the
heavy libraries those imports load.

    PYTHONPATH=. .venv/bin/python tools/bench_replay.py [--no-cold] [--sim-hours 1.0] [--repeat 3]

Each figure is the least of --repeat runs (timeit's convention), and the load average is printed.
"""
from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
os.environ.setdefault("NUMBA_CACHE_DIR", str(REPO / ".numba-cache"))
os.environ.setdefault("RERUN_ANALYTICS", "0")

DRIVE = REPO.parent / "shared" / "data" / "drive-0708"
EXAMPLE = REPO / "examples" / "drive-0708.mcap"
#: libraries a replay should not load unless asked (viewer, plots, signal processing)
HEAVY = ("rerun", "matplotlib", "scipy", "pandas", "pyarrow")


REPEAT = 3


def _timed(fn, repeat=None):
    """(result, CPU s, wall s): the least of ``repeat`` runs, as timeit reports — on a shared
    2-core machine one run's figure is mostly the neighbours' load (a single drive-0708 run varied
    0.46–0.81 s CPU at load 2.6); the least is what the code costs when it has the core."""
    best_c = best_w = math.inf
    for _ in range(repeat or REPEAT):
        c0, w0 = time.process_time(), time.perf_counter()
        r = fn()
        best_c, best_w = min(best_c, time.process_time() - c0), min(best_w, time.perf_counter() - w0)
    return r, best_c, best_w


def _line(name, n, cpu, wall):
    print(f"  {name:<34s} {n:>9d} epochs  {n / cpu:>10.0f} /CPU-s  {n / wall:>10.0f} /wall-s  ({cpu:.2f} s CPU)")


def _kernel(n=200_000, cov_step=0.01):
    from ins import eskf
    from ins.nav.layout import N_LAT, N_NOM, N_Q, N_VEL, N_X
    from ins.strapdown import MEM_LEN

    rng = np.random.default_rng(0)
    d = 0.005
    nom = np.zeros(N_NOM)
    # latitude 0.7 rad, v_N 10 m/s, q_nb = identity (scalar first)
    nom[N_LAT], nom[N_VEL.start], nom[N_Q.start] = 0.7, 10.0, 1.0
    par = np.zeros(eskf.N_PAR)
    par[eskf.P_COV_STEP] = cov_step
    par[eskf.P_QC:eskf.P_QC + 12] = 1e-6
    par[eskf.P_NHC_ON], par[eskf.P_NHC_PERIOD], par[eskf.P_NHC_SIG_LAT], par[eskf.P_NHC_SIG_VERT] = 1, 0.1, 0.1, 0.1
    par[eskf.P_C_VB:eskf.P_C_VB + 9] = np.eye(3).ravel()
    par[eskf.P_CONING] = 1
    dth = rng.normal(0, 1e-4, (n, 3))
    dv = np.tile([0.0, 0.0, -9.8 * d], (n, 1)) + rng.normal(0, 1e-3, (n, 3))
    args = lambda m: (nom.copy(), np.zeros(MEM_LEN), np.eye(N_X) * 1e-4, np.zeros(eskf.N_ACC), dth[:m], dv[:m],  # noqa: E731
                      np.full(m, d), np.zeros(m, bool), np.zeros(m, bool), par, np.zeros(eskf.N_STATS, np.int64),
                      np.empty((1, N_NOM)), np.empty((1, N_X)))
    eskf.filter_loop(*args(10))
    a = args(n)
    _, cpu, wall = _timed(lambda: eskf.filter_loop(*a))
    return n, cpu, wall


def _write_log(path, imu, fixes, profiles):
    from ins.log import LogWriter

    with LogWriter(path, profiles=profiles, source="bench_replay", crash_safe=False) as w:
        w.write_imu(imu)
        for f in fixes:
            w.write_fix(f)


def _replay(path, withheld=()):
    from ins.config import resolve_profile
    from ins.log import LogReader
    from ins.pipeline import PipelineConfig, run

    r = LogReader(path)
    pr = r.profiles
    imu, fixes = r.imu(), r.fixes()
    cfg = PipelineConfig(pr["imu"], pr.get("filter") or resolve_profile("filter", "filter"), pr.get("mounting"),
                         pr.get("gnss"), withheld=list(withheld))
    return run(cfg, imu, fixes), len(imu)


def bench_case(name, imu, fixes, profiles, tmp):
    from ins.pipeline import PipelineConfig, run

    print(f"{name}: {len(imu)} IMU samples, {len(fixes)} fixes")
    cfg = PipelineConfig(profiles["imu"], profiles["filter"], profiles.get("mounting"), profiles.get("gnss"))
    # warm-up: the first call of each compiled function loads it from the numba cache (counted
    # in the cold/warm start figures, not here); long enough to be navigating with GNSS
    n_w = min(len(imu), 30000)
    run(cfg, imu[:n_w], [f for f in fixes if f.t_s <= imu.t_s[n_w - 1]])
    out, cpu, wall = _timed(lambda: run(cfg, imu, fixes))
    _line("filter (pipeline.run, in memory)", len(imu), cpu, wall)
    path = os.path.join(tmp, name.replace(" ", "_") + ".mcap")
    _write_log(path, imu, fixes, profiles)
    (o2, n), cpu, wall = _timed(lambda: _replay(path))
    _line("replay (LogReader + pipeline.run)", n, cpu, wall)
    print(f"  MCAP size {os.path.getsize(path) / 1e6:.1f} MB; solution rows {len(out.solution)}")


def cold_start():
    """Compile time: import + a tiny run in a child with an empty numba cache."""
    code = ("import time; t=time.perf_counter(); import numpy as np;"
            "from ins.sim.trajectory import simulate_drive; from ins.pipeline import PipelineConfig, run;"
            "from ins.config import resolve_profile as r;"
            "s=simulate_drive(120.0,100.0,1.0,seed=0,noise='adis16354',static_s=30.0);"
            "t1=time.perf_counter();"
            "o=run(PipelineConfig(r('adis16354','imu'),r('filter','filter'),r('drive-0708','mounting')),s.imu,s.fixes);"
            "print(time.perf_counter()-t1, len(o.solution))")
    for label, cache in (("cold (empty cache)", tempfile.mkdtemp(prefix="numba-cold-")),
                         ("warm (cache filled)", None)):
        env = dict(os.environ, PYTHONPATH=str(REPO))
        if cache:
            env["NUMBA_CACHE_DIR"] = cache
            warm_dir = cache
        else:
            env["NUMBA_CACHE_DIR"] = warm_dir
        t = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
        if p.returncode != 0:
            print("  cold-start run failed:", p.stderr.strip().splitlines()[-1:])
            return
        wall_s, rows = p.stdout.split()
        if int(rows) == 0:  # a run that never navigates compiles almost nothing: no figure
            print(f"  {label}: THE SIMULATED DRIVE GAVE NO SOLUTION — cold-start figure not measured")
            return
        print(f"  {label:<22s} 120 s simulated drive (levels at 30 s, navigates from 36 s) {float(wall_s):6.1f} s wall "
              f"(process {time.perf_counter() - t:.1f} s, {rows} solution rows)")


def _child_cpu(args: list[str]) -> tuple[float, str]:
    """CPU seconds (user + system) of one child ``python args`` and its stdout."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit {p.returncode}")
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime), p.stdout


def fixed_cost(tmp: str) -> None:
    """What a command costs before it does any work: child processes, least of REPEAT each."""
    from ins.log import LogReader

    r = LogReader(EXAMPLE)
    imu, fixes = r.imu(), r.fixes()
    t_end = imu.t_s[0] + 40.0  # the drive levels after its 30 s rest window and navigates from then
    short = os.path.join(tmp, "short.mcap")
    _write_log(short, imu[: int(np.searchsorted(imu.t_s, t_end))], [f for f in fixes if f.t_s < t_end], r.profiles)
    probe = ("import sys, ins.cli.replay, ins.replay; "
             f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))")
    cases = (("interpreter (python -c pass)", ["-c", "pass"]),
             ("imports of ins-replay", ["-c", probe]),
             ("ins-replay of 40 s of data (whole)", ["-m", "ins.cli.replay", short, "--out", os.path.join(tmp, "rp")]))
    _child_cpu(cases[-1][1])  # warm-up: page cache, kernel cache
    for name, args in cases:
        runs = [_child_cpu(args) for _ in range(REPEAT)]
        print(f"  {name:<36s} {min(c for c, _ in runs):6.2f} CPU-s")
        if args[-1] == probe:
            print(f"    heavy libraries loaded by the imports: {runs[-1][1].strip() or 'none'} "
                  "(numba imports scipy's top level itself, to check its version)")


def _skipped(what: str, why: str, skipped: list[str]) -> None:
    msg = f"*** SKIPPED: {what}: {why} ***"
    print(msg)
    print(msg, file=sys.stderr)
    skipped.append(what)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-start (compilation) measurement")
    ap.add_argument("--sim-hours", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure; the least is printed (default 3)")
    a = ap.parse_args(argv)
    global REPEAT
    REPEAT = max(int(a.repeat), 1)
    from ins.config import resolve_profile

    skipped: list[str] = []
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} (figures are per CPU-second, least of {REPEAT} runs)")
    if not a.no_cold:
        print("cold start (numba compilation, cache=True):")
        cold_start()
    else:
        _skipped("cold start", "--no-cold", skipped)
    with tempfile.TemporaryDirectory() as tmp:
        print("fixed cost of a command (child processes):")
        fixed_cost(tmp)
        print("kernel (numba loop, 200 Hz, NHC on):")
        for cs in (0.005, 0.01, 0.02, 0.05):
            n, cpu, wall = _kernel(cov_step=cs)
            _line(f"cov_step {cs * 1e3:.0f} ms", n, cpu, wall)
        if DRIVE.exists():
            from ins.importers.rtklib import load_drive0708

            imu, fixes = load_drive0708(DRIVE)
            prof = {"imu": resolve_profile("drive-0708-imu", "imu"), "filter": resolve_profile("filter", "filter"),
                    "mounting": resolve_profile("drive-0708", "mounting"), "gnss": resolve_profile("drive-0708-rtk", "gnss")}
            bench_case("drive-0708", imu, fixes, prof, tmp)
        else:
            from ins.log import LogReader

            _skipped("drive-0708 from its raw files", f"{DRIVE} absent; the bundled {EXAMPLE.name} (the same drive) "
                     "is measured instead", skipped)
            r = LogReader(EXAMPLE)
            bench_case("drive-0708 (bundled)", r.imu(), r.fixes(), r.profiles, tmp)
        from ins.sim.trajectory import simulate_drive

        t = time.perf_counter()
        s = simulate_drive(3600.0 * a.sim_hours, 200.0, 1.0, seed=7, noise="adis16354")
        print(f"(simulated {a.sim_hours:g} h drive generated in {time.perf_counter() - t:.1f} s, not timed below)")
        prof = {"imu": resolve_profile("adis16354", "imu"), "filter": resolve_profile("filter", "filter"),
                "mounting": resolve_profile("default", "mounting")}
        bench_case(f"sim {a.sim_hours:g} h 200 Hz", s.imu, s.fixes, prof, tmp)
    print(f"load average {os.getloadavg()[0]:.1f} after")
    if skipped:
        print(f"*** {len(skipped)} case(s) SKIPPED: {'; '.join(skipped)} ***")


if __name__ == "__main__":
    main()
