"""u-blox driver: configure a LEA-6T-like fake receiver on an os.openpty() pair, serial helper."""
import os
import threading
import time
import tty

import pytest

from drivers import serial_port
from drivers.ublox import NAV_SET, UbloxReceiver, cfg_msg, cfg_rate, parse_mon_ver, port_id_for
from gnss.ubx_encode import ack, encode_epoch, mon_ver, nak
from gnss.ubx_framing import UbxFramer
from ins.errors import DeviceError, InputError
from test_ubx_decode import T0, make_fix


class FakeReceiver(threading.Thread):
    """Reads UBX from the pty's controller side and answers like a LEA-6T: ACK-ACK (or ACK-NAK
    for the (class, id) pairs in ``nak_for``) for CFG, MON-VER for the poll, and a NAV epoch
    between answers so the driver must keep navigation frames apart from replies."""

    def __init__(self, fd, nak_for=(), silent=False, nak_msg_ids=()):
        super().__init__(daemon=True)
        self.fd, self.nak_for, self.silent, self.nak_msg_ids = fd, set(nak_for), silent, set(nak_msg_ids)
        self.received = []  # (class, id, payload)
        self.stop = threading.Event()
        self.t = T0

    def run(self):
        fr = UbxFramer()
        while not self.stop.is_set():
            try:
                data = os.read(self.fd, 4096)
            except OSError:
                return
            for f in fr.feed(data):
                self.received.append((f.msg_class, f.msg_id, f.payload))
                if self.silent:
                    continue
                out = encode_epoch(make_fix(self.t))
                self.t += 1.0
                if (f.msg_class, f.msg_id) == (0x0A, 0x04):
                    out += mon_ver("7.03 (45969)", "00040007", ["PROTVER 13.00", "FW 7.03"])
                elif f.msg_class == 0x06:
                    refuse = (f.msg_class, f.msg_id) in self.nak_for or (
                        f.msg_id == 0x01 and tuple(f.payload[:2]) in self.nak_msg_ids)
                    out += (nak if refuse else ack)(f.msg_class, f.msg_id)
                os.write(self.fd, out)


@pytest.fixture
def pty_pair():
    ctrl, follower = os.openpty()
    tty.setraw(follower)
    path = os.ttyname(follower)
    yield ctrl, path
    for fd in (ctrl, follower):
        try:
            os.close(fd)
        except OSError:
            pass


def test_configure_lea6t(pty_pair):
    ctrl, path = pty_pair
    fake = FakeReceiver(ctrl)
    fake.start()
    ser = serial_port.open_port(path, 115200, timeout_s=0.02)
    try:
        rx = UbloxReceiver(ser, port_id=3)
        res = rx.configure(rate_hz=5.0, timeout_s=1.0)
    finally:
        fake.stop.set()
        ser.close()
    assert res["acks"] == ["CFG-PRT"] + [f"CFG-MSG {n}" for n in NAV_SET] + ["CFG-RATE 5 Hz"]
    assert res["naks"] == [] and res["timeouts"] == []
    assert res["firmware"] == "SW 7.03 (45969); HW 00040007; PROTVER 13.00; FW 7.03"
    sent = fake.received
    # order and content on the wire: CFG-PRT for USB with UBX out only, 5 CFG-MSG, CFG-RATE 200 ms, MON-VER poll
    assert [(c, i) for c, i, _ in sent] == [(6, 0)] + [(6, 1)] * 5 + [(6, 8), (0x0A, 0x04)]
    prt = sent[0][2]
    assert prt[0] == 3 and int.from_bytes(prt[14:16], "little") == 0x01  # portID USB, outProtoMask UBX
    assert sent[6][2] == cfg_rate(5.0)[6:-2] and int.from_bytes(sent[6][2][:2], "little") == 200
    assert sent[1][2] == cfg_msg(1, 6, 1, 3)[6:-2] and sent[1][2][2 + 3] == 1  # rate 1 on USB only
    # the NAV epochs that came in between the answers are kept for the caller, none lost
    frames = [f for f, _t in rx.pending]
    assert len(frames) == 5 * len(sent) and all(f.msg_class == 0x01 for f in frames)


def test_nak_is_reported_and_strict_raises(pty_pair):
    ctrl, path = pty_pair
    fake = FakeReceiver(ctrl, nak_msg_ids={(0x01, 0x20)})  # refuses CFG-MSG NAV-TIMEGPS
    fake.start()
    ser = serial_port.open_port(path, 115200, timeout_s=0.02)
    try:
        res = UbloxReceiver(ser, port_id=3).configure(timeout_s=1.0, strict=False)
        assert res["naks"] == ["CFG-MSG NAV-TIMEGPS"] and len(res["acks"]) == 6
        with pytest.raises(DeviceError, match="CFG-MSG NAV-TIMEGPS NAK"):
            UbloxReceiver(ser, port_id=3).configure(timeout_s=1.0)
    finally:
        fake.stop.set()
        ser.close()


def test_silent_receiver_raises_naming_the_port(pty_pair):
    ctrl, path = pty_pair
    fake = FakeReceiver(ctrl, silent=True)
    fake.start()
    ser = serial_port.open_port(path, 115200, timeout_s=0.02)
    try:
        t = time.monotonic()
        with pytest.raises(DeviceError, match=path):
            UbloxReceiver(ser, port_id=3).configure(timeout_s=0.05)
        assert time.monotonic() - t < 2.0  # 8 messages × 50 ms timeouts, no hang
    finally:
        fake.stop.set()
        ser.close()


def test_rate_limits():
    with pytest.raises(InputError, match="5 Hz"):
        UbloxReceiver(object(), port_id=1).configure(rate_hz=10.0)
    with pytest.raises(InputError):
        UbloxReceiver(object(), port_id=1).configure(rate_hz=0.0)


def test_mon_ver_parse_and_port_ids():
    mv = parse_mon_ver(mon_ver("7.03 (45969)", "00040007", ["PROTVER 13.00"])[6:-2])
    assert mv["sw_version"] == "7.03 (45969)" and mv["hw_version"] == "00040007" and mv["extensions"] == ["PROTVER 13.00"]
    assert port_id_for("/dev/ttyACM0") == 3 and port_id_for("/dev/ttyUSB0") == 1


def test_open_missing_port_names_it(tmp_path):
    missing = str(tmp_path / "ttyUSB9")
    with pytest.raises(DeviceError, match="ttyUSB9.*cannot open"):
        serial_port.open_port(missing)


def test_read_after_close_is_a_device_error(pty_pair):
    ctrl, path = pty_pair
    ser = serial_port.open_port(path, timeout_s=0.01)
    ser.close()
    with pytest.raises(DeviceError, match="unplugged"):
        serial_port.read_some(ser, path)


def test_reopen_waits_for_the_device(tmp_path):
    """reopen() retries until the path exists (a USB device coming back), then returns."""
    ctrl, follower = os.openpty()
    target = os.ttyname(follower)
    link = tmp_path / "ttyACM7"
    threading.Timer(0.2, lambda: os.symlink(target, link)).start()
    t = time.monotonic()
    ser = serial_port.reopen(str(link), retry_s=0.05, give_up_s=5.0)
    assert 0.15 < time.monotonic() - t < 3.0
    ser.close()
    with pytest.raises(DeviceError):
        serial_port.reopen(str(tmp_path / "never"), retry_s=0.02, give_up_s=0.1)
    os.close(ctrl)
    os.close(follower)
