"""The bridge firmware as the MCU runs it: the AVR build of adis_bridge.ino (``make -C
drivers/firmware avr``) executed in simavr as an ATmega328P at 16 MHz, against the simulated
ADIS16354 of drivers/firmware/sim/adis_sim.c (SPI slave, data-ready at 819.2 Hz, UART capture).
The UART bytes go through the host decoder, drivers.adis16354.AdisDecoder."""
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from drivers.adis16354 import CMD_START, CMD_STOP, AdisDecoder, N_WORDS, encode_command, encode_read, encode_write

REPO = Path(__file__).resolve().parents[1]
FW = REPO / "drivers" / "firmware"
APT = "apt-get install gcc-avr avr-libc arduino-core-avr simavr libsimavr-dev"
NEEDED = {"avr-gcc": "gcc-avr", "avr-nm": "binutils-avr", "make": "make", "gcc": "gcc"}
FILES = {"/usr/share/arduino/hardware/arduino/avr/cores/arduino/Arduino.h": "arduino-core-avr",
         "/usr/lib/avr/include/avr/io.h": "avr-libc", "/usr/include/simavr/sim_avr.h": "libsimavr-dev"}
missing = sorted({p for t, p in NEEDED.items() if shutil.which(t) is None}
                 | {p for f, p in FILES.items() if not Path(f).exists()})
pytestmark = pytest.mark.skipif(bool(missing), reason=f"{', '.join(missing)} not installed: {APT}")

F_CPU = 16_000_000
SAMPLE_HZ = 819.2
SECONDS = 10
BAUD = 500_000
# what loop() does while no sample is pending: the cycles spent here are the headroom (the
# firmware's own UART driver is inlined into loop(), so main() and loop() are all of it)
IDLE_SYMBOLS = ("main", "loop")


