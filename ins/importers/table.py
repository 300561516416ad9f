"""Numeric text tables (whitespace or comma separated) with errors that name file and line."""
from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from ins.errors import InputError


class DataWarning(UserWarning):
    """Input that was usable after skipping something (a cut line); the message says what."""


def read_table(path, ncols: tuple[int, ...], what: str) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``path`` with one of the allowed column counts → (values (N, c), 1-based line no.).

    Blank lines and lines starting with ``#``, ``%`` or ``//`` are skipped, and so is one header
    line of words before the first data row. A cut last line (fewer fields, or a number cut
    short so it does not parse) is dropped with a :class:`DataWarning`; any other bad row is an
    :class:`InputError` naming file, line and field. ``what`` describes the expected columns.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as e:
        raise InputError(f"{p}: cannot read: {e.strerror}") from None
    lines = text.splitlines()
    rows: list[list[float]] = []
    nos: list[int] = []
    width = None
    data_lines = [i for i, ln in enumerate(lines)
                  if ln.strip() and not ln.lstrip().startswith(("#", "%", "//"))]
    last = data_lines[-1] if data_lines else -1
    for i in data_lines:
        toks = lines[i].replace(",", " ").split()
        try:
            vals = [float(t) for t in toks]
        except ValueError:
            if not rows and not any(is_number(t) for t in toks):
                continue  # a header line of column names
            if i == last:
                warnings.warn(DataWarning(f"{p}: line {i + 1}: cut last line skipped"), stacklevel=3)
                break
            bad = next(j for j, t in enumerate(toks) if not is_number(t))
            raise InputError(f"{p}: line {i + 1}: field {bad + 1} = {toks[bad]!r} is not a number "
                             f"({what})") from None
        n = len(vals)
        if width is None:
            if n not in ncols:
                raise InputError(f"{p}: line {i + 1}: {n} columns, expected "
                                 f"{' or '.join(map(str, ncols))} ({what})")
            width = n
        elif n != width:
            if i == last and n < width:
                warnings.warn(DataWarning(f"{p}: line {i + 1}: cut last line skipped ({n} of "
                                          f"{width} fields)"), stacklevel=3)
                break
            raise InputError(f"{p}: line {i + 1}: {n} columns, expected {width} like the lines "
                             f"before ({what})")
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"{p}: line {i + 1}: a field is NaN or infinite ({what})")
        rows.append(vals)
        nos.append(i + 1)
    if not rows:
        raise InputError(f"{p}: no data rows ({what})")
    return np.asarray(rows, dtype=np.float64), np.asarray(nos, dtype=np.int64)


def is_number(text: str) -> bool:
    """True if ``text`` parses as a float (what the table readers accept in a field)."""
    try:
        float(text)
        return True
    except ValueError:
        return False


def unwrap_sow(sow: np.ndarray, path, line_no: np.ndarray) -> np.ndarray:
    """Seconds of week → seconds since the first row's week, across week rollovers; time that
    runs backwards otherwise is an error naming the line."""
    from gnss.gpstime import SECONDS_PER_WEEK

    d = np.diff(sow)
    roll = d < -SECONDS_PER_WEEK / 2
    t = sow + SECONDS_PER_WEEK * np.r_[0, np.cumsum(roll)]
    back = np.nonzero(np.diff(t) <= 0)[0]
    if len(back):
        j = back[0] + 1
        raise InputError(f"{Path(path)}: line {line_no[j]}: time {float(sow[j])!r} s does not increase "
                         f"(previous row, line {line_no[j - 1]}: {float(sow[j - 1])!r} s)")
    return t
