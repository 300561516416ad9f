"""The one-line notice before a navigating call compiles its numba kernels (first run only).

The cache (:mod:`ins.kernel_cache`) is cold when a module of the navigator's package
(``ins.nav``) that holds cached kernels has no index file (``<module>.<function>-<line>.pyXY.nbi``)
in the cache directory: every navigating run compiles those, while kernels elsewhere (the CSV
writer, the log scanner) are compiled only by some commands and would call a warm cache cold. How long compiling takes depends on the machine, so the notice quotes what the last
cold run took here (kept beside the keyed cache directories), and gives a range before the first.
"""
from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

from ins.cli.common import logger

#: where the last cold run's duration is kept, in the cache's base directory
TIMING_FILE = "last-cold-run-s.txt"


def kernel_modules(package: str = "ins.nav") -> list[Path]:
    """Source files of the imported modules of ``package`` that hold cached kernels."""
    out = []
    for name, mod in list(sys.modules.items()):
        f = getattr(mod, "__file__", None)
        if not name.startswith(package + ".") or not f or not f.endswith(".py"):
            continue
        try:
            if "cache=True" in Path(f).read_text(encoding="utf-8"):
                out.append(Path(f))
        except OSError:
            continue
    return sorted(out)


def cold_modules(cache_dir: Path, sources: list[Path]) -> list[Path]:
    """The sources among ``sources`` with no index file under ``cache_dir``."""
    have = {p.name.split(".", 1)[0] for p in cache_dir.glob("*/*.nbi")}
    return [s for s in sources if s.stem not in have]


def _estimate(base: Path) -> str:
    try:
        s = float((base / TIMING_FILE).read_text().strip())
        return f"about {s:.0f} s"
    except (OSError, ValueError):
        return "a minute or more"


def notice_if_cold(what: str = "navigation") -> bool:
    """Log the notice if the kernel cache is cold for a navigating run; True if it was."""
    import ins
    import ins.nav.navigator  # noqa: F401  (the modules whose kernels a run compiles)

    cache = ins.KERNEL_CACHE_DIR
    cold = cache is not None and bool(cold_modules(Path(cache), kernel_modules()))
    if cold:
        logger().info(f"compiling {what} kernels (first run only, {_estimate(Path(cache).parent)})")
    return cold


@contextlib.contextmanager
def compile_notice(what: str = "navigation"):
    """Around the first navigating call of a command: the notice when the cache is cold, and
    the time the call took kept for the next cold run's notice."""
    import ins

    cold = notice_if_cold(what)
    t0 = time.monotonic()
    yield cold
    if cold:
        with contextlib.suppress(OSError):
            (Path(ins.KERNEL_CACHE_DIR).parent / TIMING_FILE).write_text(f"{time.monotonic() - t0:.1f}\n")
