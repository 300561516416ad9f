"""Salvage a damaged log: copy every complete message (and schemas, channels, metadata) of a
cut or corrupt MCAP file into a new, properly finished one."""
from __future__ import annotations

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


def recover(broken: str | Path, fixed: str | Path) -> RecoverReport:
    """Write ``fixed`` from everything readable in ``broken``; raise InputError if nothing is."""
    try:
        raw = Path(broken).read_bytes()
    except OSError as e:
        raise InputError(f"{broken}: cannot read ({e.strerror})") from None
    res = index_file(raw)
    if not res.channels and res.damage_offset == 0:
        raise InputError(f"{broken}: {res.damage_reason}; nothing to recover")
    per_topic: dict[str, int] = {}
    with open(fixed, "wb") as f:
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
    return RecoverReport(n, per_topic, res.damage_offset, res.damage_reason, res.complete, len(raw))
