"""The live daemon's wiring: two capture threads, one processing thread, and the main thread that
talks to systemd.

    capture:anterior ─┐ (drop-oldest queues)
                      ├─► merge (time order) ─► Pipeline.process ─► labels ─► audit, events, log
    capture:posterior ┘
    main: signals, READY / WATCHDOG / STATUS / STOPPING

The processing thread alone owns the pipeline, and it flushes it on every way out (stop, end of
footage, a camera gone), so labels already decided reach the audit log before the exit."""

from __future__ import annotations

import functools
import logging
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

from daemon.config import Config
from daemon.errors import EX_IOERR, VegbotError
from daemon.events import EventWriter
from daemon.jets.live import LiveJets, open_jet_outputs
from daemon.runtime.audit import AuditLog, AuditRow
from daemon.runtime.pipeline import CAMERAS, JudgedLabel, Output, Pipeline, build_pipeline
from daemon.runtime.sd_notify import Notifier, watchdog_interval
from daemon.sources.capture import Capture, outages_text
from daemon.sources.merge import EndOfStreams, Merger
from daemon.sources.paced import PacedFileSource
from daemon.sources.reopen import ReopeningCamera
from daemon.sources.source import FrameSource, V4L2Source

log = logging.getLogger("vegbot.live")

STATUS_S = 2.0  # how often STATUS= is refreshed
TRUST_LOG_S = 60.0  # how often the jets' state goes to the journal
# Frames buffered per camera (~0.27 s at 30 fps): enough to ride out a scheduling stall on a
# busy machine, short enough that a processing thread that is really behind drops, not lags.
QUEUE_DEPTH = 8
# systemd/vegbot.service has TimeoutStopSec=20: the threads (the learner's last checkpoint
# included, daemon/learn/process.py STOP_TIMEOUT_S) get this long together, which leaves a few
# seconds to commit the audit log's queued rows and close it, last.
STOP_BUDGET_S = 14.0


class AuditError(VegbotError):
    exit_code = EX_IOERR


def open_live_source(
    source: str, fps: float, camera: str = "", timestamps: str | None = None,
    latency_ms: float = 0.0,
) -> FrameSource:
    """A V4L2 camera for a device (/dev/video*, or a stable /dev/v4l/by-id/ or udev link),
    reopened by its stable name if it is lost, its stamps taken back by latency_ms; otherwise
    recorded footage played at its real rate (whose stamps are what they are)."""
    if source.startswith("/dev/") or source.isdigit():
        opener = functools.partial(V4L2Source, latency_s=latency_ms / 1000.0)
        return ReopeningCamera(source, fps, camera=camera, opener=opener)
    return PacedFileSource(source, fps, timestamps)


@dataclass
class LiveStats:
    frames: int = 0
    per_camera: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CAMERAS, 0))
    labels: int = 0
    removed: int = 0


class Processor:
    """The processing thread: merged frames through the pipeline; labels to audit/events/log."""

    def __init__(
        self, pipe: Pipeline, merger: Merger, audit: AuditLog, events: EventWriter,
        jets: LiveJets | None = None,
    ) -> None:
        self.pipe = pipe
        self.jets = jets
        self.merger = merger
        self.audit = audit
        self.events = events
        self.stats = LiveStats()
        self.error: BaseException | None = None
        self.ended = False  # all footage played
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, name="process", daemon=True)

    def _run(self) -> None:
        try:
            while not self.stop.is_set():
                item = self.merger.next(timeout=0.2)
                if item is None:
                    continue
                name, frame = item
                self._handle(self.pipe.process(name, frame))
                self._forget_unlabellable()
                self.stats.per_camera[name] += 1
                self.stats.frames += 1
        except EndOfStreams:
            self.ended = True
        except BaseException as e:  # re-raised by the main thread once everything is flushed
            self.error = e
        finally:
            self._flush()

    def _flush(self) -> None:
        try:
            self._handle(self.pipe.flush())
        except Exception:
            log.exception("pipeline flush failed; labels decided before it are kept")

    def _handle(self, out: Output) -> None:
        self.events.write_all(out.events)
        for judged in out.labels:
            self._label(judged)

    def _forget_unlabellable(self) -> None:
        """Keep predictions only of tracks the observer may still label. The second track of a
        stitched object is folded into the first and never labelled under its own id; a
        prediction that finishes after its label has nowhere to go. Live, both would stay in
        the ledger for the life of the daemon (replay reports them at the end instead)."""
        self.pipe.ledger.keep_only({tr.id for tr in self.pipe.observer.pending})

    def _label(self, judged: JudgedLabel) -> None:
        label, tr, pred = judged.label, judged.label.track, judged.prediction
        self.stats.labels += 1
        self.stats.removed += label.removed
        served = pred is not None and pred["model"] > 0
        self.audit.record(
            AuditRow(
                track=tr.id,
                posterior_track=None if label.posterior is None else label.posterior.id,
                first_t=round(tr.first_t, 4),
                last_t=round(tr.last_t, 4),
                mark_cm=round(tr.mark_cm, 2),
                across_cm=round(tr.across_cm, 2),
                radius_cm=round(tr.radius_cm, 2),
                label_t=round(label.t, 4),
                label_frame=label.frame,
                removed=label.removed,
                moved=label.moved,
                labelled_at=time.time(),
                prediction=pred["p_remove"] if served and pred is not None else None,
                model_version=str(pred["model"]) if served and pred is not None else None,
                **(self.jets.audit_fields(tr.id) if self.jets is not None else {}),
            )
        )
        verdict = "removed by the worker" if label.removed else "kept"
        log.info(
            "object %d %s",
            tr.id,
            verdict,
            extra={"TRACK": tr.id, "REMOVED": int(label.removed), "CAMERA": "anterior"},
        )


