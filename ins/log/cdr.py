"""ROS 2 CDR codecs: a generic encoder of the project's own message definitions
(ins/log/schemas.py), the generic decoder of mcap-ros2-support's public
:class:`mcap_ros2.decoder.DecoderFactory` for any ros2msg schema (a foreign bag's too), and fast
fixed-layout codecs for the high-rate topics (/imu, /imu/meta) so recording at 819.2 Hz and
replaying 10⁵ samples stay cheap. Every encoder here produces the bytes mcap-ros2-support's
public :class:`mcap_ros2.writer.Writer` writes for the same message (tested), so any ROS 2
reader decodes them.

CDR (XCDR1, little endian): 4-byte encapsulation header 00 01 00 00, then fields aligned to
their size relative to the byte after the header (a nested message adds no alignment of its
own); a string is u32 length (with the NUL) + bytes + NUL; a sequence (``T[]``, ``T[<=N]``) is a
u32 count then the elements, a fixed array (``T[N]``) the elements alone; an empty message is
one zero byte (the ``structure_needs_at_least_one_member`` of the ROS 2 IDL).
"""
from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable

import numpy as np
from mcap.records import Schema
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap_ros2.decoder import DecoderFactory

ENCAP = b"\x00\x01\x00\x00"

#: ROS 2 primitive type → struct code (``byte`` and ``char`` are octets in ROS 2)
PRIMITIVES = {"bool": "?", "byte": "B", "char": "B", "int8": "b", "uint8": "B", "int16": "h", "uint16": "H",
              "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q", "float32": "f", "float64": "d"}


@dataclass(frozen=True)
class FieldDef:
    """One field of a ros2msg definition. ``type`` is a primitive, ``string`` or ``pkg/Name``;
    ``array`` is None (scalar), −1 (sequence, ``bound`` its upper bound if any) or the fixed size."""
    name: str
    type: str
    array: int | None = None
    bound: int | None = None


_SECTION_SEP = re.compile(r"^={3,}\s*$", re.MULTILINE)
_CONSTANT = re.compile(r"^\s*\S+\s+\w+\s*=")
_FIELD = re.compile(r"^(?P<type>[A-Za-z][\w/]*)(?:<=\d+)?(?:\[(?P<le><=)?(?P<n>\d*)\])?\s+(?P<name>[A-Za-z]\w*)\s*(?P<rest>.*)$")


def _short(name: str) -> str:
    """"pkg/msg/Name" or "pkg/Name" → "pkg/Name"."""
    parts = name.split("/")
    return f"{parts[0]}/{parts[-1]}"


def parse_msgdef(schema_name: str, text: str) -> dict[str, tuple[FieldDef, ...]]:
    """The message types of a concatenated ros2msg definition (the text MCAP stores as a ROS 2
    schema: the main type, then ``====`` + ``MSG: pkg/Name`` sections of its dependencies), as
    "pkg/Name" → fields, constants left out. Field default values are not supported."""
    out: dict[str, tuple[FieldDef, ...]] = {}
    for k, sec in enumerate(_SECTION_SEP.split(text)):
        lines = [ln for ln in sec.splitlines() if ln.strip()]
        name = schema_name
        if lines and lines[0].strip().startswith("MSG:"):
            name = lines.pop(0).split(":", 1)[1].strip()
        elif k:
            raise ValueError(f"{schema_name}: definition section {k} has no MSG: line")
        pkg = name.split("/")[0]
        fields = []
        for ln in lines:
            if _CONSTANT.match(ln):
                continue
            ln = ln.split("#", 1)[0].strip()
            if not ln:
                continue
            m = _FIELD.match(ln)
            if m is None or m["rest"]:
                raise ValueError(f"{schema_name}: cannot encode the field {ln!r} (default values are not supported)")
            t = m["type"]
            if t == "wstring":
                raise ValueError(f"{schema_name}: wstring fields are not supported")
            if t not in PRIMITIVES and t != "string":
                t = _short(t) if "/" in t else f"{pkg}/{t}"  # a bare name: the same package
            if m["n"] is None and not m["le"]:
                arr, bound = None, None
            elif m["le"]:
                arr, bound = -1, int(m["n"])
            else:
                arr, bound = (int(m["n"]), None) if m["n"] else (-1, None)
            fields.append(FieldDef(m["name"], t, arr, bound))
        out[_short(name)] = tuple(fields)
    return out


