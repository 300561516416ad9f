"""The project's own CDR encoder (ins.log.cdr.encoder) writes, for every topic's definition, the
bytes mcap-ros2-support's public Writer writes for the same message, and its public decoder reads
them back: so a log stays readable by any ROS 2 CDR reader without the project reaching into a
private module of that package."""
import math
import zlib

import numpy as np
import pytest

from cdr_reference import reference_cdr
from ins.log import schemas as S
from ins.log.cdr import FieldDef, decoder, encoder, parse_msgdef

_INT_RANGE = {"int8": (-128, 127), "uint8": (0, 255), "byte": (0, 255), "char": (0, 255),
              "int16": (-2**15, 2**15 - 1), "uint16": (0, 2**16 - 1), "int32": (-2**31, 2**31 - 1),
              "uint32": (0, 2**32 - 1), "int64": (-2**63, 2**63 - 1), "uint64": (0, 2**64 - 1)}
_TEXT = ["", "ned", "gnss_antenna", "é→ü #=", "x" * 13]
_SPECIAL = [0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, 1.5e9]


def _value(types, t: str, rng):
    if t in types:
        return _random_message(types, t, rng)
    if t == "string":
        return _TEXT[rng.integers(len(_TEXT))]
    if t == "bool":
        return bool(rng.integers(2))
    if t in ("float32", "float64"):
        v = _SPECIAL[rng.integers(len(_SPECIAL))] if rng.random() < 0.2 else float(rng.normal(scale=1e3))
        return float(np.float32(v)) if t == "float32" else v
    lo, hi = _INT_RANGE[t]
    return int(rng.choice([lo, hi, 0, int(rng.integers(max(lo, -1000), min(hi, 1000)))]))


def _random_message(types, name: str, rng) -> dict:
    out = {}
    for f in types[name]:
        if f.array is None:
            out[f.name] = _value(types, f.type, rng)
            continue
        n = f.array if f.array >= 0 else int(rng.integers(0, 4))
        if f.type == "uint8" and f.array < 0 and rng.random() < 0.5:
            out[f.name] = rng.integers(0, 256, n).astype(np.uint8).tobytes()  # raw frames pass bytes
        else:
            out[f.name] = [_value(types, f.type, rng) for _ in range(n)]
    return out


SCHEMAS = sorted(set(S.TOPICS.values()))


@pytest.mark.parametrize("schema", SCHEMAS, ids=[s[0] for s in SCHEMAS])
def test_encoder_writes_what_mcap_ros2_writes(schema):
    """Seeded random messages of every schema (sequences of 0-3 elements, NaN/±inf/−0, the
    integer extremes, empty and non-ASCII strings), and a message with every field left out."""
    name, msgdef = schema
    types = parse_msgdef(name, msgdef)
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    msgs = [_random_message(types, name.replace("/msg/", "/"), rng) for _ in range(20)] + [{}]
    enc = encoder(name, msgdef)
    got = [enc(m) for m in msgs]
    assert got == reference_cdr(name, msgdef, msgs)
    dec = decoder(name, msgdef)
    for m, data in zip(msgs[:-1], got):
        back = dec(data)
        for k, v in m.items():
            if isinstance(v, (float, bool, int, str, bytes)) and not (isinstance(v, float) and math.isnan(v)):
                assert getattr(back, k) == v, k


def test_parser_reads_the_ros2msg_forms():
    text = ("# a comment line\nint32 A=5\nstring NAME=\"x#y\"\nstd_msgs/Header header\nfloat64[3] fixed\nint8[] seq\n"
            "uint16[<=4] bounded\nstring<=8 short\nPoint p  # same package\ngeometry_msgs/Point q\n"
            "================================================================================\n"
            "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
            "===\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
            "===\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n")
    types = parse_msgdef("geometry_msgs/msg/Probe", text)
    assert types["geometry_msgs/Probe"] == (
        FieldDef("header", "std_msgs/Header"), FieldDef("fixed", "float64", 3), FieldDef("seq", "int8", -1),
        FieldDef("bounded", "uint16", -1, 4), FieldDef("short", "string"), FieldDef("p", "geometry_msgs/Point"),
        FieldDef("q", "geometry_msgs/Point"))
    assert set(types) == {"geometry_msgs/Probe", "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Point"}
    msg = {"header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "f"}, "fixed": [1.0, 2.0, 3.0], "seq": [-1, 2],
           "bounded": [7], "short": "ab", "p": {"x": 1.0}, "q": {"z": -2.0}}
    assert encoder("geometry_msgs/msg/Probe", text)(msg) == reference_cdr("geometry_msgs/msg/Probe", text, [msg])[0]


def test_encoder_refuses_what_it_would_otherwise_write_wrong():
    """A fixed array of the wrong length or a sequence over its bound is an error (the reference
    writer pads or cuts it silently), and so is a field default value, which it does not read."""
    name, msgdef = S.TOPICS["/nav/fix"]
    with pytest.raises(ValueError, match="fixed array"):
        encoder(name, msgdef)({"position_covariance": [0.0] * 8})
    with pytest.raises(ValueError, match="bound"):
        encoder("p/msg/B", "int8[<=2] v\n")({"v": [1, 2, 3]})
    with pytest.raises(ValueError, match="default"):
        encoder("p/msg/D", "float64 x 1.5\n")
    assert encoder("p/msg/Empty", "")({}) == b"\x00\x01\x00\x00\x00"  # the one byte of an empty struct
