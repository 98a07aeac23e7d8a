"""A camera that comes back: a V4L2 source reopened in process, with backoff, when it disappears.

A USB cable pulled for half a minute, a hub that resets, a camera that re-enumerates as another
/dev/videoN: none of these should end the daemon (systemd would restart it a few times and give
up). The camera is reopened by its stable name — the /dev/v4l/by-id/ link (which camera), else
the by-path/ link (which USB port) that pointed at the configured node when the daemon started —
so a camera that comes back under another /dev/videoN is found again. While it is gone, `gone`
says since when and why; the merger goes on with the other camera, and the pipeline stops
calling "removed" for objects the posterior camera could not see (Observer.blind)."""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace

from daemon.errors import SourceError
from daemon.sources.capture import clock_origin
from daemon.sources.source import Frame, FrameSource, SourceStats, V4L2Source

log = logging.getLogger("vegbot.camera")

STABLE_ROOTS = ("/dev/v4l/by-id", "/dev/v4l/by-path")


def device_node(device: str) -> str:
    """The node a camera name ends at: a bare index N is /dev/videoN, links are followed."""
    return os.path.realpath(f"/dev/video{int(device)}" if device.isdigit() else device)


def stable_name(device: str, roots: Sequence[str] = STABLE_ROOTS) -> str:
    """The by-id (else by-path) link that points at the same node as `device` now, or `device`
    itself when it already is one of those links or none points at it."""
    if any(device.startswith(root.rstrip("/") + "/") for root in roots):
        return device
    node = device_node(device)
    for root in roots:
        try:
            names = sorted(os.listdir(root))
        except OSError:
            continue
        for name in names:
            link = os.path.join(root, name)
            if os.path.realpath(link) == node:
                return link
    return device


@dataclass(frozen=True)
class Outage:
    since: float  # time.monotonic() when the camera was lost
    reason: str


class ReopeningCamera(FrameSource):
    """Wraps a camera opener (V4L2Source by default) and keeps a frame stream going across
    losses. Frames keep one time base (`t0`, fixed at construction) and one index that counts
    the frames the outage cost, so the pipeline's clock and frame numbers run on.

    The first open happens in the constructor and is strict (a typo'd device path is an error at
    start, exit 66); after that a lost camera is retried every backoff_min_s, doubling to
    backoff_max_s, for as long as it takes."""

    def __init__(
        self,
        device: str,
        fps: float,
        *,
        camera: str = "",
        opener: Callable[[str, float], FrameSource] = V4L2Source,
        roots: Sequence[str] = STABLE_ROOTS,
        backoff_min_s: float = 0.5,
        backoff_max_s: float = 5.0,
    ) -> None:
        self.configured = device
        self.fps = fps
        self.camera = camera or device
        self.stable = stable_name(device, roots)
        self.name = device
        self.stats = SourceStats()
        self.outages = 0
        self.gone: Outage | None = None
        self._opener = opener
        self._backoff = (backoff_min_s, backoff_max_s)
        self._interrupt = threading.Event()
        self._closed = False
        self.t0 = time.monotonic()
        self._inner: FrameSource | None = opener(self.stable, fps)
        if self.stable != device:
            log.info("%s camera %s: reopened as %s if it is lost", self.camera, device,
                     self.stable, extra={"CAMERA": self.camera, "DEVICE": self.stable})

    def describe(self) -> str:
        inner = self._inner.describe() if self._inner is not None else f"{self.stable}: gone"
        return inner if self.stable == self.configured else f"{inner} (as {self.configured})"

    def stamps_refused(self) -> int:
        inner = self._inner
        return self.stats.stamp_refused + (inner.stamps_refused() if inner is not None else 0)

    def interrupt(self) -> None:
        """Wake a backoff wait so that iteration ends (called from another thread on stop)."""
        self._interrupt.set()

    def __iter__(self) -> Iterator[Frame]:
        index = 0
        while not self._interrupt.is_set():
            resync = self._inner is None
            if resync and not self._reopen():
                return
            inner = self._inner
            assert inner is not None
            try:
                for frame in inner:
                    out = self._rebase(frame, inner)
                    if resync:
                        # The frames the outage cost still count, as a camera's own counter
                        # would: the index goes on from the time the camera was away.
                        index = max(index, round(out.t * self.fps))
                        resync = False
                        self._back()
                    yield replace(out, index=index)
                    index += 1
                    if self._interrupt.is_set():
                        return
                reason = "stream ended"
            except SourceError as e:
                reason = str(e)
            self._drop(reason)

    def _rebase(self, frame: Frame, inner: FrameSource) -> Frame:
        origin = clock_origin(inner)
        t = frame.t + (origin - self.t0 if origin is not None else 0.0)
        self.stats.delivered += 1
        return Frame(frame.index, t, frame.image)

    def _drop(self, reason: str) -> None:
        inner, self._inner = self._inner, None
        if inner is not None:
            self.stats.corrupt += inner.stats.corrupt
            self.stats.stamp_refused += inner.stats.stamp_refused
            for defect, n in inner.stats.rejected_by.items():
                self.stats.rejected_by[defect] = self.stats.rejected_by.get(defect, 0) + n
            inner.close()
        if self.gone is not None:
            # Reopened, then lost again before a single frame (a flapping hub, a camera that
            # enumerates and resets): the same outage, still counted from when it began.
            self.gone = Outage(self.gone.since, reason)
            log.debug("%s camera reopened but lost before its first frame: %s", self.camera,
                      reason)
            return
        self.outages += 1
        self.gone = Outage(time.monotonic(), reason)
        log.warning(
            "%s camera gone: %s; reopening %s every %g..%g s",
            self.camera, reason, self.stable, *self._backoff,
            extra={"CAMERA": self.camera, "DEVICE": self.stable, "CAMERA_EVENT": "gone"},
        )

    def _reopen(self) -> bool:
        """Try until the camera opens (True) or we are interrupted (False)."""
        delay = self._backoff[0]
        while not self._interrupt.wait(delay):
            try:
                self._inner = self._opener(self.stable, self.fps)
            except SourceError:
                delay = min(delay * 2, self._backoff[1])
                continue
            return True
        return False

    def _back(self) -> None:
        """The reopened camera delivers again: only now is it no longer gone."""
        gone, self.gone = self.gone, None
        took = 0.0 if gone is None else time.monotonic() - gone.since
        log.info(
            "%s camera back after %.1f s: %s", self.camera, took,
            self._inner.describe() if self._inner is not None else self.stable,
            extra={"CAMERA": self.camera, "DEVICE": self.stable, "CAMERA_EVENT": "back",
                   "OUTAGE_S": round(took, 3)},
        )

    def close(self) -> None:
        self._interrupt.set()
        if self._inner is not None:
            self._inner.close()
            self._inner = None