def _pad(buf: bytearray, size: int) -> None:
    r = (len(buf) - 4) % size  # alignment counts from the byte after the encapsulation header
    if r:
        buf += bytes(size - r)


def _field(types: dict, f: FieldDef, built: dict) -> Callable[[bytearray, Any], None]:
    """The writer of one field's value (None: the type's zero, a fixed array of zeros, an empty
    sequence, as mcap-ros2-support writes a field left out)."""
    def count(n: int) -> None:
        if f.array >= 0 and n != f.array:
            raise ValueError(f"{f.name}: {n} elements for the fixed array {f.type}[{f.array}]")
        if f.bound is not None and n > f.bound:
            raise ValueError(f"{f.name}: {n} elements over the bound {f.type}[<={f.bound}]")

    def head(buf: bytearray, n: int) -> None:
        count(n)
        if f.array < 0:
            _pad(buf, 4)
            buf += struct.pack("<I", n)

    if f.type in PRIMITIVES:
        code = PRIMITIVES[f.type]
        size = struct.calcsize(code)
        conv = float if code in "fd" else bool if code == "?" else int
        if f.array is None:
            st = struct.Struct("<" + code)

            def scalar(buf, v):
                if size > 1:
                    _pad(buf, size)
                buf += st.pack(conv(0) if v is None else conv(v))
            return scalar

        def prim_array(buf, v):
            if v is None:
                v = [None] * max(f.array, 0)
            if code == "B" and isinstance(v, (bytes, bytearray, memoryview)):
                data = bytes(v)
            else:
                data = struct.pack(f"<{len(v)}{code}", *(conv(0) if x is None else conv(x) for x in v))
            head(buf, len(data) // size)
            if data and size > 1:
                _pad(buf, size)
            buf += data
        return prim_array

    if f.type == "string":
        def one(buf, v):
            b = ("" if v is None else str(v)).encode("utf-8")
            _pad(buf, 4)
            buf += struct.pack("<I", len(b) + 1)
            buf += b
            buf.append(0)
    else:
        if f.type not in types:
            raise ValueError(f"no definition of {f.type} (field {f.name}) in the schema")
        one = _message(types, f.type, built)
    if f.array is None:
        return one

    def array(buf, v):
        v = [None] * max(f.array, 0) if v is None else v
        head(buf, len(v))
        for x in v:
            one(buf, x)
    return array


def _get(msg: Any, name: str) -> Any:
    """A field of a dict or an object (None when absent)."""
    if isinstance(msg, dict):
        return msg.get(name)
    return getattr(msg, name, None)


def _message(types: dict, name: str, built: dict) -> Callable[[bytearray, Any], None]:
    if name in built:
        return built[name]
    writers = [(f.name, _field(types, f, built)) for f in types[name]]

    def write(buf, msg):
        msg = msg or {}
        if not writers:
            buf.append(0)
        for fname, w in writers:
            w(buf, _get(msg, fname))
    built[name] = write
    return write


@lru_cache(maxsize=None)
def encoder(schema_name: str, msgdef: str) -> Callable[[Any], bytes]:
    """CDR encoder of dict (or object) messages of a ros2msg schema, cached per schema; a field
    left out is written as its type's zero. Raises ValueError for a fixed array of the wrong
    length (mcap-ros2-support would pad or cut it silently)."""
    types = parse_msgdef(schema_name, msgdef)
    top = _message(types, _short(schema_name), {})

    def encode(msg: Any) -> bytes:
        buf = bytearray(ENCAP)
        top(buf, msg)
        return bytes(buf)
    return encode


@lru_cache(maxsize=None)
def decoder(schema_name: str, msgdef: str) -> Callable[[bytes], Any]:
    """Generic decoder of a ros2msg schema (mcap-ros2-support's DecoderFactory), cached per schema."""
    schema = Schema(id=1, name=schema_name, encoding=SchemaEncoding.ROS2, data=msgdef.encode())
    dec = DecoderFactory().decoder_for(MessageEncoding.CDR, schema)
    if dec is None:
        raise ValueError(f"no CDR decoder for the schema {schema_name}")
    return dec


def fixed_layout(fields) -> tuple[np.dtype, dict[str, Any]]:
    """The CDR of a message whose every field has a fixed size, as a numpy structured row, so
    that n messages are built at once (:func:`fixed_rows`). ``fields`` in schema order:
    ``(name, code, count)`` for ``count`` values of a numpy type code (``"<f8"``, ``"<u4"``,
    ``"i1"``…; a sequence's u32 count is one such field) or ``(name, "string", text)`` for a
    string constant to every row. Returns (dtype, the constant fields' values); padding fields
    (``_padK``) align each value to its size from the byte after the encapsulation header."""
    out: list[tuple] = [("_encap", "V4")]
    consts: dict[str, Any] = {"_encap": np.void(ENCAP)}
    pos = 0

    def align(size: int) -> None:
        nonlocal pos
        pad = (-pos) % size
        if pad:
            out.append((f"_pad{len(out)}", f"V{pad}"))
            pos += pad

    for name, code, arg in fields:
        if code != "string" and arg == 0:
            out.append((name, code, (0,)))  # an empty sequence's elements: no bytes, no alignment
            continue
        if code == "string":
            b = arg.encode() + b"\x00"
            align(4)
            out += [(name + "_len", "<u4"), (name, f"V{len(b)}")]
            consts[name + "_len"], consts[name] = len(b), np.void(b)
            pos += 4 + len(b)
        else:
            size = np.dtype(code).itemsize
            align(size)
            out.append((name, code) if arg == 1 else (name, code, (arg,)))
            pos += size * arg
    return np.dtype(out), consts


def fixed_rows(layout: tuple[np.dtype, dict[str, Any]], n: int, values: dict[str, Any]) -> list[bytes]:
    """n messages of a :func:`fixed_layout`: its constants, then ``values`` (field → (n,…) array
    or scalar), every field left out zero; one ``bytes`` per message."""
    dt, consts = layout
    a = np.zeros(n, dt)
    for k, v in consts.items():
        a[k] = v
    for k, v in values.items():
        a[k] = v
    b = a.tobytes()
    w = dt.itemsize
    return [b[i * w:(i + 1) * w] for i in range(n)]


def stamp_fields(ns: np.ndarray) -> dict[str, np.ndarray]:
    """builtin_interfaces/Time (``sec``, ``nsec``) of ROS times in ns."""
    sec, nsec = np.divmod(np.asarray(ns, dtype=np.int64), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def navsat_layout(frame_id: str):
    """sensor_msgs/NavSatFix (header, status, service, lat/lon/alt °/°/m, ENU covariance[9], its
    type) with ``frame_id``: :func:`ins.log.cdr.fixed_layout`."""
    return fixed_layout([("sec", "<i4", 1), ("nsec", "<u4", 1), ("fid", "string", frame_id), ("status", "i1", 1),
                         ("service", "<u2", 1), ("llh", "<f8", 3), ("cov", "<f8", 9), ("ctype", "u1", 1)])


def _header_prefix(frame_id: str) -> tuple[bytes, int]:
    """Bytes of frame_id's CDR string and the padding that aligns the next float64 to 8."""
    fid = frame_id.encode() + b"\x00"
    pos = 4 + 4 + 4 + len(fid)  # sec, nanosec, length, chars (offsets after the encapsulation header)
    pad = (-pos) % 8
    return struct.pack("<I", len(fid)) + fid + b"\x00" * pad, pos + pad


class ImuCodec:
    """sensor_msgs/Imu with unknown orientation (covariance[0] = −1, REP-145) and the noise
    densities' per-sample variances on the diagonals."""

    def __init__(self, frame_id: str = "imu"):
        self.frame_id = frame_id
        self._fid, self._off = _header_prefix(frame_id)
        self._tail = struct.Struct("<37d")

    def encode(self, sec: int, nsec: int, w: np.ndarray, f: np.ndarray, var_w: np.ndarray, var_f: np.ndarray) -> bytes:
        d = (0.0, 0.0, 0.0, 1.0, -1.0, 0, 0, 0, 0, 0, 0, 0, 0,
             w[0], w[1], w[2], var_w[0], 0.0, 0.0, 0.0, var_w[1], 0.0, 0.0, 0.0, var_w[2],
             f[0], f[1], f[2], var_f[0], 0.0, 0.0, 0.0, var_f[1], 0.0, 0.0, 0.0, var_f[2])
        return ENCAP + struct.pack("<iI", sec, nsec) + self._fid + self._tail.pack(*d)

    #: byte columns decode_cols needs: stamp (4..12) and angular_velocity / linear_acceleration,
    #: counted from the end so any frame_id length works.
    COLS = np.concatenate([np.arange(4, 12), np.arange(-24 * 8, -21 * 8), np.arange(-12 * 8, -9 * 8)])

    @staticmethod
    def decode_cols(buf: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Decode the (N, 56) columns gathered with :attr:`COLS`."""
        sec = buf[:, 0:4].copy().view("<i4").ravel().astype(np.int64)
        nsec = buf[:, 4:8].copy().view("<u4").ravel().astype(np.int64)
        v = buf[:, 8:56].copy().view("<f8")
        return sec * 1_000_000_000 + nsec, v[:, 0:3].copy(), v[:, 3:6].copy()

    @staticmethod
    def decode_rows(buf: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bulk decode of an (N, L) uint8 array of equal-length messages."""
        L = buf.shape[1]
        sec = buf[:, 4:8].copy().view("<i4").ravel().astype(np.int64)
        nsec = buf[:, 8:12].copy().view("<u4").ravel().astype(np.int64)
        vals = buf[:, L - 37 * 8:].copy().view("<f8")
        return sec * 1_000_000_000 + nsec, vals[:, 13:16].copy(), vals[:, 25:28].copy()

    @staticmethod
    def decode_many(datas: list[bytes]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stamp_ns (N,), omega (N,3), f (N,3)) from encoded messages of one frame_id layout."""
        n = len(datas)
        if n == 0:
            return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3))
        sizes = {len(d) for d in datas}
        if len(sizes) == 1:
            buf = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(n, -1)
            L = buf.shape[1]
            sec = buf[:, 4:8].copy().view("<i4").ravel().astype(np.int64)
            nsec = buf[:, 8:12].copy().view("<u4").ravel().astype(np.int64)
            vals = buf[:, L - 37 * 8:].copy().view("<f8")
        else:  # frame ids of different lengths: decode one by one
            sec = np.empty(n, np.int64)
            nsec = np.empty(n, np.int64)
            vals = np.empty((n, 37))
            for i, d in enumerate(datas):
                sec[i], nsec[i] = struct.unpack_from("<iI", d, 4)
                vals[i] = struct.unpack_from("<37d", d, len(d) - 37 * 8)
        return sec * 1_000_000_000 + nsec, vals[:, 13:16].copy(), vals[:, 25:28].copy()


class ImuMetaCodec:
    """ins_msgs/ImuMeta: header, t_gps_s, dt_s, device_time_s, seq (i64), temp_c[3], flags (u16)."""

    def __init__(self, frame_id: str = "imu"):
        self._fid, self._off = _header_prefix(frame_id)
        self._tail = struct.Struct("<dddq3dH")

    def encode(self, sec: int, nsec: int, t: float, dt: float, dev: float, seq: int, temp: np.ndarray, flags: int) -> bytes:
        return ENCAP + struct.pack("<iI", sec, nsec) + self._fid + self._tail.pack(
            t, dt, dev, seq, temp[0], temp[1], temp[2], flags)

    @staticmethod
    def decode_rows(buf: np.ndarray):
        """Bulk decode of an (N, L) uint8 array of equal-length messages."""
        L = buf.shape[1]
        s = L - 58
        blk = buf[:, s:s + 24].copy().view("<f8")
        seq = buf[:, s + 24:s + 32].copy().view("<i8").ravel()
        temp = buf[:, s + 32:s + 56].copy().view("<f8")
        flags = buf[:, s + 56:s + 58].copy().view("<u2").ravel()
        return blk[:, 0].copy(), blk[:, 1].copy(), blk[:, 2].copy(), seq, temp, flags

    @staticmethod
    def decode_many(datas: list[bytes]):
        """(t_gps_s, dt_s, device_time_s, seq, temp_c (N,3), flags) arrays."""
        n = len(datas)
        tail = struct.Struct("<dddq3dH")
        out_f = np.empty((n, 6))
        seq = np.empty(n, np.int64)
        flags = np.empty(n, np.uint16)
        sizes = {len(d) for d in datas}
        if n and len(sizes) == 1:
            buf = np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(n, -1)
            L = buf.shape[1]
            s = L - tail.size
            blk = buf[:, s:s + 24].copy().view("<f8")
            seq[:] = buf[:, s + 24:s + 32].copy().view("<i8").ravel()
            temp = buf[:, s + 32:s + 56].copy().view("<f8")
            flags[:] = buf[:, s + 56:s + 58].copy().view("<u2").ravel()
            return blk[:, 0].copy(), blk[:, 1].copy(), blk[:, 2].copy(), seq, temp, flags
        for i, d in enumerate(datas):
            t, dt, dev, sq, a, b, c, fl = tail.unpack_from(d, len(d) - tail.size)
            out_f[i] = (t, dt, dev, a, b, c)
            seq[i] = sq
            flags[i] = fl
        return out_f[:, 0].copy(), out_f[:, 1].copy(), out_f[:, 2].copy(), seq, out_f[:, 3:6].copy(), flags


class _Cursor:
    """Minimal CDR reader (little endian, alignment relative to the byte after the header)."""

    __slots__ = ("b", "o")

    def __init__(self, b: bytes):
        self.b = b
        self.o = 4

    def _align(self, n: int) -> None:
        r = (self.o - 4) % n
        if r:
            self.o += n - r

    def take(self, fmt: str, size: int, align: int):
        self._align(align)
        v = struct.unpack_from(fmt, self.b, self.o)
        self.o += size
        return v

    def string(self) -> str:
        (n,) = self.take("<I", 4, 4)
        s = self.b[self.o:self.o + n - 1].decode("utf-8", errors="replace")
        self.o += n
        return s


def decode_gnss_solution(data: bytes) -> dict:
    """ins_msgs/GnssSolution → dict of its fields, ~20× faster than the generic decoder (the
    layout is fixed: see ins/log/schemas.py; equality with the generic decoder is tested)."""
    c = _Cursor(data)
    c.take("<iI", 8, 4)
    c.string()
    (t,) = c.take("<d", 8, 8)
    (week,) = c.take("<i", 4, 4)
    tow, lat, lon, h, vn, ve, vd, ha, va, sa = c.take("<10d", 80, 8)
    fix_type, num_sv, valid, carrier, has_pc = c.take("<5B", 5, 1)
    pc = c.take("<9d", 72, 8)
    (has_vc,) = c.take("<B", 1, 1)
    vc = c.take("<9d", 72, 8)
    (dev,) = c.take("<d", 8, 8)
    src = c.string()
    # arrival_gps_s came later: a message of an older log ends after the source
    c._align(8)
    (arr,) = c.take("<d", 8, 8) if c.o + 8 <= len(c.b) else (math.nan,)
    return dict(t_gps_s=t, gps_week=week, tow_s=tow, latitude_rad=lat, longitude_rad=lon, height_m=h,
                v_ned_mps=(vn, ve, vd), h_acc_m=ha, v_acc_m=va, s_acc_mps=sa, fix_type=fix_type, num_sv=num_sv,
                valid=bool(valid), carrier=carrier, has_pos_cov=bool(has_pc), pos_cov_ned_m2=pc,
                has_vel_cov=bool(has_vc), vel_cov_ned_m2ps2=vc, device_time_s=dev, source=src, arrival_gps_s=arr)


#: ins_msgs/NavState: everything after the header is 31 float64 (t, lat, lon, h, v[3], rpy[3],
#: accel bias[3], gyro bias[3], sigma[15]), so the tail decodes in bulk.
NAV_STATE_TAIL_DOUBLES = 31


@lru_cache(maxsize=64)
def innovation_layout(kind: str, m: int):
    """ins_msgs/Innovation of one ``kind`` with m rows (z and s_diag both), empty frame_id: a
    :func:`fixed_layout`, the bytes of :func:`encode_innovation`."""
    return fixed_layout([("sec", "<i4", 1), ("nsec", "<u4", 1), ("fid", "string", ""), ("t", "<f8", 1),
                         ("kind", "string", kind), ("nz", "<u4", 1), ("z", "<f8", m), ("ns", "<u4", 1),
                         ("s", "<f8", m), ("nis", "<f8", 1), ("accepted", "?", 1)])


def encode_innovation(sec: int, nsec: int, t_s: float, kind: str, z, s_diag, nis: float, accepted: bool) -> bytes:
    """ins_msgs/Innovation with an empty frame_id, byte-identical to the generic encoder (tested);
    one row of :func:`innovation_layout` (ins.log.writer.encode_innovations builds many at once)."""
    z, s_diag = np.ravel(np.asarray(z, dtype=float)), np.ravel(np.asarray(s_diag, dtype=float))
    return fixed_rows(innovation_layout(kind, len(z)), 1, {"sec": sec, "nsec": nsec, "t": t_s, "nz": len(z), "z": z,
                                                            "ns": len(s_diag), "s": s_diag, "nis": nis,
                                                            "accepted": accepted})[0]
