"""The block parser of numeric tables must give read_table's exact result, or step aside."""
import warnings

import numpy as np
import pytest

from ins.errors import InputError
from ins.importers import table
from ins.importers.table import read_table


def _slow(path, ncols):
    """read_table with the block parser disabled: the row-by-row reference."""
    orig = table._read_table_fast
    table._read_table_fast = lambda p, n: None
    try:
        return read_table(path, ncols, "test")
    finally:
        table._read_table_fast = orig


def _rows(n=500, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([1000 + np.arange(n) * 0.005, rng.normal(0, 1e-4, (n, 6))])


LAYOUTS = {
    "single space": lambda r: " ".join(f"{x:.12e}" for x in r),
    "padded": lambda r: "  " + "   ".join(f"{x:16.9f}" for x in r) + " ",
    "tabs": lambda r: "\t".join(repr(float(x)) for x in r),
    "comma space": lambda r: ", ".join(repr(float(x)) for x in r),
}


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("eol", ["\n", "\r\n"])
@pytest.mark.parametrize("ending", ["", "cut"])
def test_fast_equals_row_by_row(tmp_path, layout, eol, ending):
    rows = _rows()
    text = "# comment\nsow dthx dthy dthz dvx dvy dvz\n" + eol.join(LAYOUTS[layout](r) for r in rows) + eol
    if ending == "cut":
        text += "1002.5 1e-5 2e-5" + eol
    p = tmp_path / "imu.txt"
    p.write_text(text, newline="")
    with warnings.catch_warnings(record=True) as w1:
        warnings.simplefilter("always")
        fast = read_table(p, (7,), "test")
    with warnings.catch_warnings(record=True) as w2:
        warnings.simplefilter("always")
        slow = _slow(p, (7,))
    # Both parse each field with a correctly rounded decimal→binary conversion: bit equality.
    assert np.array_equal(fast[0], slow[0]) and np.array_equal(fast[1], slow[1])
    assert [str(w.message) for w in w1] == [str(w.message) for w in w2]
    assert len(fast[0]) == 500 and fast[1][0] == 3


def test_fast_path_steps_aside_on_defects(tmp_path):
    # A blank line, a comment and a bad field in the middle: the row-by-row reader takes over
    # and its message names the true line (blank lines count).
    lines = [" ".join(f"{x:.9e}" for x in r) for r in _rows(50)]
    lines[10] = ""
    lines[20] = "# mid comment"
    lines[30] = lines[30].replace("e", "x", 1)
    p = tmp_path / "imu.txt"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"line 31: field 1 = .1.000150000x\+03"):
        read_table(p, (7,), "test")


def test_fast_path_rejects_wrong_field_count(tmp_path):
    lines = [" ".join(f"{x:.9e}" for x in r) for r in _rows(50)]
    lines[25] += " 1.0"
    p = tmp_path / "imu.txt"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"line 26: 8 columns"):
        read_table(p, (7,), "test")
