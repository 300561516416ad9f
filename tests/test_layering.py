"""The package layering: ``gnss/`` and ``drivers/`` stand on the core ``ins`` modules alone,
and the live session does not reach into the replay.

Read from the source (ast), so an import inside a function counts as much as one at the top.
"""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CORE = {"ins", "ins.types", "ins.errors", "ins.config", "ins.framing", "ins.timebase"}


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in a file, wherever it stands; ``from ins import x``
    counts as ``ins.x`` (it may load a submodule)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
            out += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return out


def _outside_core(path: Path, root: Path = ROOT) -> list[str]:
    bad = []
    for line, mod in _imports(path):
        if mod.split(".")[0] != "ins":
            continue
        # "from ins.types import GnssFix" also yields "ins.types.GnssFix": judge the module
        if mod in CORE or any(mod.startswith(c + ".") for c in CORE - {"ins"}):
            continue
        bad.append(f"{path.relative_to(root)}:{line} imports {mod}")
    return bad


def _modules(*dirs: str) -> list[Path]:
    return sorted(p for d in dirs for p in (ROOT / d).rglob("*.py"))


def test_the_checker_sees_function_local_and_from_imports(tmp_path):
    # a checker that cannot fail would pass any tree: it must flag both kinds of import
    p = tmp_path / "m.py"
    p.write_text("from ins.types import GnssFix\n\ndef f():\n    from ins.log import LogReader\n"
                 "    import ins.sim.trajectory\n    from ins import viewer\n")
    bad = [b.split(" imports ")[1] for b in _outside_core(p, tmp_path)]
    assert bad == ["ins.log", "ins.log.LogReader", "ins.sim.trajectory", "ins.viewer"]


@pytest.mark.parametrize("path", _modules("gnss", "drivers"), ids=lambda p: str(p.relative_to(ROOT)))
def test_gnss_and_drivers_import_only_the_core(path):
    assert _outside_core(path) == []


def test_live_imports_nothing_from_replay():
    live = sorted((ROOT / "ins").glob("live*.py")) + sorted((ROOT / "ins").glob("live*/**/*.py"))
    assert live, "no ins/live* module found"
    bad = [f"{p.relative_to(ROOT)}:{line} imports {mod}" for p in live for line, mod in _imports(p)
           if mod == "ins.replay" or mod.startswith("ins.replay.")]
    assert bad == []


FIRST_PARTY = {"ins", "gnss", "drivers"}


def _private_third_party(path: Path, root: Path = ROOT) -> list[str]:
    """Imports of a private (underscore) module or name of a third-party package: ``import
    pkg._mod``, ``from pkg._mod import x``, ``from pkg import _x``. Such a module is no part of
    the package's API and may change in any release (mcap_ros2._dynamic was one)."""
    bad = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            mods = [(a.name, None) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            mods = [(node.module, a.name) for a in node.names]
        else:
            continue
        for mod, name in mods:
            top = mod.split(".")[0]
            if top in FIRST_PARTY or top in sys.stdlib_module_names or top == "__future__":
                continue
            parts = mod.split(".") + ([name] if name else [])
            if any(p.startswith("_") and not (p.startswith("__") and p.endswith("__")) for p in parts):
                bad.append(f"{path.relative_to(root)}:{node.lineno} imports {mod}{'.' + name if name else ''}")
    return bad


def test_the_private_import_checker_flags_each_form(tmp_path):
    p = tmp_path / "m.py"
    p.write_text("import numpy as np\nfrom mcap_ros2._dynamic import generate_dynamic\n\ndef f():\n"
                 "    import numba.core._x\n    from scipy.spatial import _rotation\n    from ins.log import _clean\n"
                 "    import _thread\n    from scipy import __version__\n")
    assert [b.split(" imports ")[1] for b in _private_third_party(p, tmp_path)] == [
        "mcap_ros2._dynamic.generate_dynamic", "numba.core._x", "scipy.spatial._rotation"]


@pytest.mark.parametrize("path", _modules("ins", "gnss", "drivers"), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_module_of_a_third_party_package_is_imported(path):
    assert _private_third_party(path) == []
