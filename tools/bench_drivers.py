"""Decoder cost on this machine (prints figures; no pass/fail): ADIS16354 bridge frames and
LEA-6T UBX epochs, fed the way the live reader gets them (a port read every 20 ms).

    PYTHONPATH=. .venv/bin/python tools/bench_drivers.py [--seconds 60]

CPU time (process_time) is reported, so other load on the machine inflates it only a little.
"""
import argparse
import math
import time

import numpy as np

from drivers.adis16354 import AdisDecoder, counts_from_si, encode_frame, frames_to_batch
from gnss.ubx_decode import UbxEpochAssembler
from gnss.ubx_encode import LEA6_SET, encode_epoch
from gnss.ubx_framing import UbxFramer
from ins.config import resolve_profile
from ins.types import GnssFix


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="stream length to simulate (s)")
    args = ap.parse_args()
    prof = resolve_profile("adis16354", "imu")
    rate = 819.2
    n = int(args.seconds * rate)
    rng = np.random.default_rng(1)
    w = counts_from_si(rng.normal(0, 0.01, (n, 3)), rng.normal([0, 0, -9.8], 0.05, (n, 3)), 30.0, prof)
    stream = b"".join(encode_frame(i, int(round(i * 1e6 / rate)), w[i]) for i in range(n))
    chunk = int(0.02 * rate) * 36  # one 20 ms port read
    dec = AdisDecoder(prof)
    t0 = time.process_time()
    total = 0
    for k in range(0, len(stream), chunk):
        fr = dec.feed(stream[k : k + chunk], k / 36 / rate)
        total += len(frames_to_batch(fr, prof))
    cpu = time.process_time() - t0
    print(f"ADIS: {total} samples ({args.seconds:g} s at {rate} /s) decoded in {cpu:.3f} s CPU: "
          f"{cpu / total * 1e6:.1f} µs/sample, {100 * cpu / args.seconds:.2f} % of one core at 819.2 /s")

    epochs = int(args.seconds * 5)  # 5 Hz, the LEA-6T maximum
    fixes = [GnssFix(t_s=1.39e9 + i * 0.2, lat_rad=math.radians(53.45), lon_rad=math.radians(-2.24), h_m=80.0,
                     v_ned_mps=np.array([3.0, 1.0, 0.0]), h_acc_m=2.0, v_acc_m=3.0, s_acc_mps=0.2, num_sv=9)
             for i in range(epochs)]
    data = [encode_epoch(f) for f in fixes]
    fr, asm = UbxFramer(), UbxEpochAssembler(expected=LEA6_SET)
    t0 = time.process_time()
    got = 0
    for d in data:
        got += len(asm.feed_many(fr.feed(d)))
    cpu = time.process_time() - t0
    print(f"UBX: {got} LEA-6T epochs (5 messages each) framed+parsed+assembled in {cpu:.3f} s CPU: "
          f"{cpu / got * 1e3:.2f} ms/epoch, {100 * cpu / args.seconds:.2f} % of one core at 5 Hz")


if __name__ == "__main__":
    main()
