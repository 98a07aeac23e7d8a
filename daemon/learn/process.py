"""The learner in its own process, the schedule that drives it, and the supervision that keeps
it running.

Training is the one heavy stage (tens of ms a step, six steps a second), so it runs in a process
of its own: it cannot stall capture, detection or inference, and it gets its own core. The main
process owns the schedule — which anterior frame gets a step, when to export, when to checkpoint
— and sends it down one ordered channel together with the labels, so the child does exactly the
same work in the same order on every run with the same input.

    main:  label / step / export / checkpoint / stop ──► child: Trainer
    main ◄── ready / alive / stepped / published (+ the model) / checkpointed / error / stopped

Exports travel back over the pipe and serve from memory; only the model serving at a checkpoint
is written to disk (docs/service.md, "Storage"). In replay (`deterministic`), a model exported
at step s serves from scheduled step s + handoff_steps, and the main process waits for it if the
child is behind, so the events do not depend on how fast either side ran; a learner that dies is
an error. Live, the main process never waits: a step the child has no time for is skipped
(counted), and a child that dies or goes silent is restarted with backoff and resumes from its
checkpoint, while the last model keeps serving and labels wait in a bounded queue."""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from daemon.config import LearnConfig
from daemon.errors import EX_DATAERR, VegbotError

log = logging.getLogger("vegbot.learn")

# Steps the child may be behind before the main process waits (replay) or skips (live).
MAX_BACKLOG = 12
START_TIMEOUT_S = 120.0
# The unit's TimeoutStopSec is 20 s: the final checkpoint gets this long, then the child is killed
# (its previous checkpoint is whole), leaving time for the threads and the audit log.
STOP_TIMEOUT_S = 8.0
HEARTBEAT_S = 1.0  # the child says it is alive at least this often
SILENT_S = 30.0  # a child silent this long (a checkpoint takes < 1 s) is hung: killed, restarted
RESTART_MIN_S = 1.0
RESTART_MAX_S = 60.0
HEALTHY_S = 300.0  # alive this long after a restart: the backoff starts again from RESTART_MIN_S
HELD_LABELS = 256  # labels waiting for the child (≈ 55 KB each at defaults); the oldest go first


class LearnerError(VegbotError):
    exit_code = EX_DATAERR  # what stops a learner from starting is its state: a bad checkpoint


@dataclass
class LearnerStats:
    scheduled: int = 0  # steps sent to the child
    done: int = 0  # steps the child reported
    skipped: int = 0  # live: steps dropped because the child was behind or down
    exports: int = 0
    checkpoints: int = 0
    checkpoints_skipped: int = 0  # disk (nearly) full
    restarts: int = 0
    labels_dropped: int = 0  # pushed out of the held queue while the child was down or slow
    step_seconds: deque[float] = field(default_factory=lambda: deque(maxlen=200))
    losses: deque[float] = field(default_factory=lambda: deque(maxlen=200))
    waited_s: float = 0.0  # replay: time the main process spent waiting for the child


