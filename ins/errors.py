"""Errors that reach the user as one clear sentence (no traceback).

Every message names what is wrong and where: the file, the byte offset or row, the field.
"""


class InsError(Exception):
    """Base class: the CLI prints ``error: <message>`` and exits with status 2."""


class InputError(InsError):
    """Bad input data: a file, row, byte offset or field that cannot be used."""


class DeviceError(InsError):
    """A serial device that cannot be opened, configured or read."""
