"""Frame sources: a V4L2 camera, a video file, an image folder — one interface, one clock.

Files and folders are stamped from the frame index and the scene's fps, so a replay is
deterministic; a live camera is stamped with the driver's buffer time (time.monotonic()'s clock),
or at grab where the driver gives none it can trust (daemon.sources.capture_stamp). Unreadable
frames, and decoded frames that are no picture (daemon.sources.integrity: flat, torn, garbled),
are counted and skipped; their index is kept, so the clock does not move. Only a source that
cannot be opened at all, or a camera that stops answering, is an error."""

from __future__ import annotations

import logging
import os
import queue
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from daemon.errors import SourceError
from daemon.sources.capture_stamp import CaptureStamper
from daemon.sources.integrity import FrameCheck
from daemon.sources.stamps import load_timestamps

log = logging.getLogger("vegbot.source")

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}


@dataclass(frozen=True)
class Frame:
    """Frozen: a frame's time is its capture stamp, set once where it is captured (or read from
    the recording) and never corrected downstream."""

    index: int  # 0-based position in this camera's stream, counting skipped frames
    t: float  # seconds on the pipeline's clock
    image: np.ndarray  # BGR, full resolution


@dataclass
class SourceStats:
    delivered: int = 0
    corrupt: int = 0  # frames that could not be decoded, skipped
    # decoded frames that are no picture, skipped, by defect (daemon.sources.integrity.DEFECTS)
    rejected_by: dict[str, int] = field(default_factory=dict)
    # live frames stamped at grab because the driver's buffer stamp was refused (capture_stamp)
    stamp_refused: int = 0
    check: FrameCheck = field(default_factory=FrameCheck, repr=False, compare=False)

    @property
    def rejected(self) -> int:
        return sum(self.rejected_by.values())

    def accept(self, image: np.ndarray) -> bool:
        """Counts the frame as delivered, or as rejected under its defect."""
        defect = self.check.defect(image)
        if defect is None:
            self.delivered += 1
            return True
        self.rejected_by[defect] = self.rejected_by.get(defect, 0) + 1
        return False


class FrameSource:
    """Iterate to get frames; iteration ends cleanly at end of stream."""

    name: str
    stats: SourceStats

    def __iter__(self) -> Iterator[Frame]:
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError

    def stamps_refused(self) -> int:
        """Frames stamped at grab because the driver's stamp was refused (live cameras only)."""
        return self.stats.stamp_refused

    def close(self) -> None:
        pass


class VideoFileSource(FrameSource):
    # A decoder may fail on a damaged packet and recover at the next key frame; give up only
    # after this many consecutive failures (a truncated file ends here, cleanly).
    MAX_CONSECUTIVE_FAILURES = 30

    def __init__(self, path: str, fps: float, timestamps: str | None = None) -> None:
        self.name = path
        self.fps = fps
        self.stats = SourceStats()
        self._clock = _FileClock(fps, timestamps)
        p = Path(path)
        if not p.exists():
            raise SourceError(f"{path}: video file not found")
        if not p.is_file() or not os.access(p, os.R_OK):
            raise SourceError(f"{path}: not a readable file")
        self._cap = cv2.VideoCapture(str(p))
        if not self._cap.isOpened():
            raise SourceError(f"{path}: OpenCV cannot open this as a video")
        self.frame_count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.size = (
            int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        )
        self.file_fps = float(self._cap.get(cv2.CAP_PROP_FPS))
        ok, first = self._cap.read()
        if not ok or first is None:
            raise SourceError(f"{path}: contains no decodable frame")
        self._first: np.ndarray | None = first

    def __iter__(self) -> Iterator[Frame]:
        index = 0
        failures = 0
        if self._first is not None:
            if self.stats.accept(self._first):
                yield Frame(index, self._clock.t(index, self.name), self._first)
            self._first = None
            index += 1
        while True:
            ok, image = self._cap.read()
            if ok and image is not None:
                failures = 0
                if self.stats.accept(image):
                    yield Frame(index, self._clock.t(index, self.name), image)
                index += 1
                continue
            if self.frame_count > 0 and index >= self.frame_count:
                return
            failures += 1
            self.stats.corrupt += 1
            index += 1
            if failures >= self.MAX_CONSECUTIVE_FAILURES:
                log.warning("%s: stream ends early at frame %d (truncated?)", self.name, index)
                return

    def describe(self) -> str:
        w, h = self.size
        return f"{self.name}: video {w}x{h}, {self.frame_count} frames at {self.file_fps:g} fps"

    def close(self) -> None:
        self._cap.release()


class _FileClock:
    """A recording's frame times: its timestamps file where it has one, else index / fps."""

    def __init__(self, fps: float, timestamps: str | None) -> None:
        self.fps = fps
        self.path = timestamps
        self.stamps = load_timestamps(timestamps) if timestamps is not None else None

    def t(self, index: int, source: str) -> float:
        if self.stamps is None:
            return index / self.fps
        if index >= len(self.stamps):
            raise SourceError(
                f"{self.path}: holds {len(self.stamps)} timestamps, but {source} has more frames"
            )
        return self.stamps[index]


