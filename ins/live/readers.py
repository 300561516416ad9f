"""The serial readers of the live session: one thread per port that opens it, reads what is
waiting, stamps it with the host clock, decodes it and hands the result to the session; a
vanished port is reopened every ``retry_s`` (docs/live.md)."""
from __future__ import annotations

import math
import os
import threading
import time

import numpy as np

from drivers import adis16354 as adis
from drivers.serial_port import open_port, read_some
from gnss.ubx_decode import UbxEpochAssembler
from gnss.ubx_framing import UbxFramer
from ins.errors import DeviceError, InsError
from ins.live import imu_loss
from ins.live.config import PortState


class _Reader(threading.Thread):
    """Common open / read / reopen loop; subclasses decode."""

    def __init__(self, live, st: PortState, baud: int) -> None:  # live: the LiveSession
        super().__init__(name=f"reader-{st.name}", daemon=True)
        self.live = live
        self.st = st
        self.baud = baud
        self.ser = None

    def run(self) -> None:
        lost_at = math.nan
        first = True
        while not self.live.stopping.is_set():
            try:
                self.ser = open_port(self.st.path, self.baud, timeout_s=0.02)
            except DeviceError as e:
                self.st.error = str(e)
                if first and not self._may_still_appear():
                    self.live.fail(e)
                    return
                self.live.stopping.wait(self.live.cfg.retry_s)
                continue
            now = self.live.clock.now()
            if not first:
                self.st.reconnects += 1
                gap = now - lost_at
                self.st.lost_s += gap
                # stamped at the return; the gap [lost, back] is its text and the port_lost event
                self.live.post("event", ("reconnect", f"{self.st.name} port {self.st.path} back after {gap:.1f} s",
                                         "warning", now, now))
            try:
                self.connected(first)
                self.st.connected = True
                self.st.lost_host_s = math.nan
                self.st.error = ""
                first = False
                while not self.live.stopping.is_set():
                    data = read_some(self.ser, self.st.path)
                    if data:
                        t = self.live.clock.now()
                        self.st.last_data_host_s = t
                        self.handle(data, t)
                self.stopping()
            except DeviceError as e:
                if first:
                    self.live.fail(e)
                    return
                self.st.connected = False
                self.st.error = str(e)
                lost_at = self.live.clock.now()
                self.st.lost_host_s = lost_at
                self.vanished(lost_at)
                self.live.post("event", ("port_lost", f"{self.st.name} port {self.st.path} lost ({e}); "
                                         "reopening every {:.1f} s".format(self.live.cfg.retry_s), "warning",
                                         lost_at, lost_at))
            except InsError as e:
                self.live.fail(e)
                return
            finally:
                try:
                    self.ser.close()
                except Exception:
                    pass
                self.ser = None

    def _may_still_appear(self) -> bool:
        """A port missing at the start is waited for ``port_wait_s`` from the session's start:
        an emulator started just before (``ins-emulate ... &``) makes its links a moment later."""
        path = self.st.path
        return "://" not in path and not os.path.exists(path) and \
            self.live.clock.now() - self.live.t_created < self.live.cfg.port_wait_s

    def connected(self, first: bool) -> None: ...

    def vanished(self, host_t: float) -> None: ...

    def handle(self, data: bytes, host_t: float) -> None: ...

    def stopping(self) -> None: ...


