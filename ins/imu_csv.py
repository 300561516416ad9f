"""Reader of the project's IMU CSV format, and one entry point for CSV or MCAP IMU input.

Format: a header line ``t,gx,gy,gz,ax,ay,az`` (column order free, names exact), then one row per
sample: ``t`` in seconds, ``gx gy gz`` angular rate in rad/s, ``ax ay az`` specific force in m/s²,
all in the IMU's own axes. Lines starting with ``#`` and blank lines are skipped.

Every defect is reported with the file and the 1-based line number of the file (what an editor
shows), never as a traceback: an unknown or missing column, a row with the wrong number of
fields, a non-numeric field, NaN/inf, or time that does not increase.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ins.errors import InputError
from ins.types import ImuBatch

#: The columns the format defines, in the canonical order.
COLUMNS = ("t", "gx", "gy", "gz", "ax", "ay", "az")


def _parse_header(path: Path, line: str, lineno: int) -> list[int]:
    """Map the header's names to column positions; return the position of each of COLUMNS."""
    names = [c.strip() for c in line.strip().split(",")]
    unknown = [c for c in names if c not in COLUMNS]
    if unknown:
        raise InputError(f"{path}: line {lineno}: unknown column(s) {', '.join(repr(c) for c in unknown)}; "
                         f"the IMU CSV header is {','.join(COLUMNS)} (s, rad/s, m/s²)")
    dup = sorted({c for c in names if names.count(c) > 1})
    if dup:
        raise InputError(f"{path}: line {lineno}: duplicate column(s) {', '.join(dup)}")
    missing = [c for c in COLUMNS if c not in names]
    if missing:
        raise InputError(f"{path}: line {lineno}: missing column(s) {', '.join(missing)}; "
                         f"the IMU CSV header is {','.join(COLUMNS)} (s, rad/s, m/s²)")
    return [names.index(c) for c in COLUMNS]


def _parse_block(path: Path, lines: list[str], line_nos: list[int], order: list[int]) -> np.ndarray:
    """(n, 7) float array of data lines in COLUMNS order; InputError naming the bad line."""
    ncol = len(COLUMNS)
    try:
        # Fast path: the whole block at once; on any failure fall back to the row-by-row scan
        # that finds and names the offending line.
        arr = np.loadtxt(io.StringIO("\n".join(lines)), delimiter=",", dtype=np.float64, ndmin=2)
        if arr.shape[1] != ncol:
            raise ValueError
    except ValueError:
        arr = np.empty((len(lines), ncol))
        for k, s in enumerate(lines):
            fields = s.split(",")
            if len(fields) != ncol:
                raise InputError(f"{path}: line {line_nos[k]}: {len(fields)} fields, expected {ncol} "
                                 f"({','.join(COLUMNS)})") from None
            for j, f in enumerate(fields):
                try:
                    arr[k, j] = float(f)
                except ValueError:
                    raise InputError(f"{path}: line {line_nos[k]}: field {j + 1} is not a number: "
                                     f"{f.strip()!r}") from None
    arr = arr[:, order]
    _check_finite(path, arr, line_nos)
    return arr


def _check_finite(path: Path, arr: np.ndarray, line_nos) -> None:
    """InputError naming the first row of ``arr`` (COLUMNS order) with a NaN or infinite value."""
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        cols = [COLUMNS[j] for j in range(len(COLUMNS)) if not np.isfinite(arr[k, j])]
        raise InputError(f"{path}: line {line_nos[k]}: NaN or infinite value in {', '.join(cols)}; "
                         f"drop or repair the row")


def _data_lines(block: list[str], first_line: int) -> tuple[list[str], list[int]]:
    """The non-blank, non-comment lines of ``block`` and their 1-based file line numbers."""
    lines, nos = [], []
    for i, raw in enumerate(block, start=first_line):
        s = raw.strip()
        if s and not s.startswith("#"):
            lines.append(s)
            nos.append(i)
    return lines, nos


def _checked_batch(path: Path, arr: np.ndarray, block: list[str], first: int, prev_t: float | None,
                   prev_line: int) -> ImuBatch:
    """One block's samples (COLUMNS order) as an ImuBatch, checked finite with increasing time
    (continuing from ``prev_t``, the previous block's last time on its line ``prev_line``); on
    failure, name the line. The first block's first dt is its median spacing."""
    t = arr[:, 0]
    bad = ~np.isfinite(arr).all(axis=1)
    tt = t if prev_t is None else np.concatenate([[prev_t], t])
    d = np.diff(tt)
    nonmono = np.flatnonzero(~(d > 0))
    if bad.any() or nonmono.size:
        lines, nos = _data_lines(block, first)
        _check_finite(path, arr, nos)
        i = int(nonmono[0])
        k = i + 1 if prev_t is None else i  # index in this block of the offending sample
        what = "repeats" if d[i] == 0 else "goes backwards from"
        pl = nos[k - 1] if k >= 1 else prev_line
        raise InputError(f"{path}: line {nos[k]}: time t={float(tt[i + 1])!r} s {what} the previous row's "
                         f"t={float(tt[i])!r} s (line {pl}); time must increase")
    if prev_t is None:
        dt0 = float(np.median(d)) if len(d) else 0.0
        dt = np.diff(t, prepend=t[0] - dt0)
    else:
        dt = d
    return ImuBatch(t_s=t, dt_s=dt, omega_ib_b_rps=arr[:, 1:4], f_ib_b_mps2=arr[:, 4:7])