class ImageFolderSource(FrameSource):
    def __init__(self, path: str, fps: float, timestamps: str | None = None) -> None:
        self.name = path
        self.fps = fps
        self.stats = SourceStats()
        self._clock = _FileClock(fps, timestamps)
        p = Path(path)
        if not p.is_dir():
            raise SourceError(f"{path}: image folder not found")
        self.files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES)
        if not self.files:
            raise SourceError(
                f"{path}: folder holds no images ({', '.join(sorted(IMAGE_SUFFIXES))})"
            )

    def __iter__(self) -> Iterator[Frame]:
        for index, f in enumerate(self.files):
            image = cv2.imread(str(f), cv2.IMREAD_COLOR)
            if image is None:
                self.stats.corrupt += 1
                log.warning("%s: unreadable image, skipped", f)
                continue
            if self.stats.accept(image):
                yield Frame(index, self._clock.t(index, self.name), image)

    def describe(self) -> str:
        return f"{self.name}: {len(self.files)} images at {self.fps:g} fps"


class V4L2Source(FrameSource):
    """A USB webcam. We ask for 640x480 MJPG at 30 fps and report what the camera gives."""

    MAX_CONSECUTIVE_FAILURES = 15  # ~0.5 s of nothing: the camera is gone

    def __init__(self, device: str, fps: float, width: int = 640, height: int = 480, *,
                 capture: Any = None, clock: Callable[[], float] = time.monotonic,
                 latency_s: float = 0.0) -> None:
        """capture: an opened cv2.VideoCapture-like object instead of opening `device` (tests);
        clock: the clock the driver stamps on, CLOCK_MONOTONIC (tests give their own);
        latency_s: how much later than the middle of its exposure a frame is stamped
        ([cameras.X] latency_ms), taken off every stamp so that a frame's time is when the
        belt was where the frame shows it."""
        self.name = device
        self.latency_s = latency_s
        self.stats = SourceStats()
        self._clock = clock
        self._stamper = CaptureStamper(device)
        index = int(device) if device.isdigit() else device
        if capture is None and isinstance(index, str) and not Path(device).exists():
            raise SourceError(f"{device}: camera device not found")
        self._cap = cv2.VideoCapture(index, cv2.CAP_V4L2) if capture is None else capture
        if not self._cap.isOpened():
            raise SourceError(f"{device}: cannot open camera (busy, or not a V4L2 capture device)")
        self._cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*"MJPG"))
        self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self._cap.set(cv2.CAP_PROP_FPS, fps)
        self.actual = (
            int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            float(self._cap.get(cv2.CAP_PROP_FPS)),
        )
        log.info("%s", self.describe())
        self._t0 = clock()

    def __iter__(self) -> Iterator[Frame]:
        index = 0
        failures = 0
        while True:
            grabbed = self._cap.grab()
            grab_s = self._clock()
            ok, image = self._cap.retrieve() if grabbed else (False, None)
            if not ok or image is None:
                failures += 1
                self.stats.corrupt += 1
                if failures >= self.MAX_CONSECUTIVE_FAILURES:
                    raise SourceError(f"{self.name}: camera stopped delivering frames (unplugged?)")
                continue
            failures = 0
            # After the grab, before the next one: CAP_PROP_POS_MSEC is the grabbed buffer's.
            stamp = self._stamper.stamp(grab_s, float(self._cap.get(cv2.CAP_PROP_POS_MSEC)))
            if stamp.refused is not None:
                self.stats.stamp_refused += 1
            if stamp.t is None:  # the switch onto the driver's clock (capture_stamp)
                self.stats.rejected_by["stamp"] = self.stats.rejected_by.get("stamp", 0) + 1
            elif self.stats.accept(image):
                yield Frame(index, stamp.t - self.latency_s - self._t0, image)
            index += 1

    def describe(self) -> str:
        w, h, fps = self.actual
        text = f"{self.name}: camera gives {w}x{h} at {fps:g} fps (asked 640x480 MJPG 30 fps)"
        if self.latency_s:
            text += f", stamps taken back {self.latency_s * 1000:g} ms to the exposure"
        return text

    def close(self) -> None:
        self._cap.release()


def open_source(source: str, fps: float, timestamps: str | None = None) -> FrameSource:
    """timestamps: a recording's stamps file (daemon.sources.stamps); a camera stamps its own."""
    if source.startswith("/dev/video") or source.isdigit():
        return V4L2Source(source, fps)
    if Path(source).is_dir():
        return ImageFolderSource(source, fps, timestamps)
    return VideoFileSource(source, fps, timestamps)


class Prefetcher:
    """Decodes a source in a thread (OpenCV releases the GIL while decoding) so that decoding
    overlaps processing. Order is preserved, so results stay deterministic."""

    _END = object()

    def __init__(self, source: FrameSource, depth: int = 8) -> None:
        self.source = source
        self._q: queue.Queue[object] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"decode:{source.name}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            for frame in self.source:
                while not self._stop.is_set():
                    try:
                        self._q.put(frame, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if self._stop.is_set():
                    return
        except BaseException as e:  # handed to the consumer, which raises it in its own thread
            self._error = e
        finally:
            while not self._stop.is_set():
                try:
                    self._q.put(self._END, timeout=0.1)
                    break
                except queue.Full:
                    continue

    def next(self) -> Frame | None:
        item = self._q.get()
        if item is self._END:
            self._q.put(self._END)  # stay at end for further calls
            if self._error is not None:
                raise self._error
            return None
        assert isinstance(item, Frame)
        return item

    def close(self) -> None:
        self._stop.set()
        while True:
            try:
                self._q.get_nowait()
            except queue.Empty:
                break
        self._thread.join(timeout=2.0)
        self.source.close()