class ImuReader(_Reader):
    def __init__(self, live, st, baud):
        super().__init__(live, st, baud)
        self.profile = live.cfg.imu_profile
        self.decoder = adis.AdisDecoder(self.profile)
        self.range_dps = float(self.profile.get("gyro.range_dps", 300))
        self.config: dict = {}
        self.loss = imu_loss.ImuLoss()  # samples lost across unplugs, per cause

    @property
    def lost_discarded(self) -> int:
        """Frames received after a replug while reconfiguring, dropped (one cause of ``loss``)."""
        return self.loss.replug_discarded

    def vanished(self, host_t: float) -> None:
        rate = float(self.config.get("rate_hz") or self.decoder.nominal_rate_hz)
        imu_loss.port_lost(self.loss, host_t, rate)

    def connected(self, first: bool) -> None:
        if not first:
            # the bridge was power-cycled with its cable: new clock, new sequence
            self.decoder.reset_sequence()
            self.live.post("imu_reset", None)
        if self.live.cfg.configure:
            bridge = adis.AdisBridge(self.ser, self.profile, self.decoder, stamp=self.live.clock.now)
            rate = self.live.cfg.imu_rate_hz
            prd = adis.smpl_prd_for_rate(rate, self.profile) if rate else None
            kept = self.decoder.mark()
            self.config = bridge.configure(smpl_prd=prd)
            self.range_dps = self.config["range_dps"]
            # the rate the bridge now samples at: the decoder's estimate across a restart
            self.decoder.nominal_rate_hz = float(self.config["rate_hz"])
            # frames that came in before STOP took effect are stale: the stream restarts at START.
            # After a replug they are this session's samples thrown away: counted as lost (before
            # the first connection they are an earlier host's); the first sample after START
            # spans the gap from the last one delivered (its dt, the navigator's gap)
            if not first:
                imu_loss.reconfigured(self.loss, bridge.pending)
            bridge.pending.clear()
            self.decoder.forget_since(kept)
            self.decoder.reset_sequence()
            bridge.start()
            self.live.post("event", ("imu_configured", "ADIS bridge configured: " + ", ".join(
                f"{k}={v}" for k, v in self.config.items()), "info", math.nan, math.nan))

    def handle(self, data: bytes, host_t: float) -> None:
        frames = self.decoder.feed(data, host_t)
        if not frames:
            return
        imu_loss.frames_read(self.loss, frames, host_t)
        batch = adis.frames_to_batch(frames, self.profile, self.range_dps)
        if not self.st.answered:
            self.live.devices.answered(self.st)
        self.live.post("imu", (batch, np.array([f.host_time_s for f in frames]), host_t))
        # then the raw frames go to the log, here, as they arrive: they are the log's source of
        # truth and carry the crash-safety guarantee (flushed every 0.5 s) even when the main
        # loop runs behind (docs/live.md). After the post: waiting for the writer's lock
        # while the main loop writes /imu no longer delays the samples.
        w = self.live.writer
        t_est = self.live.host_to_gps(host_t)
        for f in frames:
            w.write_imu_raw(t_est, f.raw, host_t)

    def stopping(self) -> None:
        if self.live.cfg.configure and self.ser is not None:
            # stop streaming, then take what is still in flight
            try:
                self.ser.write(adis.encode_command(adis.CMD_STOP))
                self.ser.flush()
            except Exception:
                return
            t_end = time.monotonic() + 0.15
            while time.monotonic() < t_end:
                try:
                    data = read_some(self.ser, self.st.path)
                except DeviceError:
                    return
                if data:
                    self.handle(data, self.live.clock.now())


class GnssReader(_Reader):
    def __init__(self, live, st, baud):
        super().__init__(live, st, baud)
        self.framer = UbxFramer()
        self.assembler = UbxEpochAssembler(source="ubx")
        self.firmware = ""

    def connected(self, first: bool) -> None:
        if not self.live.cfg.configure:
            return
        from drivers.ublox import UbloxReceiver

        rx = UbloxReceiver(self.ser, baud=self.baud)
        rx.framer = self.framer
        rate = self.live.cfg.gnss_rate_hz or float(self.live.cfg.gnss_profile.get("rates.nav_rate_hz", 1.0))
        res = rx.configure(rate_hz=rate, strict=False)
        self.firmware = res.get("firmware", "")
        # the NAV messages it acknowledged make an epoch: without this the first epoch would
        # wait for the second to begin (a period late: at 1 Hz above the navigator's hold)
        from drivers.ublox import NAV_SET

        acked = [n for n in NAV_SET if f"CFG-MSG {n}" in res["acks"]]
        if acked:
            self.assembler.expect(acked)
        lvl = "warning" if (res["naks"] or res["timeouts"]) else "info"
        self.live.post("event", ("gnss_configured", f"u-blox configured at {rate:g} Hz: {len(res['acks'])} ACK, "
                                 f"NAK {res['naks']}, no answer {res['timeouts']}; firmware '{self.firmware}'",
                                 lvl, math.nan, math.nan))
        if res.get("mon_ver"):
            self.live.writer.write_metadata("gnss_receiver", {k: str(v) for k, v in res["mon_ver"].items()})
        # frames seen while configuring were stamped with time.time(): restamp on our clock
        off = self.live.clock_unix_offset()
        for fr, t in rx.pending:
            self._frame(fr, t - off)
        rx.pending.clear()

    def _frame(self, fr, host_t: float) -> None:
        if not self.st.answered:
            self.live.devices.answered(self.st)
        self.live.writer.write_ubx_raw(self.live.host_to_gps(host_t), fr.raw, host_t)
        for fix in self.assembler.feed(fr, host_t):
            self.live.post("fix", fix)

    def handle(self, data: bytes, host_t: float) -> None:
        for fr in self.framer.feed(data):
            self._frame(fr, host_t)
