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
    fast = _read_table_fast(p, ncols)
    if fast is not None:
        return fast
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


def _first_data_line(head: bytes) -> tuple[int, int, int] | None:
    """(byte offset, 1-based line number, field count) of the first data row in ``head`` (the
    file's first bytes), skipping what read_table skips: comments, blanks, one header line."""
    pos, line, header_seen = 0, 0, False
    while True:
        end = head.find(b"\n", pos)
        if end < 0:
            return None
        line += 1
        s = head[pos:end].strip()
        if s and not s.startswith((b"#", b"%", b"//")):
            toks = s.replace(b",", b" ").split()
            if all(is_number(t) for t in toks):
                return pos, line, len(toks)
            if header_seen or any(is_number(t) for t in toks):
                return None
            header_seen = True
        pos = end + 1


def _read_table_fast(p: Path, ncols: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray] | None:
    """read_table's result via the block parser (ins.importers.textnum), or None whenever the
    file has anything the row-by-row reader must judge or name (then it reads it)."""
    from ins.importers.textnum import parse_rows

    try:
        size = p.stat().st_size
        with open(p, "rb") as fh:
            head = fh.read(1 << 16)
            fh.seek(max(0, size - (1 << 16)))
            tail_pos = fh.tell()
            tail = fh.read()
    except OSError:
        return None
    first = _first_data_line(head)
    if first is None or first[2] not in ncols:
        return None
    start, line0, width = first
    cut = tail.rstrip()
    if b"\n" not in cut:
        return None
    last_start = tail_pos + cut.rfind(b"\n") + 1
    if last_start <= start:
        return None
    vals = parse_rows(p, start, last_start, width)
    if vals is None:
        return None
    last_line = line0 + len(vals)
    toks = cut[cut.rfind(b"\n") + 1:].replace(b",", b" ").split()
    if toks[0].startswith((b"#", b"%", b"//")):
        return None
    if len(toks) == width and all(is_number(t) for t in toks) and all(math.isfinite(float(t)) for t in toks):
        vals = np.vstack([vals, np.array([float(t) for t in toks])])
        last_line += 1
    elif all(is_number(t) for t in toks) and len(toks) < width:
        warnings.warn(DataWarning(f"{p}: line {last_line}: cut last line skipped ({len(toks)} of "
                                  f"{width} fields)"), stacklevel=4)
    elif any(not is_number(t) for t in toks) and len(toks) <= width:
        warnings.warn(DataWarning(f"{p}: line {last_line}: cut last line skipped"), stacklevel=4)
    else:
        return None
    return vals, np.arange(line0, line0 + len(vals), dtype=np.int64)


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