def pattern(k, i):
    """adis_sim.c's pattern_word(): register i of sample k (12-bit registers: 0 and 7…10)."""
    mask = 0x0FFF if (i == 0 or i >= 7) else 0x3FFF
    return (k * 7 + i * 1000 + 123) & mask


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    build = tmp_path_factory.mktemp("fw_avr")
    r = subprocess.run(["make", "-C", str(FW), "sim", f"BUILD={build}"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    elf = build / "avr" / "adis_bridge.elf"
    nm = subprocess.run(["avr-nm", "-S", "-C", str(elf)], capture_output=True, text=True, check=True).stdout
    ranges, functions = [], []
    for line in nm.splitlines():
        parts = line.split(maxsplit=3)
        if len(parts) == 4 and parts[2] in "tTwW":
            functions.append((int(parts[0], 16), int(parts[1], 16), parts[3]))
        if len(parts) == 4 and parts[3] in IDLE_SYMBOLS:
            lo, size = int(parts[0], 16), int(parts[1], 16)
            ranges.append(f"{lo:x}:{lo + size:x}")
    assert len(ranges) == len(IDLE_SYMBOLS), nm
    out = build / "run"
    r = subprocess.run([str(build / "adis_sim"), str(elf), str(SECONDS), str(out), *ranges],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    info = json.loads(r.stdout.strip().splitlines()[-1])
    load = lambda ext: np.fromfile(str(out) + ext, dtype="<u8")  # noqa: E731
    return {"build": build, "elf": elf, "info": info, "uart": (Path(str(out) + ".uart")).read_bytes(), "uart_cycles": load(".uart_cycles"),
            "edges": load(".edges"), "busy": load(".busy"), "prof": load(".prof"), "functions": functions,
            "size": subprocess.run(
                ["avr-size", str(elf)], capture_output=True, text=True).stdout}


def test_every_sample_arrives_decoded(sim):
    info, edges = sim["info"], sim["edges"]
    n = int(round(SECONDS * SAMPLE_HZ))
    assert info["edges"] == len(edges) == n  # 8192 data-ready edges in 10 s of simulated time
    # the edges are where they should be: period 1/819.2 s to within the one cycle of rounding
    assert np.abs(np.diff(edges.astype(np.int64)) - F_CPU / SAMPLE_HZ).max() <= 1.0
    dec = AdisDecoder(nominal_rate_hz=SAMPLE_HZ)
    frames = dec.feed(sim["uart"])
    st = dec.stats
    # every byte the UART sent is part of a good frame: nothing lost, nothing garbled
    assert (st.crc_errors, st.length_errors, st.garbage_bytes, st.samples_lost, st.duplicates, st.restarts) == (0,) * 6
    assert len(frames) == n and len(sim["uart"]) == 36 * n
    seq = np.array([f.seq for f in frames])
    assert np.array_equal(seq, np.arange(n) % 65536)  # 819.2 frames/s, no sequence number lost
    words = np.array([f.words for f in frames], dtype=np.int64)
    want = np.array([[pattern(kk, i) for i in range(N_WORDS)] for kk in range(n)])
    alarm = (np.arange(n) % info["alarm_every"]) == info["alarm_every"] - 1
    # every register read once per sample, after its edge: ND on every word
    assert ((words & 0x8000) != 0).all()
    assert np.array_equal((words & 0x4000) != 0, np.repeat(alarm[:, None], N_WORDS, axis=1))
    assert np.array_equal(words & 0x3FFF, want), "words differ from the simulated sensor's pattern"
    assert np.array_equal(np.array([f.diag_stat for f in frames]), np.where(alarm, info["diag_pattern"], 0))
    # the bridge clock latched at the edge. Against the simulated edge time it lags by a
    # varying amount: micros() counts in 4 µs steps, and INT0 may wait behind the timer0 and
    # UART ISRs (about 100 cycles, 6 µs, each): at most 4 + 2 × 6 = 16 µs of spread
    clock = np.array([f.clock_us_unwrapped for f in frames], dtype=np.float64)
    lag = clock - edges * 1e6 / F_CPU
    assert np.ptp(lag) <= 16.0, f"clock latch spread {np.ptp(lag):.1f} µs"
    print(f"\nclock latch: {np.ptp(lag):.1f} µs spread (edge → micros(), the 4 µs tick included)")


def test_uart_rate_is_exact(sim):
    info, cyc = sim["info"], sim["uart_cycles"].astype(np.int64)
    # the divisor the firmware set: BAUD = f_osc / (8 (UBRR0 + 1)) with U2X0 (ATmega328P
    # datasheet, baud-rate equations): 500 000 exactly, 0.0 % error
    baud = F_CPU / ((8 if info["u2x0"] else 16) * (info["ubrr0"] + 1))
    assert baud == BAUD
    # the bit time on the simulated line: bytes of a frame leave back to back, one word apart.
    # simavr's UART counts a parity slot in every word whether parity is on or not, so its word
    # is 11 bit times for 8N1 (on the wire it is 10)
    gaps = np.diff(cyc)
    word = np.median(gaps[gaps < 2 * 11 * F_CPU / BAUD])
    bit_s = word / 11 / F_CPU
    assert abs(1 / bit_s - BAUD) / BAUD < 1e-9  # an integer number of cycles: exact
    print(f"\nUART: UBRR0 = {info['ubrr0']}, U2X0 = {info['u2x0']}: {baud:.0f} baud, error "
          f"{(baud - BAUD) / BAUD:+.1%} (460 800 would be {(BAUD - 460800) / 460800:+.1%}); "
          f"bit time {bit_s * 1e6:.3f} µs; frame budget 36 × 10 × 819.2 = 294 912 bit/s = "
          f"{294912 / baud:.0%} of the line")


def test_spi_timing_within_the_sensor_limits(sim):
    info = sim["info"]
    assert info["spi_bad_transfers"] == info["spi_stray_bytes"] == info["spi_bad_mode"] == 0
    n = len(sim["edges"])
    n_alarm = n // info["alarm_every"]
    # 12 transfers a sample (11 pipelined reads + the last answer), 2 more when DIAG_STAT is read
    assert info["spi_transfers"] == 12 * n + 2 * n_alarm
    assert info["sclk_hz"] == 1_000_000
    # the stall between transfers the firmware promises (its STALL_US, from the datasheet's
    # t_STALL ≥ 9 µs), measured from CS high to the next CS low
    assert info["min_stall_cycles"] / F_CPU >= 9e-6


def test_latency_and_headroom(sim):
    edges, cyc, busy = (sim[x].astype(np.int64) for x in ("edges", "uart_cycles", "busy"))
    n = len(edges)
    first = cyc[0::36][:n] - edges
    last = cyc[35::36][:n] - edges
    period = F_CPU / SAMPLE_HZ
    assert (first > 0).all() and (last < 2 * period).all()
    # the cycles busy in each frame period (the program counter outside the polling loop), the
    # last period cut short by the end of the run left out
    b = busy[:-1]
    headroom = 1 - b.max() / period
    # The accounting sees the real work: at least the SPI clocking and stalls of 12 transfers
    # (12 × (16 SCK periods at 1 MHz + the 10 µs STALL_US)), and never more than the period.
    # Whether the firmware keeps up is test_every_sample_arrives_decoded's sequence check.
    assert (b >= 12 * (16 + 10) * F_CPU // 1_000_000).all() and (b <= period + 1).all()
    # Headroom: no frame period more than 70 % busy. Keeping up in the simulator is not enough
    # on a board: a host command handled in the same period (two more SPI transfers and the
    # parser), a longer interrupt, or a sensor clock a little fast must not push a sample past
    # the next edge, and a bridge near 100 % loses samples at the first such event. 30 % of the
    # period (366 µs) covers several of them at once.
    assert b.max() <= 0.70 * period, f"worst frame period {b.max() / period:.1%} busy"
    to_us = 1e6 / F_CPU
    print(f"\n{sim['size'].strip()}\nsample → first UART byte: median {np.median(first) * to_us:.0f} µs, "
          f"max {first.max() * to_us:.0f} µs; → last byte written: median {np.median(last) * to_us:.0f} µs, "
          f"max {last.max() * to_us:.0f} µs (simavr's 11-bit word: on the wire 35 × 20 µs, not 35 × 22)\n"
          f"CPU busy per frame period: median {np.median(b):.0f}, max {b.max()} of {period:.0f} cycles "
          f"(headroom {1 - np.median(b) / period:.1%} median, {headroom:.1%} worst)")


def test_where_the_cycles_go(sim):
    """The harness's per-instruction profile, summed by function: it accounts for every cycle
    of the run from the first edge on, and the busy part of it is the .busy total."""
    prof, n = sim["prof"], len(sim["edges"])
    per_fn, idle = {}, 0
    for lo, size, name in sim["functions"]:
        c = int(prof[lo // 2:(lo + size) // 2].sum())
        if name in IDLE_SYMBOLS:
            idle += c
        elif c:
            per_fn[name] = per_fn.get(name, 0) + c
    other = int(prof.sum()) - idle - sum(per_fn.values())  # vector table jumps, libgcc stubs
    # the profile and the busy counter see the same cycles (the last, cut-short period included)
    assert abs(sum(per_fn.values()) + other - int(sim["busy"].sum())) <= 4 * n
    period = F_CPU / SAMPLE_HZ
    top = sorted(per_fn.items(), key=lambda kv: -kv[1])[:8]
    print("\nbusy cycles per frame period, by function: " + "; ".join(
        f"{name} {c / n:.0f} ({c / n / period:.1%})" for name, c in top) +
        f"; rest {(sum(per_fn.values()) - sum(c for _, c in top) + other) / n:.0f}; idle {idle / n:.0f}")


def test_host_commands(sim, tmp_path):
    """The receive path on the MCU: a write, a read, a stop and a start sent to the UART's
    receiver. The write becomes two SPI byte writes, the read is answered with what was written,
    nothing is sent while stopped, and the sequence after the start counts the edges that fell
    meanwhile."""
    t_write, t_read, t_stop, t_start, seconds = 60_000, 80_000, 100_000, 150_000, 0.25
    cmds = {t_write: encode_write(0x38, 0x0102), t_read: encode_read(0x38), t_stop: encode_command(CMD_STOP),
            t_start: encode_command(CMD_START)}
    out = tmp_path / "cmd"
    r = subprocess.run([str(sim["build"] / "adis_sim"), str(sim["elf"]), str(seconds), str(out),
                        *(f"rx@{t}={b.hex()}" for t, b in cmds.items())], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    info = json.loads(r.stdout.strip().splitlines()[-1])
    assert info["spi_writes"] == 2 and info["spi_bad_transfers"] == info["spi_stray_bytes"] == 0
    dec = AdisDecoder(nominal_rate_hz=SAMPLE_HZ)
    frames = dec.feed(Path(str(out) + ".uart").read_bytes())
    st = dec.stats
    assert (st.crc_errors, st.length_errors, st.garbage_bytes) == (0, 0, 0)
    assert [(a, v) for a, v, _ in dec.replies] == [(0x38, 0x0102)]
    seq = np.array([f.seq for f in frames])
    steps = np.diff(seq)
    assert (steps >= 1).all() and (steps > 1).sum() == 1  # one gap: the stop
    gap = int(steps.max()) - 1
    edge_us = lambda k: 20_000 + k * 1e6 / SAMPLE_HZ  # noqa: E731  (FIRST_EDGE_US of adis_sim.c)
    stopped = [k for k in range(int(seconds * SAMPLE_HZ)) if t_stop < edge_us(k) < t_start]
    # the 7-byte commands take 7 × 22 µs to arrive: an edge or two at each end may fall either way
    assert abs(gap - len(stopped)) <= 3, (gap, len(stopped))
    words = np.array([f.words for f in frames], dtype=np.int64) & 0x3FFF
    assert np.array_equal(words, [[pattern(int(k), i) for i in range(N_WORDS)] for k in seq])
    print(f"\nhost commands: write → {info['spi_writes']} SPI byte writes, read reply {list(dec.replies)[0][:2]}, "
          f"stop/start gap {gap} samples ({len(stopped)} edges fell while stopped)")
