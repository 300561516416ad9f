"""Generate adis_frames.json: shared test vectors of the ADIS16354 bridge protocol.

Run from the repository root: ``PYTHONPATH=. .venv/bin/python tests/vectors/make_adis_vectors.py``.
The frames are built here with struct and binascii only (not with drivers/adis16354.py), and the
expected physical values from the datasheet scale factors written out below, so the vectors are
an independent check of both the Python decoder and the C firmware code
(drivers/firmware/test_adis_frame.c). One vector per line, so the C test can read it without a
JSON library.
"""
import binascii
import json
import random
import struct
from pathlib import Path

OUT = Path(__file__).with_name("adis_frames.json")
GYRO_DPS_PER_LSB = {75: 0.01832, 150: 0.03663, 300: 0.07326}  # datasheet Table 1
ACCEL_MG_PER_LSB = 0.4672
TEMP_C_PER_LSB, TEMP_OFFSET_C = 0.1453, 25.0
SUPPLY_MV_PER_LSB = 1.8315


def crc(b: bytes) -> int:
    return binascii.crc_hqx(b, 0xFFFF)


def frame(t: int, payload: bytes) -> bytes:
    body = bytes((t, len(payload))) + payload
    return b"\xa5\x5a" + body + struct.pack("<H", crc(body))


def data(seq, clock, words, diag=0):
    return frame(0x01, struct.pack("<HI11HH", seq & 0xFFFF, clock & 0xFFFFFFFF, *words, diag))


def w14(code, nd=True, ea=False):
    return (code & 0x3FFF) | (0x8000 if nd else 0) | (0x4000 if ea else 0)


def w12(code, nd=True, ea=False):
    return (code & 0x0FFF) | (0x8000 if nd else 0) | (0x4000 if ea else 0)


def sample(name, seq, clock, gyro, accel, temp, supply=2730, aux=0, nd=True, ea=False, diag=0, range_dps=300,
           flags=("NEW_DATA",)):
    words = [w12(supply, nd, ea)] + [w14(g, nd, ea) for g in gyro] + [w14(a, nd, ea) for a in accel] + \
            [w12(t, nd, ea) for t in temp] + [w12(aux, nd, ea)]
    raw = data(seq, clock, words, diag)
    return {"kind": "data", "name": name, "seq": seq, "clock_us": clock, "diag_stat": diag, "words": words,
            "range_dps": range_dps,
            "gyro_dps": [g * GYRO_DPS_PER_LSB[range_dps] for g in gyro],
            "accel_g": [a * ACCEL_MG_PER_LSB * 1e-3 for a in accel],
            "temp_c": [t * TEMP_C_PER_LSB + TEMP_OFFSET_C for t in temp],
            "supply_v": supply * SUPPLY_MV_PER_LSB * 1e-3,
            "flags": list(flags), "hex": raw.hex()}


