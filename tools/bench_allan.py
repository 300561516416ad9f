"""Benchmark of the ADEV core against allantools.oadev, and optional studies. Prints figures.

    PYTHONPATH=. .venv/bin/python tools/bench_allan.py            # references, then 8.64 M samples, ~96 τ, one axis
    PYTHONPATH=. .venv/bin/python tools/bench_allan.py --references-only
    PYTHONPATH=. .venv/bin/python tools/bench_allan.py --no-allantools
    PYTHONPATH=. .venv/bin/python tools/bench_allan.py --six      # + 6-axis spool/ADEV/fit path, 24 h
    PYTHONPATH=. .venv/bin/python tools/bench_allan.py --cli mcap # + the full command on a written file
    PYTHONPATH=. .venv/bin/python tools/bench_allan.py --study 6  # B/N/K scatter of the fit over seeds

Wall time excludes numba's one-off compile (cached on disk after the first run; printed
separately). Peak memory is traced with tracemalloc (numpy allocations, which is where both
implementations keep their arrays) and cross-checked with the process RSS high-water mark.
allantools is a benchmark-only extra, not a dependency of the package.
"""
from __future__ import annotations

import argparse
import math
import resource
import sys
import textwrap
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ins.allan import allan_deviation, avar_sums, phase_from_rate  # noqa: E402

FS = 100.0
N_DAY = 8_640_000
#: ../shared/data beside the checkout (the ocxo record and Stable32's tables); skipped if absent
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
# NIST SP 1065 §12.1/12.2 (Riley): 9-point set and published ADEV (m = 1, 2), as tests/test_allan.py
NBS14_F = np.array([892.0, 809.0, 823.0, 798.0, 671.0, 644.0, 883.0, 903.0, 677.0])
NBS14_REF = {False: [91.22945, 115.8082], True: [91.22945, 85.95287]}


def log_m(n: int, k_target: int = 96, max_frac: float = 0.1) -> np.ndarray:
    """About ``k_target`` unique log-spaced averaging factors from 1 to max_frac·n."""
    hi = math.log10(max_frac * n)
    k = k_target
    while True:
        m = np.unique(np.round(np.logspace(0, hi, k)).astype(np.int64))
        if len(m) >= k_target or k > 4 * k_target:
            return m
        k += 1


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


CPU = {}


def traced(fn, key=None):
    """(result, wall s, traced peak MB); CPU seconds (all threads) go to CPU[key]: on a shared,
    loaded machine wall time inflates, CPU time much less."""
    tracemalloc.start()
    t = time.perf_counter()
    c = time.process_time()
    out = fn()
    wall = time.perf_counter() - t
    CPU[key] = time.process_time() - c
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return out, wall, peak / 1e6


def bench(n: int, with_allantools: bool, seed: int = 1) -> None:
    rng = np.random.default_rng(seed)
    y = 1e-3 * rng.standard_normal(n) + np.cumsum(rng.standard_normal(n)) * 1e-7 + 0.01
    axis_mb = y.nbytes / 1e6
    m = log_m(n)
    print(f"load average now: {' '.join(f'{v:.1f}' for v in __import__('os').getloadavg())} on {__import__('os').cpu_count()} cores")
    print(f"data: {n} samples ({n / FS / 3600:.3g} h at {FS:g} Hz), one axis = {axis_mb:.1f} MB; {len(m)} τ "
          f"from {m[0] / FS:g} s to {m[-1] / FS:g} s")
    t = time.perf_counter()
    avar_sums(phase_from_rate(y[:1000], 1 / FS), np.array([1, 2]))
    print(f"numba warm-up (compile or load from cache): {time.perf_counter() - t:.2f} s")

    r, wall, peak = traced(lambda: allan_deviation(y, 1 / FS, m), "ours")
    print(f"ours      : {wall:6.3f} s wall ({CPU['ours']:.3f} s CPU), peak traced {peak:7.1f} MB ({peak / axis_mb:.2f}× one axis), "
          f"RSS high-water {rss_mb():.0f} MB")
    if not with_allantools:
        return
    try:
        import allantools
    except ImportError:
        print("allantools not installed: skipped (pip install allantools, a benchmark-only extra)")
        return
    (taus, ad, _, ns), wall_a, peak_a = traced(
        lambda: allantools.oadev(y, rate=FS, data_type="freq", taus=m / FS), "at")
    print(f"allantools: {wall_a:6.3f} s wall ({CPU['at']:.3f} s CPU), peak traced {peak_a:7.1f} MB ({peak_a / axis_mb:.2f}× one axis)")
    same = np.array_equal(np.round(taus * FS).astype(np.int64), m)
    rel = np.max(np.abs(r.adev / ad - 1)) if same else float("nan")
    print(f"ratio     : {wall_a / wall:.1f}× faster by wall time ({CPU['at'] / CPU['ours']:.1f}× by CPU time), {peak_a / max(peak, 1e-9):.1f}× less memory; "
          f"max relative difference {rel:.2e} over {len(m)} τ (same τ list: {same})")


