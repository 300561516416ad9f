"""The package layering: ``gnss/`` and ``drivers/`` stand on the core ``ins`` modules alone,
and the live session does not reach into the replay.

Read from the source (ast), so an import inside a function counts as much as one at the top.
"""
from __future__ import annotations

import ast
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