def _child_main(
    cfg: LearnConfig, state_dir: str, resume: bool, live: bool, inbox: Any, outbox: Any
) -> None:
    # Ctrl-C reaches the whole process group and systemd signals the whole cgroup: the parent
    # decides when the learner stops, after it has written its checkpoint.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    parent = os.getppid()
    try:
        from daemon.learn.trainer import CheckpointError, ExportError, Trainer
        from daemon.storage import StorageLow, is_disk_full

        trainer = Trainer(cfg, Path(state_dir))
        resumed = False
        try:
            resumed = trainer.load_checkpoint() if resume else False
        except CheckpointError as e:
            if not live:
                raise
            # Live, the daemon must keep working: start afresh, keep the old file for a person.
            aside = trainer.set_aside_checkpoint()
            outbox.send(("warning", f"{e}; set aside as {aside.name}, learning starts afresh"))
            trainer = Trainer(cfg, Path(state_dir))
        outbox.send(("ready", trainer.step_count, trainer.version, resumed))
        said = time.monotonic()
        while True:
            if not inbox.poll(HEARTBEAT_S) and os.getppid() != parent:
                return  # the daemon was killed: nobody will stop us
            if time.monotonic() - said >= HEARTBEAT_S:
                outbox.send(("alive",))
                said = time.monotonic()
            if not inbox.poll(0):
                continue
            msg = inbox.recv()
            kind = msg[0]
            if kind == "label":
                trainer.add(msg[1], msg[2], msg[3])
            elif kind == "step":
                r = trainer.step(msg[1])
                outbox.send(("stepped", trainer.step_count, r.loss if r else None,
                             r.seconds if r else 0.0))
            elif kind == "export":
                t0 = time.perf_counter()
                try:
                    m = trainer.export(msg[1], persist=False)
                except ExportError as e:
                    outbox.send(("export_failed", msg[1], str(e)))
                    continue
                assert trainer.exported is not None
                outbox.send(("published", m, trainer.exported.model, time.perf_counter() - t0))
            elif kind == "checkpoint":
                try:
                    trainer.save_checkpoint(memory=msg[1])
                except (StorageLow, OSError) as e:
                    if isinstance(e, OSError) and not is_disk_full(e):
                        raise
                    outbox.send(("checkpoint_skipped", trainer.step_count, str(e)))
                else:
                    outbox.send(("checkpointed", trainer.step_count, msg[1]))
            elif kind == "stop":
                outbox.send(("stopped", trainer.step_count))
                return
    except (EOFError, BrokenPipeError):
        return  # the parent closed the channel: it has given up on this child
    except Exception as e:  # reported to the parent, which logs it with context
        with contextlib.suppress(OSError):
            outbox.send(("error", f"{type(e).__name__}: {e}"))


class _Mailbox:
    """Messages for the child, sent by a thread of our own so that a slow, hung or dead child
    never blocks the processing thread. Everything but labels is small and bounded by the
    schedule; labels beyond `max_labels` push out the oldest one (counted)."""

    def __init__(self, max_labels: int) -> None:
        self.max_labels = max_labels
        self.dropped = 0
        self._items: deque[tuple[Any, ...]] = deque()
        self._labels = 0
        self._cond = threading.Condition()
        self._conn: Any = None
        self._thread: threading.Thread | None = None

    def put(self, msg: tuple[Any, ...]) -> None:
        with self._cond:
            if msg[0] == "label":
                if self._labels >= self.max_labels:
                    oldest = next(i for i, m in enumerate(self._items) if m[0] == "label")
                    del self._items[oldest]
                    self._labels -= 1
                    self.dropped += 1
                self._labels += 1
            self._items.append(msg)
            self._cond.notify()

    def attach(self, conn: Any) -> None:
        """Start delivering to a new child; what was scheduled for the last one, but labels, is
        void (the new child resumes from its checkpoint and gets its own schedule)."""
        with self._cond:
            self._items = deque(m for m in self._items if m[0] == "label")
            self._conn = conn
            self._thread = threading.Thread(target=self._send_loop, args=(conn,),
                                            name="vegbot-learner-send", daemon=True)
            self._thread.start()

    def detach(self) -> None:
        with self._cond:
            conn, self._conn = self._conn, None
            self._cond.notify_all()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=5)  # a write to a dead child fails at once (EPIPE)
        if conn is not None:
            conn.close()

    def _send_loop(self, conn: Any) -> None:
        while True:
            with self._cond:
                while self._conn is conn and not self._items:
                    self._cond.wait()
                if self._conn is not conn:
                    return
                msg = self._items.popleft()
                if msg[0] == "label":
                    self._labels -= 1
            try:
                conn.send(msg)
            except (OSError, ValueError):  # the child died; the parent notices on its own
                return


