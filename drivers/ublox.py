"""u-blox receiver over a serial port: configuration (LEA-6T, protocol 13) and reading.

At start :meth:`UbloxReceiver.configure` sends, each answered by ACK-ACK or ACK-NAK (u-blox 6
protocol specification, "UBX Acknowledgement": every CFG message is acknowledged, within about
1 s), then polls MON-VER:

1. CFG-PRT for the port in use: UBX out only (NMEA off), UBX+NMEA in, same baud;
2. CFG-MSG rate 1 on that port for NAV-SOL, NAV-POSLLH, NAV-VELNED, NAV-STATUS, NAV-TIMEGPS
   (the u-blox 6 message set: a LEA-6T has no NAV-PVT);
3. CFG-RATE measRate = 1000/rate_hz ms, navRate 1, timeRef GPS (1 Hz default, at most 5 Hz);
4. MON-VER poll: software, hardware version and extensions, returned as the firmware string.

Bytes are read with our own ``read()`` loop and framed by :class:`gnss.ubx_framing.UbxFramer`:
pyubx2's ``UBXReader`` iterator ends at the first read timeout on a port. Navigation frames
that arrive while configuring are kept in :attr:`UbloxReceiver.pending` (nothing is lost), and
every raw byte read is offered to ``on_bytes`` (the logger's ``/gnss/ubx`` topic).
"""
from __future__ import annotations

import struct
import time

from gnss.ubx_framing import UbxFrame, UbxFramer, ubx_frame
from ins.errors import DeviceError, InputError

CLS_NAV, CLS_ACK, CLS_CFG, CLS_MON = 0x01, 0x05, 0x06, 0x0A
ID_ACK_NAK, ID_ACK_ACK = 0x00, 0x01
ID_CFG_PRT, ID_CFG_MSG, ID_CFG_RATE = 0x00, 0x01, 0x08
ID_MON_VER = 0x04

#: NAV messages a u-blox 6 is told to send (name → (class, id)).
NAV_SET = {
    "NAV-SOL": (0x01, 0x06),
    "NAV-POSLLH": (0x01, 0x02),
    "NAV-VELNED": (0x01, 0x12),
    "NAV-STATUS": (0x01, 0x03),
    "NAV-TIMEGPS": (0x01, 0x20),
}
#: CFG-PRT portID (u-blox 6: 0 I2C/DDC, 1 UART1, 2 UART2, 3 USB, 4 SPI).
PORT_UART1, PORT_USB = 1, 3
# CFG-PRT protocol masks: bit 0 UBX, bit 1 NMEA
PROTO_UBX, PROTO_NMEA = 0x01, 0x02
MODE_8N1 = 0x000008C0  # charLen 8 bit (bits 7:6 = 11), no parity (bits 11:9 = 100), 1 stop


def cfg_prt(port_id: int, baud: int, in_mask: int = PROTO_UBX | PROTO_NMEA, out_mask: int = PROTO_UBX) -> bytes:
    """CFG-PRT (20-byte payload). For USB/DDC/SPI the mode and baud fields are reserved (0)."""
    uart = port_id in (1, 2)
    payload = struct.pack("<BBHIIHHHH", port_id, 0, 0, MODE_8N1 if uart else 0, int(baud) if uart else 0,
                          in_mask, out_mask, 0, 0)
    return ubx_frame(CLS_CFG, ID_CFG_PRT, payload)


def cfg_msg(msg_class: int, msg_id: int, rate: int, port_id: int) -> bytes:
    """CFG-MSG with per-port rates (8-byte payload: I2C, UART1, UART2, USB, SPI, reserved)."""
    rates = [0] * 6
    rates[port_id] = rate
    return ubx_frame(CLS_CFG, ID_CFG_MSG, bytes((msg_class, msg_id, *rates)))


def cfg_rate(rate_hz: float) -> bytes:
    meas_ms = int(round(1000.0 / rate_hz))
    return ubx_frame(CLS_CFG, ID_CFG_RATE, struct.pack("<HHH", meas_ms, 1, 1))  # navRate 1, timeRef GPS


def mon_ver_poll() -> bytes:
    return ubx_frame(CLS_MON, ID_MON_VER)


def parse_mon_ver(payload: bytes) -> dict:
    """MON-VER: swVersion char[30], hwVersion char[10], then extensions of char[30]."""
    s = lambda b: b.split(b"\x00", 1)[0].decode("ascii", errors="replace").strip()  # noqa: E731
    sw = s(payload[:30])
    hw = s(payload[30:40])
    ext = [s(payload[i : i + 30]) for i in range(40, len(payload) - 29, 30)]
    ext = [e for e in ext if e]
    return {"sw_version": sw, "hw_version": hw, "extensions": ext,
            "firmware": "; ".join([f"SW {sw}", f"HW {hw}", *ext])}


def port_id_for(path: str) -> int:
    """u-blox port a host device path reaches: CDC-ACM devices are the receiver's USB port."""
    p = path.lower()
    return PORT_USB if ("acm" in p or "usbmodem" in p) else PORT_UART1