def _block_values(path: Path, block: list[str], first: int) -> np.ndarray:
    """(n, 7) values of a block's data lines in file column order (one numpy call when clean)."""
    import warnings

    ncol = len(COLUMNS)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data" for a comment-only block
            arr = np.loadtxt(block, delimiter=",", comments="#", dtype=np.float64, ndmin=2)
        if arr.size and arr.shape[1] != ncol:
            raise ValueError
    except ValueError:
        lines, nos = _data_lines(block, first)
        arr = _parse_block(path, lines, nos, list(range(ncol)))  # raises naming the line
    return arr


def _find_header(path: Path, block: list[str], first: int):
    """(column order, header line number, the rest of the block, its first line number), or
    None when the block has only blank and comment lines."""
    for j, raw in enumerate(block):
        s = raw.strip()
        if s and not s.startswith("#"):
            header_no = first + j
            return _parse_header(path, s, header_no), header_no, block[j + 1:], header_no + 1
    return None


def _last_data_line(block: list[str], first: int, default: int) -> int:
    """File line number of the block's last data line (``default`` if it has none)."""
    for j in range(len(block) - 1, -1, -1):
        s = block[j].strip()
        if s and not s.startswith("#"):
            return first + j
    return default


def iter_imu_csv(path: str | Path, chunk_rows: int = 200_000):
    """Stream an IMU CSV file as :class:`ImuBatch` chunks of about ``chunk_rows`` samples.

    Memory stays at one chunk whatever the file size (a 24 h, 100 Hz record is 8.64 M rows).
    Each chunk's ``dt_s`` continues from the previous chunk. Same checks and messages as
    :func:`read_imu_csv`. A clean block is parsed by numpy in one call; line numbers are worked
    out only when a block has something to report.
    """
    from itertools import islice

    path = Path(path)
    try:
        fh = open(path, "r", encoding="utf-8-sig", newline=None)
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}") from None
    order = None
    header_no = 0
    prev_t = None
    prev_line = 0
    n_rows = 0
    line0 = 1  # file line number of the block's first line
    try:
        while True:
            try:
                block = list(islice(fh, chunk_rows))
            except UnicodeDecodeError as e:
                raise InputError(f"{path}: byte {e.start} of a line: not UTF-8 text; expected a CSV with "
                                 f"header {','.join(COLUMNS)}") from None
            if not block:
                break
            first = line0
            line0 += len(block)
            if order is None:
                found = _find_header(path, block, first)
                if found is None:
                    continue
                order, header_no, block, first = found
            arr = _block_values(path, block, first)
            if arr.size == 0:
                continue
            batch = _checked_batch(path, arr[:, order], block, first, prev_t, prev_line)
            prev_t = float(batch.t_s[-1])
            prev_line = _last_data_line(block, first, prev_line)
            n_rows += len(batch)
            yield batch
        if order is None:
            raise InputError(f"{path}: empty file: no header {','.join(COLUMNS)}")
        if n_rows == 0:
            raise InputError(f"{path}: no data rows after the header (line {header_no})")
    finally:
        fh.close()


def read_imu_csv(path: str | Path) -> ImuBatch:
    """Read an IMU CSV file into an :class:`ImuBatch` (IMU axes, SI).

    ``dt_s`` is the spacing to the previous sample; the first sample gets the median spacing.
    Raises :class:`InputError` naming the file and line for any defect.
    """
    return ImuBatch.concat(list(iter_imu_csv(path)))


def write_imu_csv(path: str | Path, batch: ImuBatch) -> None:
    """Write an :class:`ImuBatch` in the IMU CSV format (round-trips through :func:`read_imu_csv`)."""
    data = np.column_stack([batch.t_s, batch.omega_ib_b_rps, batch.f_ib_b_mps2])
    np.savetxt(path, data, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.17g")


def load_imu_input(path: str | Path) -> ImuBatch:
    """Load IMU samples from a project MCAP log (``/imu`` topic) or an IMU CSV file.

    The kind is decided by the file's first bytes (MCAP magic ``\\x89MCAP``), not its name.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}") from None
    if head.startswith(b"\x89MCAP"):
        try:
            from ins.log import LogReader
        except ImportError as e:  # the log package not present in this checkout
            raise InputError(f"{path}: is an MCAP log but ins.log cannot be imported ({e})") from None
        batch = LogReader(path).imu()
        if len(batch) == 0:
            raise InputError(f"{path}: MCAP log has no /imu samples")
        return batch
    return read_imu_csv(path)