class LearnerProcess:
    def __init__(
        self,
        cfg: LearnConfig,
        state_dir: Path,
        fps: float,
        *,
        resume: bool = False,
        deterministic: bool = True,
        on_model: Callable[[Any, bytes], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.fps = fps
        self.state_dir = Path(state_dir)
        self.deterministic = deterministic
        self.on_model = on_model  # hands each published model (manifest, bytes) to inference
        self.stats = LearnerStats()
        self._ctx = mp.get_context("spawn")  # fork would copy the camera and ORT threads' state
        self._mailbox = _Mailbox(HELD_LABELS)
        self._labels_since = {"export": 0, "checkpoint": 0, "memory": 0}
        self._labelled = False  # no steps before the first label of this run
        self._last_step_frame: int | None = None
        self._last_export = (0, 0.0)  # (step, belt time) of the last scheduled export
        self._last_checkpoint = 0.0  # belt time of the last scheduled checkpoint
        self._last_memory = 0.0
        self._belt_t = 0.0
        self._exports: deque[tuple[int, int]] = deque()  # (version, scheduled step), in order
        self.published: dict[int, int] = {}  # version -> step, as the child reports them
        self.failed: set[int] = set()  # exports the child refused to publish
        self.error: str | None = None
        self.alive = True  # False once stopped, or (replay) failed
        self.state = "starting"  # starting, running, down (live: waiting to restart), stopped
        self._backoff = RESTART_MIN_S
        self._restart_at = 0.0
        self._storage_low = False
        self._spawn(resume)
        msg = self._get(START_TIMEOUT_S)
        while msg[0] == "warning":
            log.error("learner: %s", msg[1])
            msg = self._get(START_TIMEOUT_S)
        if msg[0] != "ready":
            self._proc.join(timeout=10)
            raise LearnerError(f"learner: {msg[1] if len(msg) > 1 else msg}")
        self._ready(msg, first=True)

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def _spawn(self, resume: bool) -> None:
        inbox_rx, inbox_tx = self._ctx.Pipe(duplex=False)
        outbox_rx, outbox_tx = self._ctx.Pipe(duplex=False)
        self._proc = self._ctx.Process(
            target=_child_main,
            args=(self.cfg, str(self.state_dir), resume, not self.deterministic, inbox_rx,
                  outbox_tx),
            name="vegbot-learner",
            daemon=True,
        )
        self._proc.start()
        # Only the child holds these ends now: its death is an EOF here and an EPIPE there.
        inbox_rx.close()
        outbox_tx.close()
        self._rx = outbox_rx
        self._mailbox.attach(inbox_tx)
        self._heard = self._started = time.monotonic()
        self.state = "starting"

    def _ready(self, msg: tuple[Any, ...], first: bool) -> None:
        _, step, version, resumed = msg
        self.state = "running"
        self.stats.scheduled = self.stats.done = step
        self._last_export = (step, self._belt_t)
        if first:
            self._next_version = version + 1
            if resumed:
                log.info("learner resumed at step %d, model %d", step, version)
                if version:  # the model it had published serves until the next export
                    self._exports.append((version, step - self.cfg.handoff_steps))
                    self.published[version] = step
        else:
            # Versions only go up: the parent numbers exports, whatever the checkpoint says.
            self._next_version = max(self._next_version, version + 1)
            log.warning("learner process %d restarted (restart %d): resumed at step %d",
                        self._proc.pid, self.stats.restarts, step,
                        extra={"LEARNER_EVENT": "restarted", "LEARNER_STEP": step})

    # -- the schedule ---------------------------------------------------------------------

    def label(self, frame: int, removed: bool, crops: np.ndarray) -> None:
        if self.state == "stopped" or not self.alive:
            return
        self._mailbox.put(("label", frame, removed, crops))
        self._labelled = True
        self.stats.labels_dropped = self._mailbox.dropped
        for k in self._labels_since:
            self._labels_since[k] += 1

    def tick(self, frame: int, t: float) -> None:
        """Called once per anterior frame; sends the steps, exports and checkpoints due."""
        self._belt_t = t
        self.poll()
        if self.state != "running" or not self._labelled:
            return
        last = self._last_step_frame
        if last is not None and frame - last < self.cfg.step_every_frames:
            return
        self._last_step_frame = frame
        # Checkpoints are due by belt time, whether or not the child keeps up with the steps.
        if self._labels_since["checkpoint"] and t - self._last_checkpoint >= \
                self.cfg.checkpoint_every_s:
            memory = bool(self._labels_since["memory"]) and \
                t - self._last_memory >= self.cfg.memory_every_s
            self._checkpoint(memory)
            self._last_checkpoint = t
            if memory:
                self._last_memory = t
        if self.stats.scheduled - self.stats.done >= MAX_BACKLOG:
            if not self.deterministic:
                self.stats.skipped += 1
                return
            self._wait(lambda: self.stats.scheduled - self.stats.done < MAX_BACKLOG)
            if self.state != "running":
                return
        self._mailbox.put(("step", frame))
        self.stats.scheduled += 1
        step, at = self._last_export
        # Exports only when labels came since the last one: an idle belt publishes nothing.
        if self._labels_since["export"] and (
                self.stats.scheduled - step >= self.cfg.export_every_steps
                or t - at >= self.cfg.export_every_s):
            self._exports.append((self._next_version, self.stats.scheduled))
            self._mailbox.put(("export", self._next_version))
            self._next_version += 1
            self._last_export = (self.stats.scheduled, t)
            self._labels_since["export"] = 0

    def _checkpoint(self, memory: bool) -> None:
        self._mailbox.put(("checkpoint", memory))
        self._labels_since["checkpoint"] = 0
        if memory:
            self._labels_since["memory"] = 0

    def serving_version(self) -> int:
        """Replay: the model that serves a prediction made now (0: none yet), waiting for the
        child to publish it if need be."""
        due = [v for v, s in self._exports if s + self.cfg.handoff_steps <= self.stats.scheduled]
        for version in reversed(due):
            if version not in self.published and version not in self.failed:
                self._wait(partial(self._settled, version))
            if version in self.published:
                self._forget_before(version)
                return version
        return 0

    def _settled(self, version: int) -> bool:
        return version in self.published or version in self.failed or not self.alive

    def _forget_before(self, version: int) -> None:
        """Exports older than the one serving can never serve again: forget them, so these
        lists stay a few entries long over a year of exports."""
        while self._exports and self._exports[0][0] < version:
            v, _ = self._exports.popleft()
            self.published.pop(v, None)
            self.failed.discard(v)

    # -- talking to the child ---------------------------------------------------------------

    def _get(self, timeout: float) -> tuple[Any, ...]:
        """The child's next message; LearnerError if it dies or stays silent for `timeout`."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                if self._rx.poll(min(0.5, max(0.0, deadline - time.monotonic()))):
                    msg: tuple[Any, ...] = self._rx.recv()
                    self._heard = time.monotonic()
                    return msg
            except (EOFError, OSError):
                pass  # the child is gone; exitcode says how
            else:
                if self._proc.is_alive() and time.monotonic() < deadline:
                    continue
            self._proc.join(timeout=1)
            code = self._proc.exitcode
            what = f"exited with code {code}" if code is not None else \
                f"silent for {timeout:.0f} s"
            raise LearnerError(f"learner process {self._proc.pid} {what}")

    def poll(self) -> None:
        """Handle what the child sent; notice a dead or hung child; restart it when due."""
        now = time.monotonic()
        if self.state == "down":
            if now >= self._restart_at:
                self._spawn(resume=True)
            return
        if self.state not in ("starting", "running"):
            return
        try:
            while self._rx.poll(0):
                self._handle(self._rx.recv())
                self._heard = now
        except (EOFError, OSError):
            self._died(f"exited with code {self._wait_exit()}")
            return
        if self.state not in ("starting", "running"):
            return
        if not self._proc.is_alive():
            self._died(f"exited with code {self._wait_exit()}")
        elif now - self._heard > (START_TIMEOUT_S if self.state == "starting" else SILENT_S):
            self._proc.kill()
            self._died(f"silent for {now - self._heard:.0f} s, killed")
        elif self.state == "running" and now - self._started >= HEALTHY_S:
            self._backoff = RESTART_MIN_S

    def _wait_exit(self) -> int | None:
        self._proc.join(timeout=1)
        return self._proc.exitcode

    def _died(self, how: str) -> None:
        pid = self._proc.pid
        self._mailbox.detach()
        self._rx.close()
        if self._proc.is_alive():
            self._proc.kill()
        self._proc.join(timeout=5)
        if self.deterministic:
            self.error = self.error or f"learner process {pid} {how}"
            self.alive = False
            self.state = "stopped"
            log.error("%s", self.error)
            return
        self.state = "down"
        self._restart_at = time.monotonic() + self._backoff
        self.stats.restarts += 1
        log.error(
            "learner process %d %s%s; restarting it in %.0f s from its checkpoint, model %s "
            "keeps serving", pid, how, f" ({self.error})" if self.error else "", self._backoff,
            max(self.published, default="none"),
            extra={"LEARNER_EVENT": "died", "LEARNER_PID": pid},
        )
        self.error = None
        self._backoff = min(2 * self._backoff, RESTART_MAX_S)

    def _wait(self, done: Callable[[], bool]) -> None:
        t0 = time.perf_counter()
        while not done() and self.alive and self.state == "running":
            try:
                self._handle(self._get(SILENT_S))
            except LearnerError as e:
                self._died(str(e).split(" ", 3)[-1])
        self.stats.waited_s += time.perf_counter() - t0

    def _handle(self, msg: tuple[Any, ...]) -> None:
        kind = msg[0]
        if kind == "stepped":
            self.stats.done += 1
            if msg[2] is not None:
                self.stats.losses.append(msg[2])
                self.stats.step_seconds.append(msg[3])
        elif kind == "published":
            _, manifest, model, seconds = msg
            self.published[manifest.version] = manifest.step
            self.stats.exports += 1
            if self.on_model is not None:
                self.on_model(manifest, model)
            log.info(
                "model %d published (step %d): ONNX Runtime vs torch max |diff| %.2g, %.0f ms",
                manifest.version, manifest.step, manifest.parity, 1000 * seconds,
                extra={"MODEL_VERSION": manifest.version, "PARITY": f"{manifest.parity:.3g}"},
            )
        elif kind == "export_failed":
            self.failed.add(msg[1])
            log.error("model %d not published, the previous one keeps serving: %s",
                      msg[1], msg[2], extra={"MODEL_VERSION": msg[1]})
        elif kind == "checkpointed":
            self.stats.checkpoints += 1
            if self._storage_low:
                self._storage_low = False
                log.warning("checkpoints written again (%d were skipped)",
                            self.stats.checkpoints_skipped, extra={"STORAGE_EVENT": "ok"})
        elif kind == "checkpoint_skipped":
            self.stats.checkpoints_skipped += 1
            self._labels_since["checkpoint"] += 1  # still owed: retried at the next due time
            if not self._storage_low:
                self._storage_low = True
                log.error("checkpoint skipped, learning and serving go on: %s", msg[2],
                          extra={"STORAGE_EVENT": "low"})
        elif kind == "ready":
            self._ready(msg, first=False)
        elif kind == "warning":
            log.error("learner: %s", msg[1])
        elif kind == "error":
            self.error = msg[1]
            log.error("learner failed: %s", msg[1])
        elif kind == "stopped":
            self.state = "stopped"
            self.alive = False

    def close(self) -> None:
        """Checkpoint and stop the child within STOP_TIMEOUT_S; what it learned survives in
        STATE (a child that cannot finish is killed: its previous checkpoint is whole)."""
        if self.state in ("starting", "running"):
            # Whatever came since the last checkpoint is kept; the memory too at a clean stop.
            self._mailbox.put(("checkpoint", True))
            self._mailbox.put(("stop",))
            deadline = time.monotonic() + STOP_TIMEOUT_S
            while self.state in ("starting", "running") and time.monotonic() < deadline:
                try:
                    self._handle(self._get(max(0.1, deadline - time.monotonic())))
                except LearnerError:
                    break
            if self.state != "stopped":
                log.error("learner process %d did not stop in %.0f s; killed (its last "
                          "checkpoint is kept)", self._proc.pid, STOP_TIMEOUT_S)
        self.state = "stopped"
        self.alive = False
        self._proc.join(timeout=2)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()
        self._mailbox.detach()
        self._rx.close()
        if self.deterministic and self.error:
            raise LearnerError(f"learner failed: {self.error}")
