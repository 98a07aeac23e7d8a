"""A live frame's capture moment: the driver's buffer stamp where it can be trusted, else the
moment grab() returned (moved onto the driver's clock once it has given a stamp).

Why not the grab time alone: grab() returns after exposure, USB transfer, and however long the
frame waited in the driver's queue of buffers (OpenCV's V4L2 backend queues 4 by default and
hands out the oldest filled one), so a grab stamp is late by tens of ms, by whole frames when
the capture thread lags, and every jet pulse is planned from it (33 ms at 50 cm/s is 1.7 cm).

The kernel stamps each buffer itself (struct v4l2_buffer.timestamp; uvcvideo on CLOCK_MONOTONIC,
the clock time.monotonic() reads, when the frame's first packet arrives). OpenCV's V4L2 backend
(modules/videoio/src/cap_v4l.cpp) gives it as CAP_PROP_POS_MSEC after a grab: 0 before the first
frame, and otherwise whatever the driver wrote, without the buffer's clock flag. So the stamp is
judged against the grab time on the same clock: a stamp that is no capture moment on
CLOCK_MONOTONIC (none, CLOCK_REALTIME, a copied or repeated stamp) cannot lie just before grab()
returned and after the previous frame.
"""

from __future__ import annotations

import logging
import math
from typing import NamedTuple

log = logging.getLogger("vegbot.source")

DRIVER = "driver"  # stamped with the driver's buffer time
GRAB = "grab"  # stamped when grab() returned

# How far back before its grab a true buffer stamp can lie: the frame being transferred plus the
# driver's queue (OpenCV asks for at most 10 buffers), under 1 s at 11 fps and faster. The bound
# is there to recognise another clock (CLOCK_REALTIME is decades away) or a made-up stamp, not to
# second-guess a frame that really waited: its driver stamp is then the true one and the grab
# time the wrong one.
MAX_AGE_S = 1.0


class Stamp(NamedTuple):
    t: float | None  # time.monotonic() seconds; None: the frame is not to be given (see below)
    refused: str | None  # why the driver's stamp was not used, or None when it was


class CaptureStamper:
    """Stamps one camera's frames, one after another, on one clock: the driver's.

    A frame whose driver stamp is refused is stamped at its grab time less the least delay
    seen so far between a driver stamp and its grab (0 before any): the grab time moved onto
    the driver's clock, when the frame was captured had it come as fast as any has. Plain grab
    time would be late by the whole latency next to frames stamped by the driver, so one refused
    frame would give the belt a tick too long and the next one too short (a velocity off by the
    latency over the period, 60 % at 20 ms and 30 fps), and where the latency exceeds a period
    every driver stamp after it would come before it and be refused in turn. The least delay
    only falls, so the stamps strictly increase (each is at most its grab time less the least
    delay, and grabs increase).

    A driver stamp is judged against the driver's last one, not against the last frame's
    stamp: judged against a grab-time stamp, a camera whose first frames came unstamped would
    refuse every later driver stamp for the whole run once its latency exceeds a period (each
    comes before the grab time of the frame before it). The one place where an accepted driver
    stamp can still fall at or before the last frame's is the switch from grab time to the
    driver's clock; that frame is not given at all (its t is None, counted by the caller as a
    frame lost to its stamp), so the stream's times strictly increase and no belt tick is made
    shorter than the capture said.

    Says in the log what it stamps with at the first frame and at the first change; later
    changes are counted by the caller only (SourceStats.stamp_refused)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.using: str | None = None  # what the last frame was stamped with
        self.least_delay: float | None = None  # s, grab minus driver stamp, over those taken
        self._changed = False
        self._last: float | None = None  # the last stamp given
        self._last_driver: float | None = None  # the last driver stamp taken

    def stamp(self, grab_s: float, driver_ms: float) -> Stamp:
        """grab_s: time.monotonic() just after grab() returned; driver_ms: CAP_PROP_POS_MSEC read
        right after it."""
        why = self._refusal(grab_s, driver_ms)
        if why is None:
            t = driver_ms / 1000.0
            delay = grab_s - t
            self.least_delay = delay if self.least_delay is None else min(self.least_delay,
                                                                          delay)
            self._last_driver = t
        else:
            # After the last stamp given: the least delay only falls, and grabs come later.
            t = grab_s - (self.least_delay or 0.0)
        self._say(DRIVER if why is None else GRAB, grab_s, t, why)
        if self._last is not None and t <= self._last:
            # Only at the switch onto the driver's clock after grab-time stamps (class note).
            return Stamp(None, why)
        self._last = t
        return Stamp(t, why)

    def _refusal(self, grab_s: float, driver_ms: float) -> str | None:
        if not math.isfinite(driver_ms) or driver_ms <= 0:
            return f"the driver gives no stamp ({driver_ms:g})"
        driver_s = driver_ms / 1000.0
        # Both are CLOCK_MONOTONIC and the kernel stamps the buffer before dequeuing it, so a
        # true stamp is never after the grab: no tolerance is needed, and none is given.
        if driver_s > grab_s:
            return f"stamp {driver_s - grab_s:.3f} s after grab: not CLOCK_MONOTONIC"
        if grab_s - driver_s > MAX_AGE_S:
            return f"stamp {grab_s - driver_s:.3g} s before grab: not CLOCK_MONOTONIC"
        if self._last_driver is not None and driver_s <= self._last_driver:
            # A repeated stamp, or one before the last one the driver gave: a capture moment
            # comes after the one before it.
            return f"stamp {self._last_driver - driver_s:.3f} s not after the driver's last"
        return None

    def _say(self, using: str, grab_s: float, t: float, why: str | None) -> None:
        before, self.using = self.using, using
        if before == using or (before is not None and self._changed):
            return
        if before is not None:
            self._changed = True
        again = "; not logged again, counted as stamp_refused" if before else ""
        if using == DRIVER:
            log.info("%s: frames %sstamped with the driver's buffer time (CLOCK_MONOTONIC; "
                     "this one %.1f ms before grab returned)%s", self.name,
                     "now " if before else "", 1000 * (grab_s - t), again,
                     extra={"DEVICE": self.name, "FRAME_STAMP": using})
        elif before is None:
            log.warning("%s: frames stamped when grab() returns, late by the camera's latency "
                        "and queue: %s", self.name, why,
                        extra={"DEVICE": self.name, "FRAME_STAMP": using})
        else:
            log.warning("%s: a frame's driver stamp refused (%s): such frames are stamped at "
                        "grab less the least delay seen (%.1f ms)%s", self.name, why,
                        1000 * (grab_s - t), again,
                        extra={"DEVICE": self.name, "FRAME_STAMP": using})