def main():
    v = []
    for s in (b"123456789", b"", bytes([0x01, 0x1E]), bytes(range(32))):
        v.append({"kind": "crc", "data_hex": s.hex(), "crc": crc(s)})
    # at rest, z axis down: specific force -1 g on z (code -2140 = -0.99981 g); small rates;
    # temperatures around 25 °C
    v.append(sample("static", 1, 1221, [12, -3, 0], [5, -8, -2140], [34, 30, -7]))
    v.append(sample("negative_rates_hot", 2, 2442, [-1000, 2047, -4000], [-3000, 3000, 1], [2047, -2048, 0]))
    v.append(sample("gyro_saturated_300", 3, 3663, [4095, 0, 0], [0, 0, -2140], [0, 0, 0],
                    flags=("NEW_DATA", "SATURATED")))
    v.append(sample("accel_saturated_1g7", 4, 4884, [0, 0, 0], [0, 0, -3639], [0, 0, 0],
                    flags=("NEW_DATA", "SATURATED")))
    v.append(sample("code_limits", 5, 6105, [8191, -8192, 0], [8191, -8192, 0], [0, 0, 0],
                    flags=("NEW_DATA", "SATURATED")))
    v.append(sample("alarm", 6, 7326, [1, 1, 1], [0, 0, -2140], [0, 0, 0], ea=True, diag=0x0002,
                    flags=("NEW_DATA", "ALARM")))
    v.append(sample("stale_no_nd", 7, 8547, [1, 1, 1], [0, 0, -2140], [0, 0, 0], nd=False, flags=("REPEATED",)))
    v.append(sample("range_75", 8, 9768, [1000, -1000, 4093], [0, 0, -2140], [0, 0, 0], range_dps=75,
                    flags=("NEW_DATA", "SATURATED")))
    v.append(sample("clock_wrap", 65535, 0xFFFFFF00, [0, 0, 0], [0, 0, -2140], [0, 0, 0]))
    # command frames (host -> bridge) and a read reply
    for name, t, pl in (("write_smpl_prd_1", 0x81, struct.pack("<BH", 0x36, 0x0001)),
                        ("write_sens_avg_300dps_16taps", 0x81, struct.pack("<BH", 0x38, 0x0404)),
                        ("read_sens_avg", 0x82, bytes([0x38])),
                        ("stop", 0x83, b""), ("start", 0x84, b""),
                        ("reply_sens_avg", 0x02, struct.pack("<BH", 0x38, 0x0404))):
        v.append({"kind": "command", "name": name, "type": t, "payload_hex": pl.hex(), "hex": frame(t, pl).hex()})

    # streams: what the host parser must make of damaged input
    rnd = random.Random(5)
    good = [data(100 + i, 1221 * (100 + i), [w14(i)] * 11) for i in range(6)]
    reply = frame(0x02, struct.pack("<BH", 0x36, 0x0001))

    def stream(name, parts, frame_ids, frame_types, crc_errors, length_errors, garbage, lost):
        s = b"".join(parts)
        v.append({"kind": "stream", "name": name, "hex": s.hex(), "frame_ids": frame_ids, "frame_types": frame_types,
                  "crc_errors": crc_errors, "length_errors": length_errors, "garbage_bytes": garbage,
                  "samples_lost": lost})

    stream("clean", good, [100, 101, 102, 103, 104, 105], [1] * 6, 0, 0, 0, 0)
    flipped = bytearray(good[2]); flipped[20] ^= 0x10
    # the flipped frame: 1 CRC error; its 36 bytes are garbage (no sync inside), samples_lost 1
    stream("bit_flip", [good[0], good[1], bytes(flipped), good[3]], [100, 101, 103], [1] * 3, 1, 0, 36, 1)
    # frame 2 cut after 20 bytes: the parser takes frame 3's first 16 bytes as its tail, fails
    # the CRC, and finds frame 3's sync again
    stream("cut_frame", [good[0], good[1], good[2][:20], good[3], good[4]], [100, 101, 103, 104], [1] * 4, 1, 0, 20, 1)
    junk = bytes(rnd.randrange(256) for _ in range(50)).replace(b"\xa5", b"\x00")
    stream("leading_garbage", [junk, good[0], b"\xa5\x5a\x01", good[1]], [100, 101], [1, 1], 0, 1, 53, 0)
    stream("wrong_length", [good[0], b"\xa5\x5a\x01\x1f" + good[1][4:], good[2]], [100, 102], [1, 1], 0, 1, 36, 1)
    stream("reply_between", [good[0], reply, good[1]], [100, 0x36, 101], [1, 2, 1], 0, 0, 0, 0)
    stream("trailing_sync_half", [good[0], b"\x00\xa5"], [100], [1], 0, 0, 1, 0)
    OUT.write_text("{\n\"protocol\": \"ADIS16354 bridge v1\",\n\"vectors\": [\n" +
                   ",\n".join(json.dumps(x) for x in v) + "\n]\n}\n")
    print(f"wrote {len(v)} vectors to {OUT}")


if __name__ == "__main__":
    main()
