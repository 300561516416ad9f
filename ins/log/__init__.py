"""The project's MCAP log: ROS 2 CDR topics, profiles in metadata, crash-safe recording.

See docs/log-format.md for topics, schemas, time base and crash-safety guarantees.
"""
from ins.log.reader import LogReader
from ins.log.writer import LogWriter, install_signal_handlers

__all__ = ["LogReader", "LogWriter", "install_signal_handlers"]