def bench_cli(n: int, tmp: Path, fmt: str) -> None:
    """Full 6-axis analysis of an n-sample record through the command."""
    from ins.imu_csv import write_imu_csv
    from ins.types import ImuBatch

    tmp.mkdir(parents=True, exist_ok=True)
    src = tmp / f"bench_{n}.{fmt}"
    if not src.exists():
        print(f"writing {src} ...", flush=True)
        rng = np.random.default_rng(5)
        t = 1e6 + np.arange(n) / FS
        b = ImuBatch.from_rates(t, 1e-3 * rng.standard_normal((n, 3)), 4e-3 * rng.standard_normal((n, 3)) - [0, 0, 9.8])
        if fmt == "csv":
            write_imu_csv(src, b)
        else:
            from ins.log import LogWriter

            with LogWriter(src) as w:
                for i in range(0, n, 100_000):
                    w.write_imu(b[i:i + 100_000])
        del b
    # In a child process, so that its RSS is its own (this process holds the generated data);
    # once untraced for the times, once under tracemalloc for the peak of numpy allocations.
    import subprocess

    child = textwrap.dedent(f"""
        import os, resource, sys, time, tracemalloc
        sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})
        t = time.perf_counter()
        from ins.cli.allan import main
        if {{trace}}:
            # the modules ins-allan imports in the background, loaded before tracing starts:
            # the traced peak is then the run's arrays, not module objects
            import scipy.optimize, scipy.special, matplotlib.figure, matplotlib.backends.backend_agg
            tracemalloc.start()
        rc = main([{str(src)!r}, "--out", {str(tmp / "out")!r}, "-q"])
        wall = time.perf_counter() - t
        peak = tracemalloc.get_traced_memory()[1] / 1e6 if {{trace}} else float("nan")
        ru = resource.getrusage(resource.RUSAGE_SELF)
        print(rc, wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss / 1024.0, peak)
    """)
    res = []
    for trace in (False, True):
        out = subprocess.run([sys.executable, "-c", child.replace("{trace}", str(trace))], capture_output=True,
                             text=True, env={**__import__("os").environ, "RERUN_ANALYTICS": "0"})
        if out.returncode:
            print(out.stderr[-2000:])
            return
        res.append([float(v) for v in out.stdout.split("\n")[-2].split()])
    (rc, wall, cpu, rss, _), (_, wall_t, _, _, peak) = res
    axis = n * 8 / 1e6
    size = src.stat().st_size / 1e9
    print(f"ins-allan 6 axes, {n} samples ({n / FS / 3600:.3g} h) from {fmt} ({size:.2f} GB): {wall:.2f} s wall "
          f"(imports included), {cpu:.2f} s CPU (all threads), rc {rc:g}; RSS high-water {rss:.0f} MB; "
          f"traced peak {peak:.1f} MB = {peak / axis:.2f}× one axis ({axis:.1f} MB) [traced run {wall_t:.1f} s]")


def bench_six(n: int, tmp: Path, chunk: int = 262_144) -> None:
    """The command's own path for a 6-axis record (spool, per-axis ADEV, fit) fed by a generator,
    so the source itself holds one chunk: what the analysis costs, readers aside."""
    import tempfile

    from ins.allan import CHANNELS, combine_sums, spool_imu, spool_parts, tau_grid
    from ins.noisefit import fit_noise
    from ins.types import ImuBatch

    def chunks():
        rng = np.random.default_rng(7)
        for i in range(0, n, chunk):
            k = min(chunk, n - i)
            t = 1e6 + (i + np.arange(k)) / FS
            yield ImuBatch(t_s=t, dt_s=np.full(k, 1 / FS), omega_ib_b_rps=1e-3 * rng.standard_normal((k, 3)),
                           f_ib_b_mps2=4e-3 * rng.standard_normal((k, 3)) - [0, 0, 9.8])

    tmp.mkdir(parents=True, exist_ok=True)
    work = tempfile.mkdtemp(dir=tmp)
    tracemalloc.start()
    t0 = time.perf_counter()
    sp = spool_imu(chunks(), work, "generator")
    t1 = time.perf_counter()
    c1 = time.process_time()
    m = tau_grid(sp.n, sp.tau0_s)
    for c in range(6):
        r = combine_sums(m, sp.tau0_s, spool_parts(sp, c, m), float(m[-1] * sp.tau0_s))
        fit_noise(r)
    t2 = time.perf_counter()
    c2 = time.process_time()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    for f in sp.files:
        Path(f).unlink()
    axis = n * 8 / 1e6
    print(f"6-axis analysis of {n} samples ({len(m)} τ): spool {t1 - t0:.2f} s (incl. generating the data), "
          f"ADEV + fit {t2 - t1:.2f} s wall ({c2 - c1:.2f} s CPU); peak traced {peak / 1e6:.1f} MB = {peak / 1e6 / axis:.2f}× one axis "
          f"({axis:.1f} MB; chunk {chunk * 7 * 8 / 1e6:.1f} MB)")


