"""Capture threads and the time-order merge, driven by small in-memory sources.

These sources stand in for cameras only in what they yield (timestamps, a pause, an error);
the threads, queues and merge under test are the real ones."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from daemon.errors import SourceError
from daemon.sources.capture import Capture
from daemon.sources.merge import EndOfStreams, Merger
from daemon.sources.source import Frame, FrameSource, SourceStats

IMAGE = np.zeros((4, 4, 3), np.uint8)


class Timed(FrameSource):
    """Yields frames stamped `times`, sleeping `gaps[i]` before frame i; then ends or raises."""

    def __init__(
        self,
        name: str,
        times: list[float],
        gaps: list[float] | None = None,
        error: str | None = None,
    ) -> None:
        self.name = name
        self.stats = SourceStats()
        self.times = times
        self.gaps = gaps or [0.0] * len(times)
        self.error = error
        self.closed = False

    def __iter__(self) -> Iterator[Frame]:
        for i, (t, gap) in enumerate(zip(self.times, self.gaps, strict=True)):
            time.sleep(gap)
            yield Frame(i, t, IMAGE)
        if self.error:
            raise SourceError(self.error)

    def close(self) -> None:
        self.closed = True


def _merged(sources: dict[str, FrameSource], **kw: float) -> tuple[list[tuple[str, float]], Merger]:
    wake = threading.Condition()
    caps = {n: Capture(n, s, wake, depth=1000) for n, s in sources.items()}
    merger = Merger(caps, wake, **kw)
    for c in caps.values():
        c.start(time.monotonic())
    out = []
    try:
        while True:
            item = merger.next(timeout=2.0)
            assert item is not None
            out.append((item[0], item[1].t))
    except EndOfStreams:
        pass
    for c in caps.values():
        assert c.join(2.0)
    return out, merger


def test_frames_come_out_in_time_order_anterior_first_on_ties() -> None:
    a = Timed("a", [0.0, 0.033, 0.066, 0.1])
    p = Timed("p", [0.01, 0.033, 0.05, 0.2])
    out, _ = _merged({"anterior": a, "posterior": p})
    assert out == [
        ("anterior", 0.0),
        ("posterior", 0.01),
        ("anterior", 0.033),
        ("posterior", 0.033),
        ("posterior", 0.05),
        ("anterior", 0.066),
        ("anterior", 0.1),
        ("posterior", 0.2),
    ]
    assert a.closed and p.closed  # each capture thread closes its own source


def test_a_silent_camera_is_not_waited_for_and_its_late_frames_are_dropped() -> None:
    # The posterior's second frame arrives 0.6 s late, stamped before anterior frames that were
    # processed meanwhile: it is dropped and counted rather than breaking the time order.
    a = Timed("a", [0.0, 0.1, 0.2, 0.3, 0.4], [0, 0.1, 0.1, 0.1, 0.1])
    p = Timed("p", [0.05, 0.15, 0.9], [0, 0.6, 0.1])
    out, merger = _merged({"anterior": a, "posterior": p}, max_wait_s=0.1)
    times = [t for _, t in out]
    assert times == sorted(times)
    assert merger.stats.late == 1 and ("posterior", 0.15) not in out


def test_a_camera_error_comes_out_after_its_queued_frames() -> None:
    a = Timed("/dev/video0", [0.0, 0.1], error="/dev/video0: camera stopped delivering frames")
    p = Timed("/dev/video2", [0.0, 0.1, 0.2, 0.3], [0, 0.1, 0.1, 0.1])
    with pytest.raises(SourceError, match="/dev/video0"):
        _merged({"anterior": a, "posterior": p})


def test_a_stalled_camera_is_an_error_naming_it() -> None:
    a = Timed("/dev/video0", [0.0, 0.1], [0, 3.0])
    p = Timed("/dev/video2", [0.0, 0.1, 0.2], [0, 0.1, 0.1])
    with pytest.raises(SourceError, match=r"/dev/video0: anterior camera delivered no frame"):
        _merged({"anterior": a, "posterior": p}, stall_s=0.5)


def test_full_queue_drops_the_oldest_and_counts() -> None:
    wake = threading.Condition()
    cap = Capture("anterior", Timed("a", [i / 30 for i in range(50)]), wake, depth=4)
    cap.start(time.monotonic())
    assert cap.join(2.0)
    assert cap.dropped == 46 and cap.delivered == 50 and cap.ended
    assert [cap.take().t for _ in range(4)] == [i / 30 for i in range(46, 50)]  # type: ignore[union-attr]


def test_frames_arriving_after_stop_are_not_counted_as_dropped() -> None:
    # At shutdown the cameras are stopped before the pipeline flushes; a frame a camera was
    # still reading is let go, not counted as lost to a full queue.
    wake = threading.Condition()
    cap = Capture("anterior", Timed("a", [0.0]), wake, depth=1)
    cap._put(Frame(0, 0.0, IMAGE))
    cap._put(Frame(1, 0.033, IMAGE))  # queue of one is full: a real drop
    assert cap.dropped == 1
    cap.stop()
    cap._put(Frame(2, 0.067, IMAGE))
    assert cap.dropped == 1 and cap.delivered == 2
    assert cap.take() is not None and cap.take() is None
