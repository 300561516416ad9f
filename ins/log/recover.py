"""Salvage a damaged log: copy every complete message (and schemas, channels, metadata) of a
cut or corrupt MCAP file into a new, properly finished one."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mcap.writer import CompressionType, Writer

from ins.errors import InputError
from ins.log.scan import index_file, iter_messages


@dataclass
class RecoverReport:
    messages: int
    per_topic: dict[str, int]
    damage_offset: int | None
    damage_reason: str
    complete: bool
    file_size: int


def check_output(broken: str | Path, fixed: str | Path, force: bool = False) -> None:
    """Refuse an output that would destroy a recording: the input itself, a complete log, or
    (without ``force``) any existing file; and one whose folder is missing."""
    b, f = Path(broken), Path(fixed)
    if f.exists() and b.exists() and (f.resolve() == b.resolve() or f.samefile(b)):
        raise InputError(f"{fixed}: is the input itself; recover writes a new file, give it another name")
    if f.is_dir():
        raise InputError(f"{fixed}: is a folder; give the recovered log a file name")
    if f.exists():
        try:
            complete = index_file(f.read_bytes()).complete
        except OSError as e:
            raise InputError(f"{fixed}: exists and cannot be read ({e.strerror}); not replaced") from None
        if complete:
            raise InputError(f"{fixed}: exists and is a complete log; recover never replaces one, give another name")
        if not force:
            raise InputError(f"{fixed}: exists; give another name, or add --force to replace it (it is no complete log)")
    if not f.resolve().parent.is_dir():
        raise InputError(f"{fixed}: no such folder {f.resolve().parent}")


def recover(broken: str | Path, fixed: str | Path, force: bool = False) -> RecoverReport:
    """Write ``fixed`` from everything readable in ``broken``; raise InputError if nothing is, or
    when ``fixed`` would destroy a recording (:func:`check_output`). The log is written under a
    temporary name beside ``fixed`` and renamed when finished: a failure leaves no half file."""
    check_output(broken, fixed, force)
    try:
        raw = Path(broken).read_bytes()
    except OSError as e:
        raise InputError(f"{broken}: cannot read ({e.strerror})") from None
    res = index_file(raw)
    if not res.channels and res.damage_offset == 0:
        raise InputError(f"{broken}: {res.damage_reason}; nothing to recover")
    tmp = Path(fixed).resolve().parent / f".{Path(fixed).name}.{os.getpid()}.part"
    try:
        with open(tmp, "wb") as f:
            n, per_topic = _copy(res, broken, f)
        os.replace(tmp, fixed)
    except OSError as e:
        raise InputError(f"{fixed}: cannot write ({e.strerror})") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return RecoverReport(n, per_topic, res.damage_offset, res.damage_reason, res.complete, len(raw))


def _copy(res, broken, f) -> tuple[int, dict[str, int]]:
    """Every readable record of an indexed file into a new MCAP on ``f``: (messages, per topic)."""
    per_topic: dict[str, int] = {}
    w = Writer(f, use_chunking=False, compression=CompressionType.NONE)
    w.start(profile=res.profile or "ros2", library=res.library or "ins-gnss recover")
    sid_map: dict[int, int] = {}
    for sid, s in sorted(res.schemas.items()):
        sid_map[sid] = w.register_schema(s.name, s.encoding, s.data)
    cid_map: dict[int, int] = {}
    for cid, c in sorted(res.channels.items()):
        cid_map[cid] = w.register_channel(c.topic, c.message_encoding, sid_map.get(c.schema_id, 0), c.metadata)
    for name, meta in res.metadata:
        w.add_metadata(name, meta)
    w.add_metadata("recovered", {"from": str(broken), "damage_offset": str(res.damage_offset),
                                 "damage_reason": res.damage_reason})
    n = 0
    for ch, log_ns, data in iter_messages(res):
        w.add_message(channel_id=cid_map[ch.id], log_time=log_ns, data=data, publish_time=log_ns, sequence=0)
        per_topic[ch.topic] = per_topic.get(ch.topic, 0) + 1
        n += 1
    w.finish()
    return n, per_topic
