"""Exceptions that end a command with a one-line message and a sysexits code."""

from __future__ import annotations

EX_USAGE = 64
EX_DATAERR = 65
EX_NOINPUT = 66
EX_UNAVAILABLE = 69
EX_SOFTWARE = 70
EX_IOERR = 74
EX_CONFIG = 78  # systemd units treat this as "don't restart-loop": the file must be fixed


class VegbotError(Exception):
    """An error the user can fix; str() is the whole one-line message."""

    exit_code = EX_SOFTWARE


class ConfigError(VegbotError):
    exit_code = EX_CONFIG


class SourceError(VegbotError):
    """A camera, video file or image folder that cannot be opened or read."""

    exit_code = EX_NOINPUT


class DataError(VegbotError):
    """An input file (truth, events) that is malformed."""

    exit_code = EX_DATAERR


class DeviceUnavailable(VegbotError):
    """A device the command drives (the I/O module) that does not answer or does not obey."""

    exit_code = EX_UNAVAILABLE