def references() -> None:
    """Print how our ADEV compares with Stable32 (ocxo record) and NIST SP 1065 (NBS14)."""
    ocxo = SHARED_DATA / "allan" / "ocxo"
    if (ocxo / "ocxo_frequency.txt").exists():
        y = (np.loadtxt(ocxo / "ocxo_frequency.txt", comments="#") - 1e7) / 1e7
        for table, overlapping in (("stable32_oadev_alltau.txt", True), ("stable32_adev_alltau.txt", False)):
            tab = np.loadtxt(ocxo / table, comments="#")
            r = allan_deviation(y, 1.0, tab[:, 0].astype(np.int64), overlapping=overlapping)
            # Stable32 prints 5 significant digits: ours rounded the same way
            rounded = np.array([float(f"{v:.4e}") for v in r.adev])
            same = int(np.sum(rounded == tab[:, 5]))
            print(f"Stable32 {'OADEV' if overlapping else 'ADEV '} ocxo: {same} of {len(tab)} τ equal to its 5 printed "
                  f"digits, term counts equal: {bool(np.array_equal(r.n_terms, tab[:, 2].astype(np.int64)))}")
    else:
        print(f"Stable32 comparison skipped: {ocxo} not present")
    for overlapping, ref in NBS14_REF.items():
        r = allan_deviation(NBS14_F, 1.0, np.array([1, 2]), overlapping=overlapping)
        print(f"NIST SP 1065 NBS14 {'overlapping' if overlapping else 'non-overlapping'}: max relative difference "
              f"{np.max(np.abs(r.adev / np.array(ref) - 1)):.1e} from the published 7 digits")


def study(seeds: int) -> None:
    """Scatter of the fitted N, B, K on the 24 h synthetic record of tests/test_allan_fit.py."""
    from ins.noisefit import fit_noise
    from ins.sim.imu_errors import flicker, random_walk, white

    d2r = math.pi / 180
    N, B, K = 5.8 * d2r / 60, 0.013 * d2r, 45.0 * d2r / 3600 / 60
    one = lambda v: np.array([v, 0.0, 0.0])  # noqa: E731
    errs = []
    for s in range(seeds):
        rng = np.random.default_rng(s)
        y = (white(N_DAY, FS, one(N), rng)[:, 0] + flicker(N_DAY, FS, one(B), rng)[:, 0]
             + random_walk(N_DAY, FS, one(K), rng)[:, 0])
        f = fit_noise(allan_deviation(y, 1 / FS))
        k = f.coef("rate_random_walk")
        errs.append((f.value[1] / N - 1, f.value[2] / B - 1))
        print(f"seed {s}: N {100 * errs[-1][0]:+.2f} %, B {100 * errs[-1][1]:+.1f} %, "
              f"K {'n.i.' if k is None else f'{k / K:.2f}×'}", flush=True)
    e = np.array(errs)
    print(f"over {seeds} seeds: N error max |{100 * np.abs(e[:, 0]).max():.2f}| %, "
          f"B error {100 * e[:, 1].min():+.1f} … {100 * e[:, 1].max():+.1f} % (rms {100 * np.sqrt((e[:, 1] ** 2).mean()):.1f} %)")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("-n", type=int, default=N_DAY, help="samples (default 8.64 M = 24 h at 100 Hz)")
    ap.add_argument("--no-allantools", action="store_true")
    ap.add_argument("--cli-only", action="store_true", help="with --cli: skip the one-axis benchmark")
    ap.add_argument("--cli", choices=("csv", "mcap"), help="also time the full 6-axis command on such a file")
    ap.add_argument("--tmp", default="/tmp/bench_allan", help="where --cli keeps its input file")
    ap.add_argument("--study", type=int, metavar="SEEDS", help="fit scatter over SEEDS seeds instead")
    ap.add_argument("--six", action="store_true", help="also time the 6-axis analysis path on generated chunks")
    ap.add_argument("--references-only", action="store_true", help="only the Stable32 and NBS14 comparisons")
    a = ap.parse_args()
    if a.study:
        study(a.study)
    elif a.references_only:
        references()
    else:
        if not a.cli_only:
            references()
        if not a.cli_only:
            bench(a.n, not a.no_allantools)
        if a.six:
            bench_six(a.n, Path(a.tmp))
        if a.cli:
            bench_cli(a.n, Path(a.tmp), a.cli)
