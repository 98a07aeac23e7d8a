"""Both cameras' frames, one at a time, in timestamp order (Pipeline.process needs that order).

The next frame is taken only when the other camera's next frame is known, so that nothing earlier
can still arrive. A camera that falls silent briefly is not waited for longer than `max_wait_s`;
any of its frames that then turn up older than what was already processed are dropped, counted.
A camera silent for `stall_s` (or that never starts within `first_frame_s`) is an error: a V4L2
read can block far longer than the source's own ~0.5 s failure limit. A camera its source reports
gone (ReopeningCamera, while it reopens) is neither waited for nor an error."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from daemon.errors import SourceError
from daemon.sources.capture import Capture
from daemon.sources.source import Frame


class EndOfStreams(Exception):
    """Every source has ended (recorded footage played to its end)."""


@dataclass
class MergeStats:
    late: int = 0  # frames older than one already processed (their camera had stalled)


class Merger:
    def __init__(
        self,
        captures: dict[str, Capture],
        wake: threading.Condition,
        max_wait_s: float = 0.25,
        stall_s: float = 5.0,
        first_frame_s: float = 15.0,
    ) -> None:
        self.captures = captures
        self.order = list(captures)  # at equal times the first camera (anterior) goes first
        self.stats = MergeStats()
        self._wake = wake
        self._heads: dict[str, Frame] = {}
        self._last_t = float("-inf")
        self._max_wait_s = max_wait_s
        self._stall_s = stall_s
        self._first_frame_s = first_frame_s
        self._started = time.monotonic()
        self.polls = 0  # calls of next(): the loop is turning even while no camera delivers

    def next(self, timeout: float) -> tuple[str, Frame] | None:
        """The next frame in time order, or None if none is due within `timeout` seconds.
        Raises a capture's error, SourceError for a stalled camera, EndOfStreams at the end."""
        deadline = time.monotonic() + timeout
        self.polls += 1
        with self._wake:
            while True:
                picked = self._pick()
                if picked is not None:
                    return picked
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._wake.wait(min(left, self._max_wait_s))

    def _pick(self) -> tuple[str, Frame] | None:
        self._fill()
        waiting = [n for n in self.order if n not in self._heads and not self._finished(n)]
        if not self._heads:
            if not waiting:
                raise EndOfStreams()
            return None
        if waiting and not all(self._overdue(n) for n in waiting):
            return None
        name = min(self._heads, key=lambda n: (self._heads[n].t, self.order.index(n)))
        frame = self._heads.pop(name)
        self._last_t = frame.t
        return name, frame

    def _fill(self) -> None:
        for name, cap in self.captures.items():
            while name not in self._heads:
                frame = cap.take()
                if frame is None:
                    break
                if frame.t < self._last_t:
                    self.stats.late += 1
                    continue
                self._heads[name] = frame
            if name not in self._heads and cap.error is not None:
                raise cap.error
            self._check_stall(name, cap)

    def _finished(self, name: str) -> bool:
        return self.captures[name].ended and name not in self._heads

    def _overdue(self, name: str) -> bool:
        """Waited long enough for this camera: go on without it for now."""
        if self.captures[name].outage is not None:
            return True
        arrival = self.captures[name].last_arrival
        if arrival is None:
            return False  # no frame yet from this camera: nothing can start without both
        return time.monotonic() - arrival > self._max_wait_s

    def gone(self) -> list[str]:
        """The cameras that are gone now (being reopened)."""
        return [n for n, cap in self.captures.items() if cap.outage is not None]

    def _check_stall(self, name: str, cap: Capture) -> None:
        if cap.ended or cap.outage is not None:
            return
        now = time.monotonic()
        if cap.last_arrival is None:
            if now - self._started > self._first_frame_s:
                raise SourceError(
                    f"{cap.source.name}: {name} camera delivered no frame in "
                    f"{self._first_frame_s:g} s"
                )
        elif now - cap.last_arrival > self._stall_s:
            raise SourceError(
                f"{cap.source.name}: {name} camera delivered no frame for {self._stall_s:g} s "
                "(unplugged?)"
            )