class UbloxReceiver:
    """A u-blox receiver on an open pyserial-like port (``read``, ``write``, ``in_waiting``)."""

    def __init__(self, serial_port, port_id: int | None = None, baud: int | None = None,
                 on_bytes=None, clock=time.monotonic, max_rate_hz: float = 5.0):
        self.port = serial_port
        self.name = getattr(serial_port, "port", None) or "u-blox receiver"
        self.port_id = port_id if port_id is not None else port_id_for(str(self.name))
        self.baud = int(baud or getattr(serial_port, "baudrate", 115200) or 115200)
        self.framer = UbxFramer()
        self.on_bytes = on_bytes
        self.clock = clock
        self.max_rate_hz = max_rate_hz
        self.pending: list[tuple[UbxFrame, float]] = []  # (frame, host receive time)
        self.firmware: str = ""

    # -- I/O
    def _write(self, data: bytes) -> None:
        try:
            self.port.write(data)
            if hasattr(self.port, "flush"):
                self.port.flush()
        except Exception as e:  # SerialException, OSError, a port closed under us
            raise DeviceError(f"{self.name}: write to the GNSS receiver failed ({e})") from None

    def _read_once(self) -> list[UbxFrame]:
        try:
            n = getattr(self.port, "in_waiting", 0) or 1
            data = self.port.read(max(1, min(int(n), 65536)))
        except Exception as e:
            raise DeviceError(f"{self.name}: read from the GNSS receiver failed ({e}); unplugged?") from None
        if not data:
            return []
        t = time.time()
        if self.on_bytes is not None:
            self.on_bytes(data, t)
        frames = self.framer.feed(data)
        return frames

    def read_frames(self) -> list[tuple[UbxFrame, float]]:
        """Frames kept while configuring, then what one read of the port completes, each with
        its host receive time (s, ``time.time()``)."""
        t = time.time()
        new = [(f, t) for f in self._read_once()]
        out, self.pending = self.pending + new, []
        return out

    def _await(self, want, timeout_s: float):
        """Read until ``want(frame)`` returns a value other than None, or the timeout; frames
        that do not answer are kept in :attr:`pending`."""
        t_end = self.clock() + timeout_s
        while self.clock() < t_end:
            t = time.time()
            for f in self._read_once():
                r = want(f)
                if r is not None:
                    return r
                self.pending.append((f, t))
        return None

    def send_cfg(self, frame: bytes, timeout_s: float = 1.0) -> str:
        """Send one CFG frame; return ``"ack"``, ``"nak"`` or ``"timeout"``."""
        cls, mid = frame[2], frame[3]

        def answer(f: UbxFrame):
            if f.msg_class == CLS_ACK and len(f.payload) >= 2 and (f.payload[0], f.payload[1]) == (cls, mid):
                return "ack" if f.msg_id == ID_ACK_ACK else "nak"
            return None

        self._write(frame)
        return self._await(answer, timeout_s) or "timeout"

    def poll_mon_ver(self, timeout_s: float = 1.0) -> dict | None:
        self._write(mon_ver_poll())
        return self._await(lambda f: parse_mon_ver(f.payload) if (f.msg_class, f.msg_id) == (CLS_MON, ID_MON_VER) else None,
                           timeout_s)

    def configure(self, rate_hz: float = 1.0, timeout_s: float = 1.0, messages: dict | None = None,
                  strict: bool = True) -> dict:
        """Configure port, messages and rate; poll MON-VER. Returns ``{"acks": [...], "naks":
        [...], "timeouts": [...], "firmware": str, "mon_ver": dict|None}``.

        With ``strict`` a NAK or a missing answer raises :class:`DeviceError` naming the
        messages; a receiver that answers nothing at all always does."""
        if not (0.0 < rate_hz <= self.max_rate_hz):
            raise InputError(f"GNSS rate {rate_hz:g} Hz is outside 0 < rate ≤ {self.max_rate_hz:g} Hz (LEA-6T limit)")
        messages = NAV_SET if messages is None else messages
        steps = [("CFG-PRT", cfg_prt(self.port_id, self.baud))]
        steps += [(f"CFG-MSG {name}", cfg_msg(c, i, 1, self.port_id)) for name, (c, i) in messages.items()]
        steps.append((f"CFG-RATE {rate_hz:g} Hz", cfg_rate(rate_hz)))
        result = {"acks": [], "naks": [], "timeouts": [], "firmware": "", "mon_ver": None}
        for label, frame in steps:
            r = self.send_cfg(frame, timeout_s)
            result[{"ack": "acks", "nak": "naks", "timeout": "timeouts"}[r]].append(label)
        mv = self.poll_mon_ver(timeout_s)
        if mv is not None:
            result["mon_ver"] = mv
            result["firmware"] = self.firmware = mv["firmware"]
        if not result["acks"] and not result["naks"] and mv is None:
            raise DeviceError(f"{self.name}: no UBX answer from the GNSS receiver within {timeout_s:g} s per "
                              f"message: wrong port or baud ({self.baud}), or not a u-blox receiver")
        if strict and (result["naks"] or result["timeouts"]):
            bad = [f"{x} NAK" for x in result["naks"]] + [f"{x} no answer" for x in result["timeouts"]]
            raise DeviceError(f"{self.name}: GNSS receiver configuration failed: {', '.join(bad)}")
        return result
