"""A recorded video (or image folder) played as if it were a camera: at its own frame rate, stamped
from time.monotonic() when each frame is "grabbed", like V4L2Source. `vegbot run` on a simulator
scene then exercises the live path (pacing, queues, drops, the watchdog) without a webcam."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from dataclasses import replace

from daemon.sources.source import (
    Frame,
    FrameSource,
    ImageFolderSource,
    VideoFileSource,
    open_source,
)

log = logging.getLogger("vegbot.source")


class PacedFileSource(FrameSource):
    def __init__(self, path: str, fps: float, timestamps: str | None = None) -> None:
        inner = open_source(path, fps, timestamps)
        self._stamped = timestamps is not None
        assert isinstance(inner, VideoFileSource | ImageFolderSource)
        self._inner = inner
        self.name = path
        self.stats = inner.stats
        file_fps = inner.file_fps if isinstance(inner, VideoFileSource) else 0.0
        # The file's own rate is what it was recorded at; the config's is the fallback for
        # containers that do not say (image folders, some raw streams).
        self.fps = file_fps if file_fps > 0 else fps
        if file_fps > 0 and abs(file_fps - fps) > 0.01 * fps:
            log.warning(
                "%s: file is %g fps, config says %g; playing at %g", path, file_fps, fps, self.fps
            )
        # Public so that a caller can put several sources on one time base (V4L2Source keeps its
        # origin private; see daemon.sources.capture.clock_origin).
        self.t0 = time.monotonic()

    def __iter__(self) -> Iterator[Frame]:
        self.t0 = time.monotonic()
        for frame in self._inner:
            # The inner index counts skipped (corrupt) frames, so pacing by it keeps real time
            # across gaps, as a camera's clock would; a recording's own stamps hold the frames
            # its camera lost as well.
            due = self.t0 + (frame.t if self._stamped else frame.index / self.fps)
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            yield replace(frame, t=time.monotonic() - self.t0)  # stamped at "grab", as V4L2

    def describe(self) -> str:
        return f"{self._inner.describe()}, played paced at {self.fps:g} fps"

    def close(self) -> None:
        self._inner.close()
