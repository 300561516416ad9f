"""Open a serial device with pyserial, with one clear :class:`DeviceError` naming the port.

A missing or unplugged USB device shows up as ``FileNotFoundError``, ``SerialException`` or
``OSError(EIO/ENXIO)`` depending on when it went away; callers see one error type and message.
:func:`reopen` retries until the device is back (the live reader uses it after an unplug).
"""
from __future__ import annotations

import time

import serial

from ins.errors import DeviceError


def open_port(port: str, baud: int = 115200, timeout_s: float = 0.05, exclusive: bool = True, **kw) -> serial.Serial:
    """Open ``port`` (a device path or a pyserial URL such as ``loop://``) in raw 8N1.

    ``timeout_s`` is the read timeout: reads return what arrived so far, never block longer.
    ``exclusive`` takes a POSIX lock so two programs cannot read one device (ignored by URLs).
    """
    try:
        if "://" in port:
            return serial.serial_for_url(port, baudrate=baud, timeout=timeout_s, **kw)
        return serial.Serial(port, baudrate=baud, timeout=timeout_s, exclusive=exclusive, **kw)
    except (serial.SerialException, OSError, ValueError) as e:
        reason = getattr(e, "strerror", None) or str(e)
        raise DeviceError(f"{port}: cannot open serial port ({reason}); is the device plugged in, "
                          f"and is the path right?") from None


def reopen(port: str, baud: int = 115200, timeout_s: float = 0.05, retry_s: float = 0.5,
           give_up_s: float | None = None, sleep=time.sleep, **kw) -> serial.Serial:
    """Try :func:`open_port` every ``retry_s`` until it succeeds (or ``give_up_s`` has passed,
    then re-raise the last :class:`DeviceError`)."""
    t0 = time.monotonic()
    while True:
        try:
            return open_port(port, baud, timeout_s, **kw)
        except DeviceError:
            if give_up_s is not None and time.monotonic() - t0 >= give_up_s:
                raise
            sleep(retry_s)


def read_some(ser, port_name: str | None = None, max_bytes: int = 65536) -> bytes:
    """Read what is waiting (at least one byte or the timeout). A vanished device raises
    :class:`DeviceError` naming the port, so callers can close and :func:`reopen`."""
    name = port_name or getattr(ser, "port", "serial port")
    try:
        n = ser.in_waiting
        return ser.read(min(max(int(n), 1), max_bytes))
    except (serial.SerialException, OSError, TypeError, AttributeError) as e:
        # pyserial raises TypeError/AttributeError from a port closed under it
        raise DeviceError(f"{name}: device read failed ({e}); it may have been unplugged") from None
