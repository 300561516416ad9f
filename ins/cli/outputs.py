"""Where the commands write: output directories and files, atomically, never mixed with stale ones.

A command's files are written into a staging directory inside ``--out`` and renamed into place
when the command has produced them all (a rename within one directory is atomic: a reader sees
the old file or the new one, never half of one). Files the command can write but did not this
time (``--no-plot``, a refused imu.yaml) are removed, so the directory never holds one run's
plot beside another run's numbers. A command that fails leaves the previous outputs as they were,
and a directory it created for them, still empty, is removed again. Files the command never
writes (another command's, the user's) are not touched.
"""
from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterable, Iterator

from ins.errors import FAILURE_HOOKS, SUCCESS_HOOKS, InputError

STAGING_PREFIX = ".ins-staging-"
#: output directories this process created (:func:`out_dir`): a failed command removes them if empty
_CREATED: set[Path] = set()


def remove_empty_created() -> None:
    """Remove the output directories this process created that are still empty (a failed
    command's: ``ins.errors.run_main`` calls this before it reports the failure)."""
    for p in sorted(_CREATED, key=lambda x: len(x.parts), reverse=True):
        if p.is_dir() and not any(p.iterdir()):
            p.rmdir()
        _CREATED.discard(p)


FAILURE_HOOKS.append(remove_empty_created)
SUCCESS_HOOKS.append(_CREATED.clear)  # a command that succeeded keeps what it created


def out_dir(path, opt: str = "--out") -> Path:
    """``path`` as an existing directory (created with its parents); one sentence if it names a
    file, sits under a file, or cannot be created."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{opt} {p}: is a file, not a directory (name a directory: it is created)")
    try:
        if not p.exists():
            missing = [q.resolve() for q in (p, *p.parents) if not q.exists()]
            p.mkdir(parents=True, exist_ok=True)
            _CREATED.update(missing)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"{opt} {p}: a parent of it is a file, not a directory") from None
    except OSError as e:
        raise InputError(f"{opt} {p}: cannot create the directory ({e.strerror or e})") from None
    return p


@contextlib.contextmanager
def staged_dir(path, names: Iterable[str], opt: str = "--out") -> Iterator[Path]:
    """Yield a staging directory for the files ``names`` of the output directory ``path``; on
    success move each one written into ``path`` and remove the stale ones not written."""
    out = out_dir(path, opt)
    stage = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
    try:
        yield stage
        written = {p.name for p in stage.iterdir()}
        for n in names:
            if n not in written:
                (out / n).unlink(missing_ok=True)
        for n in sorted(written):
            os.replace(stage / n, out / n)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


@contextlib.contextmanager
def atomic_file(path, opt: str = "--out", force: bool = True) -> Iterator[Path]:
    """Yield a temporary name beside ``path`` (same suffix); rename it to ``path`` on success,
    remove it on failure. With ``force=False`` an existing ``path`` is refused, not replaced."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{opt} {p}: is a directory, not a file")
    if not force and p.exists():
        raise InputError(f"{opt} {p}: exists; give --force to replace it")
    if not p.parent.is_dir():
        raise InputError(f"{opt} {p}: directory {p.parent} does not exist")
    tmp = p.with_name(f".{p.stem}.partial-{os.getpid()}{p.suffix}")
    try:
        yield tmp
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)


def same_file(a, b) -> bool:
    """``a`` and ``b`` name one existing file (an output must never replace an input)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False
