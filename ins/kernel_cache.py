"""numba's on-disk kernel cache, keyed by a hash of the project's sources.

numba validates a cached kernel (``cache=True``) against its own source file only. A kernel that
calls a kernel defined in another file, or reads a module-level constant from one (numba freezes
globals into the machine code at compile time), is therefore loaded stale after that other file
changes. Pointing numba's cache at ``<base>/ins-<key>``, where ``key`` hashes the contents of
every ``.py`` file of the packages that hold or feed compiled kernels, turns any source change into
a fresh cache directory; switching back to an earlier checkout finds its kernels again.

The key hashes file *contents*, not (path, size, mtime): a git checkout rewrites mtimes without
changing the code, which would throw away good kernels, and a same-size edit within the mtime
resolution would keep a stale one. (What the hashing costs per start: docs/navigation.md.)

The kernels are compiled at LLVM optimisation level :data:`OPT_LEVEL` (``NUMBA_OPT``, unless the
user set it): numba's default 3 spends about a third more compile time than 1 on these kernels
for no measurable run-time gain (scalar loops over 15×15 matrices; the Allan sums vectorize at
1 as well; level 0 is 80× slower there), and the bit-identical results (no fast-math, so no
reassociation at any level). The level is part of the key: kernels compiled at another level are
never loaded. (Figures: docs/navigation.md.)

``base`` is ``NUMBA_CACHE_DIR`` when set; otherwise ``ins/__pycache__/numba`` (in the tree, as
numba's own default ``__pycache__`` beside each source, so that each checkout prunes only its own
kernels), or the user cache directory when the tree is read-only. numba reads ``NUMBA_CACHE_DIR``
when it is imported and again at each compilation (``numba.core.config.reload_config``), and a
dispatcher takes its cache path when it is decorated; :func:`configure` therefore sets both the
environment and ``numba.core.config.CACHE_DIR`` (if numba is already imported) and must run before
any module with kernels is imported, which ``ins/__init__.py`` does.
"""
from __future__ import annotations

import hashlib
import os
import re
import sys
from pathlib import Path

#: top-level packages whose sources feed compiled kernels (kernels, or constants they freeze)
PACKAGES = ("ins", "gnss", "drivers")
#: keyed directories kept under one base: the current one and the most recently used others
KEEP = 4
#: LLVM optimisation level the kernels are compiled at when NUMBA_OPT is not set (module docstring)
OPT_LEVEL = "1"
_KEY_DIR = re.compile(r"ins-[0-9a-f]{16}")


def source_files(root: Path) -> list[Path]:
    """Every ``.py`` file under ``root/<package>`` for :data:`PACKAGES`, sorted, caches skipped."""
    out = []
    for pkg in PACKAGES:
        for d, subdirs, files in os.walk(root / pkg):
            subdirs[:] = [s for s in subdirs if s != "__pycache__" and not s.startswith(".")]
            out.extend(Path(d) / f for f in files if f.endswith(".py"))
    return sorted(out)


def source_key(root: Path, opt_level: str = OPT_LEVEL) -> str:
    """16 hex digits of SHA-1 over the optimisation level and each source's path relative to
    ``root`` and its bytes."""
    h = hashlib.sha1()
    h.update(f"opt={opt_level}\0".encode())
    for p in source_files(root):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def cache_base(root: Path, environ) -> Path:
    """The directory the keyed directories live in (see the module docstring).

    A ``NUMBA_CACHE_DIR`` that already names a keyed directory (set by :func:`configure` in a
    parent process and inherited) stands for its parent, so children do not nest keys."""
    env = environ.get("NUMBA_CACHE_DIR", "")
    if env:
        p = Path(env)
        return p.parent if _KEY_DIR.fullmatch(p.name) else p
    tree = root / "ins" / "__pycache__"
    if os.access(tree if tree.exists() else tree.parent, os.W_OK):
        return tree / "numba"
    return Path(environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "numba-ins"


def prune(base: Path, current: Path, keep: int = KEEP) -> list[Path]:
    """Remove keyed directories under ``base`` beyond the ``keep`` most recently used (by mtime;
    ``current`` always stays). Other entries of ``base`` are never touched. Returns those removed."""
    import shutil  # here, not at import: only a new key prunes, and every start imports this module
    dirs = [p for p in base.iterdir() if p.is_dir() and _KEY_DIR.fullmatch(p.name) and p != current]
    dirs.sort(key=lambda p: p.stat().st_mtime_ns, reverse=True)
    gone = dirs[max(keep - 1, 0):]
    for p in gone:
        shutil.rmtree(p, ignore_errors=True)
    return gone


def select_cache_dir(root: Path, environ) -> Path:
    """``<base>/ins-<key>``, created and marked as used now; older keys pruned when it is new."""
    base = cache_base(root, environ)
    d = base / f"ins-{source_key(root, environ.get('NUMBA_OPT', OPT_LEVEL))}"
    new = not d.exists()
    d.mkdir(parents=True, exist_ok=True)
    os.utime(d)
    if new:
        prune(base, d)
    return d


def configure(root: Path | None = None) -> Path | None:
    """Point numba's cache at the keyed directory for the sources under ``root`` (default: the
    checkout this package is in). Returns it, or None (numba left as it was) if it cannot be
    created: the cache is an optimisation, and import must not fail for it."""
    root = Path(__file__).resolve().parents[1] if root is None else root
    os.environ.setdefault("NUMBA_OPT", OPT_LEVEL)
    try:
        d = select_cache_dir(root, os.environ)
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(d)
    cfg = sys.modules.get("numba.core.config")
    if cfg is not None:  # numba imported first: it has read the environment already
        cfg.CACHE_DIR = str(d)  # (NUMBA_OPT it re-reads from the environment at each compilation)
    return d
