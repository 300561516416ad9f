"""Raw u-blox logs (UBX binary) into GNSS fixes, with the host receive time from an RTKLIB
``.tag`` file when there is one.

Decoding is :mod:`gnss.ubx_decode`'s: NAV-PVT, or a u-blox 6's NAV-SOL/POSLLH/VELNED/STATUS
set (u-blox 6 Receiver Description, "UBX-NAV"), per epoch; hAcc, vAcc and sAcc become the
fixes' accuracies, and a fix type below 3D or gnssFixOK false makes a fix unusable (kept in the
log, not fused). Heights are NAV-POSLLH's / NAV-PVT's ``height`` (above the ellipsoid), so no
geoid separation is needed.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gnss.ubx_decode import UbxEpochAssembler, decode_file
from gnss.ubx_framing import UbxFramer
from ins.errors import InputError
from ins.types import GnssFix


def host_time_of_bytes(tag: dict, end_offsets: np.ndarray) -> np.ndarray:
    """GPS time (s) at which the byte before each of ``end_offsets`` had been received: the
    first tag record whose file position reaches it (RTKLIB stream tags: tick ms since the
    start time, file position). NaN past the last record."""
    rec = tag["records"]
    k = np.searchsorted(rec[:, 1], end_offsets, side="left")
    t = np.full(len(end_offsets), np.nan)
    ok = k < len(rec)
    t[ok] = tag["start_gps_s"] + rec[k[ok], 0] * 1e-3
    return t


def read_ubx(ubx_path, tag_path=None) -> tuple[list[GnssFix], dict]:
    """The fixes of a UBX log and the decoder's counters; with ``tag_path`` each fix's
    ``device_time_s`` is its last message's receive time from the tag file."""
    if tag_path is None:
        return decode_file(ubx_path)
    from ins.importers.rtklib import read_tag

    tag = read_tag(tag_path)
    data = Path(ubx_path).read_bytes()
    framer = UbxFramer()
    frames = framer.feed(data)
    framer.flush()
    if not frames:
        raise InputError(f"{ubx_path}: no UBX frame found in its {len(data)} bytes")
    host = host_time_of_bytes(tag, np.array([f.offset + len(f.raw) for f in frames], np.int64))
    if not np.isfinite(host).any():
        raise InputError(f"{tag_path}: its records end at byte {int(tag['records'][-1, 1]) if len(tag['records']) else 0}, "
                         f"before the first UBX frame of {ubx_path}: not this log's tag file")
    asm = UbxEpochAssembler(source="ubx")
    fixes: list[GnssFix] = []
    for f, h in zip(frames, host):
        fixes += asm.feed(f, float(h) if math.isfinite(h) else math.nan)
    fixes += asm.finish()
    return fixes, {"framing": framer.stats.as_dict(), "decode": asm.stats.as_dict(), "frames": len(frames)}
