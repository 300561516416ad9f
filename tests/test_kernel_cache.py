"""numba's cache directory keyed by the sources (ins.kernel_cache), on a temporary source tree.

No kernel is compiled here: what is tested is which directory numba is pointed at."""
import os
import subprocess
import sys
from pathlib import Path

from ins import kernel_cache as kc

REPO = Path(__file__).resolve().parents[1]


def _tree(tmp_path):
    """A copy of two real sources of the project (a kernel file and a constants file)."""
    root = tmp_path / "src"
    for rel in ("ins/strapdown.py", "gnss/geodesy.py"):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes((REPO / rel).read_bytes())
    return root


def test_a_content_change_in_any_source_gives_a_new_directory(tmp_path):
    root = _tree(tmp_path)
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    d0 = kc.select_cache_dir(root, env)
    assert d0.parent == tmp_path / "cache" and d0.is_dir() and d0.name.startswith("ins-")
    assert kc.select_cache_dir(root, env) == d0  # same sources, same kernels
    # a callee's file (one byte of a constant) changes: a new directory, the old one kept
    p = root / "gnss" / "geodesy.py"
    p.write_text(p.read_text() + "\n_X = 1\n")
    d1 = kc.select_cache_dir(root, env)
    assert d1 != d0 and d1.is_dir() and d0.is_dir()
    # the key is the contents, not the mtime: touching a file (as a git checkout does) keeps it
    os.utime(p, ns=(0, 0))
    assert kc.select_cache_dir(root, env) == d1
    # back to the first contents (switching back to a branch) finds the first directory again
    p.write_bytes((REPO / "gnss" / "geodesy.py").read_bytes())
    assert kc.select_cache_dir(root, env) == d0
    # a new source file counts too, and files in __pycache__ do not
    (root / "ins" / "__pycache__").mkdir()
    (root / "ins" / "__pycache__" / "x.py").write_text("pass\n")
    assert kc.select_cache_dir(root, env) == d0
    (root / "ins" / "new.py").write_text("pass\n")
    assert kc.select_cache_dir(root, env) not in (d0, d1)


def test_an_inherited_keyed_directory_stands_for_its_base(tmp_path):
    # a child process inherits NUMBA_CACHE_DIR=<base>/ins-<key> from its parent: no nesting
    root = _tree(tmp_path)
    d = kc.select_cache_dir(root, {"NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    assert kc.select_cache_dir(root, {"NUMBA_CACHE_DIR": str(d)}) == d


def test_prune_keeps_the_newest_keyed_directories_only(tmp_path):
    base = tmp_path / "cache"
    other = base / "not-ours"
    other.mkdir(parents=True)
    dirs = []
    for i in range(7):
        d = base / f"ins-{i:016x}"
        d.mkdir()
        os.utime(d, ns=(i * 10**9, i * 10**9))
        dirs.append(d)
    gone = kc.prune(base, dirs[0], keep=3)
    # the current one (even though oldest) and the two most recently used others stay
    assert sorted(gone) == dirs[1:5]
    assert sorted(p for p in base.iterdir()) == [dirs[0], dirs[5], dirs[6], other]


def test_import_points_numba_at_the_keyed_directory_in_either_order(tmp_path):
    # numba reads NUMBA_CACHE_DIR when imported; ins must win whether numba came first or not
    env = {**os.environ, "PYTHONPATH": str(REPO), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    want = tmp_path / "cache" / f"ins-{kc.source_key(REPO)}"
    for first in ("import numba; import ins", "import ins; import numba"):
        code = f"{first}; from numba.core import config; print(config.CACHE_DIR)"
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        assert Path(out.stdout.strip()) == want, (first, out.stdout, out.stderr)


def test_the_optimisation_level_is_part_of_the_key_and_reaches_numba(tmp_path):
    # kernels compiled at another LLVM level are never loaded for this one, and numba compiles at
    # the project's level unless the user chose one (numba re-reads NUMBA_OPT when it compiles)
    root = tmp_path / "src"
    (root / "ins").mkdir(parents=True)
    (root / "ins" / "a.py").write_text("x = 1\n")
    assert kc.source_key(root, "1") != kc.source_key(root, "3")
    base = {"NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    assert kc.select_cache_dir(root, {**base, "NUMBA_OPT": "3"}) != kc.select_cache_dir(root, base)
    code = ("import ins, numba; from numba.core import config; numba.njit(lambda: 1)(); "
            "print(int(config.OPT))")
    for user, want in ((None, kc.OPT_LEVEL), ("2", "2")):
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_OPT"}
        env.update({"PYTHONPATH": str(REPO), "NUMBA_CACHE_DIR": str(tmp_path / "c2")})
        if user:
            env["NUMBA_OPT"] = user
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        assert out.stdout.strip() == want, (user, out.stdout, out.stderr)