class LiveDaemon:
    """Runs until `stop` is set, all footage has played, or a camera fails; then flushes."""

    def __init__(
        self,
        pipe: Pipeline,
        sources: dict[str, FrameSource],
        audit: AuditLog,
        events: EventWriter,
        notifier: Notifier,
        jets: LiveJets | None = None,
    ) -> None:
        self.wake = threading.Condition()
        self.captures = {n: Capture(n, sources[n], self.wake, QUEUE_DEPTH) for n in CAMERAS}
        self.merger = Merger(self.captures, self.wake)
        self.jets = jets
        self.processor = Processor(pipe, self.merger, audit, events, jets)
        self.audit = audit
        self.notifier = notifier
        self.ready = False
        self.started = False  # from here on the capture threads own (and close) the sources
        self._watchdog_s = watchdog_interval()
        self._pinged_frames = 0
        self._polls_at_ping = 0
        self._next_ping = 0.0
        self._status_at = (time.monotonic(), 0)

    def run(self, stop: threading.Event) -> None:
        base = time.monotonic()
        if self.jets is not None:
            self.jets.start(base)
        self.started = True
        for cap in self.captures.values():
            cap.start(base)
        self.processor.thread.start()
        # Short ticks: READY soon after both cameras deliver, and a ping never more than a
        # tenth of the watchdog interval later than due.
        tick = min((self._watchdog_s or 1.0) / 5, 0.2)
        next_status = time.monotonic() + STATUS_S
        next_trust = time.monotonic() + TRUST_LOG_S
        try:
            while self.processor.thread.is_alive() and not stop.wait(tick):
                self._maybe_ready()
                self._maybe_ping()
                if time.monotonic() >= next_status:
                    self.notifier.status(self.status_line())
                    next_status += STATUS_S
                if self.jets is not None and time.monotonic() >= next_trust:
                    self.jets.log_trust()
                    next_trust += TRUST_LOG_S
                if self.audit.error:
                    raise AuditError(self.audit.error)
        finally:
            self._shutdown()
        if self.processor.error is not None:
            raise self.processor.error

    def _maybe_ready(self) -> None:
        if self.ready or not all(self.processor.stats.per_camera.values()):
            return
        self.ready = True
        log.info("both cameras delivering; observing")
        self.notifier.ready(self.status_line())

    def _maybe_ping(self) -> None:
        # Only a loop that has processed frames since the last ping earns one: a hung pipeline
        # or a stuck merge then gets the unit restarted by systemd. While a camera is being
        # reopened, the merge loop turning is progress enough (both may be gone).
        frames, now = self.processor.stats.frames, time.monotonic()
        polls = self.merger.polls
        if not self.ready or self._watchdog_s is None or now < self._next_ping:
            return
        waiting = bool(self.merger.gone()) and polls > self._polls_at_ping
        if frames > self._pinged_frames or waiting:
            self._pinged_frames, self._polls_at_ping = frames, polls
            self._next_ping = now + self._watchdog_s
            self.notifier.watchdog()

    def status_line(self) -> str:
        now, frames = time.monotonic(), self.processor.stats.frames
        t0, f0 = self._status_at
        self._status_at = (now, frames)
        fps = (frames - f0) / max(now - t0, 1e-6)
        s = self.processor.stats
        objects = self.processor.pipe.track_counts["anterior"]
        line = (
            f"{fps:.1f} frames/s, {objects} objects, {s.labels} labels ({s.removed} removed), "
            f"{self.dropped()} dropped"
        )
        learning = self.processor.pipe.learning
        if learning is not None:
            st = learning.learner.stats
            line += f"; learner step {st.done} ({st.skipped} skipped), model {learning.model}"
            state = learning.learner.state
            if state != "running" or st.restarts:
                line += f"; learner {state}, {st.restarts} restarts"
                if st.labels_dropped:
                    line += f", {st.labels_dropped} labels dropped"
        gone = outages_text(self.captures)
        if gone:
            line += f"; {gone}"
        refused = {n: c.source.stamps_refused() for n, c in self.captures.items()}
        if any(refused.values()):
            # Grab-time stamps are late by the camera's latency: against a camera on driver
            # stamps, the pair's clocks then differ by it (docs/clock.md).
            line += "; frames stamped at grab: " + ", ".join(
                f"{n} {k}" for n, k in refused.items() if k)
        if self.audit.dropped:
            line += f"; {self.audit.dropped} audit rows lost to a full disk"
        if self.jets is not None and self.jets.cfg.jets.mode != "observe":
            line += "; " + self.processor.pipe.jets.status()
        return line

    def dropped(self) -> int:
        return sum(c.dropped for c in self.captures.values()) + self.merger.stats.late

    def _shutdown(self) -> None:
        self.notifier.stopping("stopping: " + self.status_line())
        # Cameras first: frames that keep arriving while the pipeline flushes (a checkpoint,
        # about half a second) would be pushed out of the full queues and counted as dropped.
        for cap in self.captures.values():
            cap.stop()
        deadline = time.monotonic() + STOP_BUDGET_S
        self.processor.stop.set()
        self.processor.thread.join(max(0.1, deadline - time.monotonic()))
        if self.processor.thread.is_alive():
            log.error("processing thread did not finish its flush in %.0f s", STOP_BUDGET_S)
        for cap in self.captures.values():
            if not cap.join(max(0.1, deadline - time.monotonic())):
                log.warning("%s: capture thread did not stop", cap.source.name)
        s = self.processor.stats
        queue_drops = ", ".join(f"{c.dropped} {n}" for n, c in self.captures.items())
        log.info(
            "stopped after %d frames: %d labels (%d removed); dropped %s (queue full), %d late",
            s.frames,
            s.labels,
            s.removed,
            queue_drops,
            self.merger.stats.late,
        )


