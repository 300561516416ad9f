"""Fast path for numeric text tables: whole blocks of rows parsed by pyarrow's C++ CSV reader.

The reader here only *accepts* clean input; anything it is not sure of (a comment or blank
line inside the data, a short or long row, a field that is not a number, NaN) makes it return
None, and the caller's row-by-row reader, which names the offending line, takes over. So the
fast path changes speed, never results or messages.

Separators (runs of spaces, tabs, commas, a CR before the LF) are first normalized to single
spaces with numpy, because pyarrow's reader takes one one-character delimiter.
"""
from __future__ import annotations

import numpy as np

#: Bytes per parsed block: bounds the transient memory at a few times this.
BLOCK_BYTES = 8 << 20


def _normalize(chunk: bytes) -> bytes:
    """Every field separator run → one space; leading and trailing separators of a line dropped.
    ``chunk`` starts at a line start."""
    b = np.frombuffer(chunk, np.uint8)
    sep = (b == 32) | (b == 9) | (b == 44) | (b == 13)
    nl = b == 10
    drop = sep.copy()
    drop[:-1] &= sep[1:] | nl[1:]  # keep only the last byte of a run, and none before an LF
    b = np.where(sep, np.uint8(32), b)[~drop]
    sep = b == 32
    lead = np.empty_like(sep)
    lead[0] = sep[0]
    lead[1:] = sep[1:] & (b[:-1] == 10)  # the one byte left of a run at a line start
    return b[~lead].tobytes()


def _parse_block(text: bytes, width: int) -> np.ndarray | None:
    import pyarrow as pa
    import pyarrow.csv as pcsv

    names = [f"c{j}" for j in range(width)]
    try:
        tab = pcsv.read_csv(
            pa.py_buffer(text),
            read_options=pcsv.ReadOptions(column_names=names, block_size=BLOCK_BYTES + 1024),
            parse_options=pcsv.ParseOptions(delimiter=" ", quote_char=False, ignore_empty_lines=False),
            convert_options=pcsv.ConvertOptions(column_types={c: pa.float64() for c in names},
                                                strings_can_be_null=False))
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        return None
    if any(col.null_count for col in tab.columns):
        return None
    out = np.empty((tab.num_rows, width))
    for j, col in enumerate(tab.columns):
        out[:, j] = col.to_numpy()
    return out


def parse_rows(path, start: int, stop: int, width: int) -> np.ndarray | None:
    """(N, width) float64 of the bytes [start, stop) of the file ``path``: N complete
    LF-terminated lines of exactly ``width`` numbers each, or None when any line is not so (the
    caller then reads row by row). The file is read one block at a time, never whole."""
    parts = []
    with open(path, "rb") as fh:
        fh.seek(start)
        pos, carry = start, b""
        while pos < stop:
            raw = carry + fh.read(min(BLOCK_BYTES, stop - pos))
            pos += len(raw) - len(carry)
            end = raw.rfind(b"\n") + 1 if pos < stop else len(raw)
            if end == 0:  # a line longer than a block: not a numeric table
                return None
            chunk, carry = raw[:end], raw[end:]
            v = _parse_chunk(chunk, width)
            if v is None:
                return None
            parts.append(v)
        if carry:
            return None
    if not parts:
        return np.empty((0, width))
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _parse_chunk(chunk: bytes, width: int) -> np.ndarray | None:
    """The rows of whole lines ``chunk`` (ends with LF), or None if any is not clean."""
    if not chunk.endswith(b"\n"):
        return None
    hist = np.bincount(np.frombuffer(chunk, np.uint8), minlength=256)  # one pass over the bytes
    if hist[list(b"#%/\"")].any():
        return None
    n = int(hist[10])
    # Single spaces between fields and nowhere else (what most writers produce) need no
    # normalizing: pyarrow rejects a line with a field too many or too few (an empty field is
    # null), so exactly width-1 spaces per line leaves no room for a doubled or leading one.
    messy = hist[list(b"\t,\r")].any() or hist[32] != n * (width - 1)
    text = _normalize(chunk) if messy else chunk
    if messy and (text.count(b"\n") != n or b"\n\n" in text or text.startswith(b"\n")):
        return None  # a blank line: the row-by-row reader numbers the lines
    v = _parse_block(text, width)
    if v is None or len(v) != n or not np.isfinite(v).all():
        return None
    return v
