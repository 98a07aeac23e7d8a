"""How much room the state directory has left, and what to do when it runs out.

The appliance writes to eMMC or an SD card that fills up and wears out. A full disk must not stop
the belt: checkpoints and model files are skipped (the model in memory keeps serving), and the
change is logged once each way, not on every attempt."""

from __future__ import annotations

import errno
import logging
import shutil
from pathlib import Path

from daemon.errors import VegbotError

log = logging.getLogger("vegbot.storage")

# What a full disk looks like from write(): ENOSPC, EDQUOT (quota), EFBIG (a file size limit).
FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG})


class StorageLow(VegbotError):
    """Not written: the state directory's file system is (nearly) full."""


def is_disk_full(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno in FULL_ERRNOS


class StorageGuard:
    """Refuses a write that would leave less than `min_free_mb` free under `root`."""

    def __init__(self, root: Path, min_free_mb: float) -> None:
        self.root = Path(root)
        self.min_free = int(min_free_mb * 1e6)

    def free_bytes(self) -> int:
        try:
            return shutil.disk_usage(self.root).free
        except OSError:
            return 0

    def require(self, nbytes: int) -> None:
        free = self.free_bytes()
        if free - nbytes < self.min_free:
            raise StorageLow(
                f"{self.root}: {free / 1e6:.1f} MB free, a {nbytes / 1e6:.1f} MB write would "
                f"leave less than the {self.min_free / 1e6:g} MB kept free"
            )


class OnceLog:
    """Logs a condition when it starts and when it ends, not every time it is seen."""

    def __init__(self, logger: logging.Logger, event: str) -> None:
        self.log = logger
        self.event = event
        self.active = False
        self.count = 0

    def bad(self, message: str) -> None:
        self.count += 1
        if not self.active:
            self.active = True
            self.log.error("%s", message, extra={"STORAGE_EVENT": self.event})

    def good(self, message: str) -> None:
        if self.active:
            self.active = False
            self.log.warning("%s (after %d skipped)", message, self.count,
                             extra={"STORAGE_EVENT": self.event + "_end"})
            self.count = 0
