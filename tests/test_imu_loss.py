"""The host's count of IMU samples lost across bridge unplugs (ins/live/imu_loss.py), on frames
built as the bridge builds them: in flight (estimated), unread after a replug, dropped while
reconfiguring, and a bridge that kept its power (the sequence gap, exact)."""
from __future__ import annotations

import numpy as np

from drivers import adis16354 as adis
from ins.config import resolve_profile
from ins.live import imu_loss

IMU = resolve_profile("adis16354", "imu")
RATE_HZ = 100.0


def _frames(seq0: int, clock0_s: float, n: int, host_s: float = 0.0) -> list:
    """n consecutive frames from sequence seq0, bridge clock clock0_s, at RATE_HZ, read at host_s."""
    words = np.zeros(adis.N_WORDS, dtype=np.uint16)
    raw = b"".join(adis.encode_frame(seq0 + k, round((clock0_s + k / RATE_HZ) * 1e6), words) for k in range(n))
    return adis.AdisDecoder(IMU).feed(raw, host_s)


def _old_session() -> imu_loss.ImuLoss:
    """100 frames (seq 100…199, clock 1000 s on), the last read at host time 10.99 s."""
    book = imu_loss.ImuLoss()
    imu_loss.frames_read(book, _frames(100, 1000.0, 100), 10.99)
    return book


def test_power_cycled_bridge_counts_in_flight_unread_and_dropped():
    book = _old_session()
    # the port vanished 45 ms after the last frame read: 4 samples taken since (floor of 4.5)
    imu_loss.port_lost(book, 11.035, RATE_HZ)
    # replugged, power-cycled (clock from 0.5 s): seq 0…4 went before the host's open, 5…7 were
    # read while configuring and dropped
    imu_loss.reconfigured(book, _frames(5, 0.55, 3, host_s=14.05))
    assert (book.unplug_in_flight, book.replug_unread, book.replug_discarded) == (4, 5, 3)
    # the stream after START settles nothing more
    imu_loss.frames_read(book, _frames(8, 0.7, 10), 14.3)
    assert book.total == 12
    assert book.as_dict()["imu_lost_replug_unread"] == 5


def test_nothing_read_while_configuring_counts_from_the_first_frame_after_start():
    book = _old_session()
    imu_loss.port_lost(book, 11.0, RATE_HZ)  # 10 ms after the last frame: none in flight
    imu_loss.reconfigured(book, [])
    assert book.total == 0
    imu_loss.frames_read(book, _frames(9, 0.6, 5), 14.1)
    assert (book.unplug_in_flight, book.replug_unread, book.replug_discarded) == (0, 9, 0)


def test_bridge_that_kept_its_power_counts_the_sequence_gap_exactly():
    book = _old_session()
    imu_loss.port_lost(book, 11.1, RATE_HZ)  # a guess of 11 in flight, replaced by the sequence
    # 3.21 s later on both clocks: the same bridge session ran on, 320 samples never read
    imu_loss.frames_read(book, _frames(520, 1004.2, 5), 14.2)
    assert (book.unplug_in_flight, book.replug_unread, book.replug_discarded) == (0, 320, 0)


def test_first_connection_counts_nothing():
    # before the first frame there is no old session: an earlier host's frames are not lost
    book = imu_loss.ImuLoss()
    imu_loss.port_lost(book, 5.0, RATE_HZ)
    imu_loss.reconfigured(book, _frames(700, 7.0, 3, host_s=5.1))
    imu_loss.frames_read(book, _frames(703, 7.03, 3), 5.2)
    assert book.total == 0