def run_live(cfg: Config, state_dir: Path, events_path: str | None = None) -> int:
    """`vegbot run`: open everything, run until SIGTERM/SIGINT, flush, close. Returns 0."""
    import cv2

    # One OpenCV thread: the pipeline has a whole frame interval per frame, and extra threads
    # cost ~50 % more CPU for ~20 % less latency (docs/method.md, "CPU").
    cv2.setNumThreads(1)
    sources = _open_sources(cfg)
    audit = events = notifier = None
    daemon: LiveDaemon | None = None
    pipe: Pipeline | None = None
    outputs = None
    try:
        audit = AuditLog(state_dir / "audit.db", config=str(cfg.path), retention=cfg.audit)
        events = EventWriter(events_path)
        notifier = Notifier()
        for name, src in sources.items():
            log.info("%s camera: %s", name, src.describe(), extra={"CAMERA": name})
        # Live always continues from the checkpoint (a restart must not forget), and never
        # waits for the learner.
        pipe = build_pipeline(cfg, state_dir, resume=True, deterministic=False)
        if pipe.learning is not None:
            log.info("learner process %d started", pipe.learning.learner.pid)
        outputs = open_jet_outputs(cfg)
        daemon = LiveDaemon(pipe, sources, audit, events, notifier, LiveJets(pipe, outputs))
        stop = threading.Event()
        with _stop_on_signals(stop) as signals:
            daemon.run(stop)
        if signals.received:
            log.info("%s: stopped", signals.received)
        elif daemon.processor.ended:
            log.info("all footage played")
        return 0
    finally:
        if outputs is not None:
            outputs.close()  # all off, whatever else failed
        started = daemon is not None and daemon.started
        if pipe is not None and not started:
            # Interrupted between the learner's start and the processing thread's (a bad
            # [io], a signal): the thread that would have flushed it never ran.
            _stop_learning(pipe)
        _close(sources, audit, events, notifier, started)
        if events is not None and events.after_close:
            log.error("%d events came after the events file was closed and are lost",
                      events.after_close)


def _stop_learning(pipe: Pipeline) -> None:
    if pipe.learning is None:
        return
    try:
        pipe.learning.close()
    except Exception:
        log.exception("stopping the learner that never got a frame failed")


def _open_sources(cfg: Config) -> dict[str, FrameSource]:
    sources: dict[str, FrameSource] = {}
    try:
        for name in CAMERAS:
            cam = getattr(cfg.cameras, name)
            sources[name] = open_live_source(
                cfg.resolve_source(cam.source), cfg.cameras.fps, name, cfg.timestamps_of(name),
                cam.latency_ms,
            )
    except BaseException:
        for src in sources.values():
            src.close()
        raise
    return sources


def _close(
    sources: dict[str, FrameSource],
    audit: AuditLog | None,
    events: EventWriter | None,
    notifier: Notifier | None,
    started: bool,
) -> None:
    if events is not None:
        events.close()
    if notifier is not None:
        notifier.close()
    if not started:  # otherwise each capture thread has closed its own source
        for src in sources.values():
            src.close()
    if audit is not None:  # last: every label decided before the stop reaches it
        audit.close()
        log.info("%s: %d objects recorded", audit.path, audit.written)


class _stop_on_signals:
    """SIGTERM (systemd stop) and SIGINT (Ctrl-C) set `stop`; the previous handlers come back."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self, stop: threading.Event) -> None:
        self.stop = stop
        self.previous: dict[int, Any] = {}
        self.received = ""  # the signal's name; logged later, not from inside the handler

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.received = signal.Signals(signum).name
        self.stop.set()

    def __enter__(self) -> _stop_on_signals:
        for s in self.SIGNALS:
            self.previous[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self.previous.items():
            signal.signal(s, h)
