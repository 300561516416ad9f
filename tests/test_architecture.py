"""The code's shape rules, checked on the source (ast), so that they hold after every change.

- no class over 300 lines, no function over 100 lines in ``ins/``, ``gnss/``, ``drivers/`` (numba
  kernels excepted: splitting a hot loop costs calls the compiler may not inline);
- no bare numeric index into a state vector (nominal ``nom``, covariance ``P``, error ``dx``, σ,
  kernel ``par``/``acc``/``io``/``inn``/``mem``) outside ``ins/nav/layout.py``: ``nom[13:16]`` must be
  ``nom[N_BG]``, ``P[8, 8]`` must be ``P[X_YAW, X_YAW]``.
"""
import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("ins", "gnss", "drivers")
MAX_CLASS, MAX_FUNC = 300, 100
#: names that hold state vectors (or their σ / covariance) wherever they appear
STATE_NAMES = {"nom", "noms", "P", "dx", "inn", "io", "par", "acc", "out_nom", "out_sig", "sigma", "sig", "mem",
               "a_nom", "b_nom"}


def _sources():
    for pkg in PACKAGES:
        yield from sorted((REPO / pkg).rglob("*.py"))


def _is_kernel(fn) -> bool:
    return any("njit" in ast.unparse(d) or "jit" == ast.unparse(d) for d in fn.decorator_list)


def _too_long():
    for p in _sources():
        for n in ast.walk(ast.parse(p.read_text())):
            size = (n.end_lineno or n.lineno) - n.lineno + 1 if hasattr(n, "lineno") else 0
            if isinstance(n, ast.ClassDef) and size > MAX_CLASS:
                yield f"{p.relative_to(REPO)}:{n.lineno} class {n.name} {size} lines"
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and size > MAX_FUNC and not _is_kernel(n):
                yield f"{p.relative_to(REPO)}:{n.lineno} def {n.name} {size} lines"


def _bare(e) -> bool:
    if isinstance(e, ast.UnaryOp) and isinstance(e.op, ast.USub):
        e = e.operand
    return isinstance(e, ast.Constant) and type(e.value) is int


def _bare_index(sl) -> bool:
    for e in (sl.elts if isinstance(sl, ast.Tuple) else [sl]):
        if isinstance(e, ast.Slice):
            # a slice from 0 (``[:k]``, ``[0:k]``) names no state element; its other bound must
            if (e.upper is not None and _bare(e.upper)) or (e.lower is not None and _bare(e.lower)
                                                            and e.lower.value != 0):
                return True
        elif _bare(e):
            return True
    return False


#: state arrays stacked over time: their first index is an epoch, not a state element
STACKED = {"noms", "out_nom", "out_sig", "sigma"}


def _bare_state_indices(tree):
    for n in ast.walk(tree):
        if isinstance(n, ast.Subscript):
            v = n.value
            name = v.id if isinstance(v, ast.Name) else v.attr if isinstance(v, ast.Attribute) else None
            if name not in STATE_NAMES:
                continue
            sl = n.slice
            if name in STACKED:
                if not isinstance(sl, ast.Tuple):
                    continue  # a row (epoch)
                sl = ast.Tuple(elts=sl.elts[1:])
            if _bare_index(sl):
                yield n


def test_no_class_or_function_too_long():
    assert list(_too_long()) == []


def test_no_bare_numeric_index_into_a_state_vector():
    hits = [f"{p.relative_to(REPO)}:{n.lineno}: {ast.unparse(n)}"
            for p in _sources() if p.name != "layout.py" for n in _bare_state_indices(ast.parse(p.read_text()))]
    assert hits == []


@pytest.mark.parametrize("code, caught", [("nom[13:16]", True), ("P[8, 8]", True), ("inn[i, 7]", True),
                                          ("nom[N_BG]", False), ("P[X_YAW, X_YAW]", False), ("sig[:k]", False),
                                          ("nom[N_VEL0 + 1]", False), ("C[0, 1]", False),
                                          ("sol.sigma[-1]", False), ("sol.sigma[:, 2]", True)])
def test_the_index_rule_catches_what_it_is_for(code, caught):
    assert bool(list(_bare_state_indices(ast.parse(code)))) is caught
