"""One thread per camera: pull frames from the source into a small queue that drops the oldest.

A camera cannot be paused: if processing falls behind, the stale frame is the one to lose, and the
loss is counted. The source is read and closed only by its own thread (OpenCV capture objects are
not safe to release while another thread is inside grab())."""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import Any

from daemon.sources.source import Frame, FrameSource
from daemon.timebase import rebase

log = logging.getLogger("vegbot.capture")


def clock_origin(source: FrameSource) -> float | None:
    """The time.monotonic() reading a live source counts its timestamps from, or None for a source
    stamped from its frame index (a file replayed unpaced). V4L2Source keeps its origin private as
    `_t0`; each camera has its own, so two cameras must be shifted onto one base to be merged."""
    origin = getattr(source, "t0", None)
    if origin is None:
        origin = getattr(source, "_t0", None)
    return float(origin) if origin is not None else None


class Capture:
    def __init__(
        self, camera: str, source: FrameSource, wake: threading.Condition, depth: int = 4
    ) -> None:
        self.camera = camera
        self.source = source
        self.delivered = 0
        self.dropped = 0  # frames pushed out of the full queue before processing took them
        self.ended = False  # end of stream (a file); a camera only ends with an error
        self.error: BaseException | None = None
        self.last_arrival: float | None = None  # monotonic time of the newest frame
        self._wake = wake  # shared with the other camera, so one waiter hears both
        self._frames: deque[Frame] = deque(maxlen=depth)
        self._stop = threading.Event()
        self._base: float | None = None
        self._thread = threading.Thread(target=self._run, name=f"capture:{camera}", daemon=True)

    def start(self, base: float) -> None:
        """base: the monotonic reading that is t = 0 for every camera of this run."""
        self._base = base
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        interrupt = getattr(self.source, "interrupt", None)
        if interrupt is not None:  # a camera waiting to be reopened (ReopeningCamera)
            interrupt()

    @property
    def outage(self) -> Any:
        """Since when and why this camera is gone, while it is being reopened; else None."""
        return getattr(self.source, "gone", None)

    def join(self, timeout: float) -> bool:
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def take(self) -> Frame | None:
        with self._wake:
            return self._frames.popleft() if self._frames else None

    def _run(self) -> None:
        try:
            for frame in self.source:
                self._put(self._rebase(frame))
                if self._stop.is_set():
                    return
            self._finish(None)
        except BaseException as e:  # raised again by the processing thread, after its flush
            self._finish(e)
        finally:
            self.source.close()

    def _rebase(self, frame: Frame) -> Frame:
        return rebase(frame, clock_origin(self.source), self._base)

    def _put(self, frame: Frame) -> None:
        with self._wake:
            if self._stop.is_set():
                return  # shutting down: nothing will take it, and no full queue lost it
            if len(self._frames) == self._frames.maxlen:
                self.dropped += 1
            self._frames.append(frame)
            self.delivered += 1
            self.last_arrival = time.monotonic()
            self._wake.notify_all()

    def _finish(self, error: BaseException | None) -> None:
        with self._wake:
            self.ended = error is None
            self.error = error
            self._wake.notify_all()
        if error is None:
            log.info("%s: end of stream", self.source.name, extra={"CAMERA": self.camera})


def outages_text(captures: dict[str, Capture], now: float | None = None) -> str:
    """The cameras that are gone, for STATUS= ("" when none is): which, how long, which name
    they are being reopened by."""
    now = time.monotonic() if now is None else now
    parts = []
    for name, cap in captures.items():
        gone = cap.outage
        if gone is not None:
            stable = getattr(cap.source, "stable", cap.source.name)
            parts.append(f"{name} camera gone {now - gone.since:.0f} s, reopening {stable}")
    return "; ".join(parts)
