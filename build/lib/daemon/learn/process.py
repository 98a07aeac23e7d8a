"""The learner in its own process, and the schedule that drives it.

Training is the one heavy stage (tens of ms a step, six steps a second), so it runs in a process
of its own: it cannot stall capture, detection or inference, and it gets its own core. The main
process owns the schedule — which anterior frame gets a step, when to export, when to checkpoint
— and sends it down one ordered queue together with the labels, so the child does exactly the
same work in the same order on every run with the same input.

    main:  label / step / export / checkpoint / stop ──► child: Trainer
    main ◄── ready / stepped / published / checkpointed / error / stopped

In replay (`deterministic`), a model exported at step s serves from scheduled step
s + handoff_steps, and the main process waits for it if the child is behind, so the events do not
depend on how fast either side ran. Live, the main process never waits: a step the child has no
time for is skipped (counted), and inference picks up whatever model is newest."""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import queue
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from daemon.config import LearnConfig
from daemon.errors import EX_DATAERR, VegbotError

log = logging.getLogger("vegbot.learn")

# Steps the child may be behind before the main process waits (replay) or skips (live).
MAX_BACKLOG = 12
START_TIMEOUT_S = 120.0
STOP_TIMEOUT_S = 60.0


class LearnerError(VegbotError):
    exit_code = EX_DATAERR  # what stops a learner from starting is its state: a bad checkpoint


@dataclass
class LearnerStats:
    scheduled: int = 0  # steps sent to the child
    done: int = 0  # steps the child reported
    skipped: int = 0  # live: steps dropped because the child was behind
    exports: int = 0
    checkpoints: int = 0
    step_seconds: list[float] = field(default_factory=list)  # recent child step times
    losses: list[float] = field(default_factory=list)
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

        trainer = Trainer(cfg, Path(state_dir))
        resumed = False
        try:
            resumed = trainer.load_checkpoint() if resume else False
        except CheckpointError as e:
            if not live:
                raise
            # Live, the daemon must keep working: start afresh, keep the old file for a person.
            aside = trainer.set_aside_checkpoint()
            outbox.put(("warning", f"{e}; set aside as {aside.name}, learning starts afresh"))
            trainer = Trainer(cfg, Path(state_dir))
        outbox.put(("ready", trainer.step_count, trainer.version, resumed))
        while True:
            try:
                msg = inbox.get(timeout=1.0)
            except queue.Empty:
                if os.getppid() != parent:  # the daemon was killed: nobody will stop us
                    return
                continue
            kind = msg[0]
            if kind == "label":
                trainer.add(msg[1], msg[2], msg[3])
            elif kind == "step":
                r = trainer.step(msg[1])
                outbox.put(("stepped", trainer.step_count, r.loss if r else None,
                            r.seconds if r else 0.0))
            elif kind == "export":
                t0 = time.perf_counter()
                try:
                    m = trainer.export(msg[1])
                except ExportError as e:
                    outbox.put(("export_failed", msg[1], str(e)))
                    continue
                outbox.put(("published", m.version, m.step, m.parity, time.perf_counter() - t0))
            elif kind == "checkpoint":
                trainer.save_checkpoint()
                outbox.put(("checkpointed", trainer.step_count))
            elif kind == "stop":
                outbox.put(("stopped", trainer.step_count))
                return
    except Exception as e:  # reported to the parent, which logs it with context
        outbox.put(("error", f"{type(e).__name__}: {e}"))


class LearnerProcess:
    def __init__(
        self,
        cfg: LearnConfig,
        state_dir: Path,
        fps: float,
        *,
        resume: bool = False,
        deterministic: bool = True,
    ) -> None:
        self.cfg = cfg
        self.fps = fps
        self.deterministic = deterministic
        self.stats = LearnerStats()
        ctx = mp.get_context("spawn")  # fork would copy the camera and ORT threads' state
        self._inbox = ctx.Queue()
        self._outbox = ctx.Queue()
        self._proc = ctx.Process(
            target=_child_main,
            args=(cfg, str(state_dir), resume, not deterministic, self._inbox, self._outbox),
            name="vegbot-learner",
            daemon=True,
        )
        self._proc.start()
        self._labelled = False
        self._last_step_frame: int | None = None
        self._last_export = (0, 0.0)  # (step, belt time) of the last scheduled export
        self._exports: list[tuple[int, int]] = []  # (version, scheduled step) in order
        self.published: dict[int, int] = {}  # version -> step, as the child reports them
        self.failed: set[int] = set()  # exports the child refused to publish
        self.error: str | None = None
        self.alive = True
        msg = self._get(START_TIMEOUT_S)
        while msg[0] == "warning":
            log.error("learner: %s", msg[1])
            msg = self._get(START_TIMEOUT_S)
        if msg[0] != "ready":
            self._proc.join(timeout=10)
            raise LearnerError(f"learner: {msg[1] if len(msg) > 1 else msg}")
        _, step, version, resumed = msg
        self.stats.scheduled = self.stats.done = step
        self._next_version = version + 1
        self._last_export = (step, 0.0)
        if resumed:
            log.info("learner resumed at step %d, model %d", step, version)
            if version:  # the model it had published serves until the next export
                self._exports.append((version, step - cfg.handoff_steps))
                self.published[version] = step

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    # -- the schedule ---------------------------------------------------------------------

    def label(self, frame: int, removed: bool, crops: np.ndarray) -> None:
        if self._send(("label", frame, removed, crops)):
            self._labelled = True

    def tick(self, frame: int, t: float) -> None:
        """Called once per anterior frame; sends the steps and exports that fall due."""
        self.poll()
        if not self._labelled or not self.alive:
            return
        last = self._last_step_frame
        if last is not None and frame - last < self.cfg.step_every_frames:
            return
        self._last_step_frame = frame
        if self.stats.scheduled - self.stats.done >= MAX_BACKLOG:
            if not self.deterministic:
                self.stats.skipped += 1
                return
            self._wait(lambda: self.stats.scheduled - self.stats.done < MAX_BACKLOG)
        self._send(("step", frame))
        self.stats.scheduled += 1
        step, at = self._last_export
        if (self.stats.scheduled - step >= self.cfg.export_every_steps
                or t - at >= self.cfg.export_every_s):
            self._exports.append((self._next_version, self.stats.scheduled))
            self._send(("export", self._next_version))
            self._next_version += 1
            self._last_export = (self.stats.scheduled, t)
        if self.stats.scheduled % self.cfg.checkpoint_every_steps == 0:
            self._send(("checkpoint",))

    def serving_version(self) -> int:
        """Replay: the model that serves a prediction made now (0: none yet), waiting for the
        child to publish it if need be."""
        due = [v for v, s in self._exports if s + self.cfg.handoff_steps <= self.stats.scheduled]
        for version in reversed(due):
            if version not in self.published and version not in self.failed:
                self._wait(lambda v=version: v in self.published or v in self.failed
                           or not self.alive)
            if version in self.published:
                return version
        return 0

    # -- talking to the child ---------------------------------------------------------------

    def _send(self, msg: tuple[Any, ...]) -> bool:
        if not self.alive:
            return False
        self._inbox.put(msg)
        return True

    def _get(self, timeout: float) -> tuple[Any, ...]:
        try:
            msg: tuple[Any, ...] = self._outbox.get(timeout=timeout)
            return msg
        except queue.Empty:
            code = self._proc.exitcode
            raise LearnerError(
                f"learner process silent for {timeout:.0f} s (exit code {code})"
            ) from None

    def poll(self) -> None:
        while True:
            try:
                msg = self._outbox.get_nowait()
            except queue.Empty:
                return
            self._handle(msg)

    def _wait(self, done: Any) -> None:
        t0 = time.perf_counter()
        while not done() and self.alive:
            self._handle(self._get(STOP_TIMEOUT_S))
        self.stats.waited_s += time.perf_counter() - t0

    def _handle(self, msg: tuple[Any, ...]) -> None:
        kind = msg[0]
        if kind == "stepped":
            self.stats.done += 1
            if msg[2] is not None:
                self.stats.losses = (self.stats.losses + [msg[2]])[-200:]
                self.stats.step_seconds = (self.stats.step_seconds + [msg[3]])[-200:]
        elif kind == "published":
            _, version, step, parity, seconds = msg
            self.published[version] = step
            self.stats.exports += 1
            log.info(
                "model %d published (step %d): ONNX Runtime vs torch max |diff| %.2g, %.0f ms",
                version, step, parity, 1000 * seconds,
                extra={"MODEL_VERSION": version, "PARITY": f"{parity:.3g}"},
            )
        elif kind == "export_failed":
            self.failed.add(msg[1])
            log.error("model %d not published, the previous one keeps serving: %s",
                      msg[1], msg[2], extra={"MODEL_VERSION": msg[1]})
        elif kind == "checkpointed":
            self.stats.checkpoints += 1
        elif kind == "error":
            self.error = msg[1]
            self.alive = False
            log.error("learner stopped: %s", msg[1])
        elif kind == "stopped":
            self.alive = False

    def close(self) -> None:
        """Checkpoint and stop the child; what it learned survives in STATE."""
        if self.alive:
            self._send(("checkpoint",))
            self._send(("stop",))
            deadline = time.monotonic() + STOP_TIMEOUT_S
            while self.alive and time.monotonic() < deadline:
                try:
                    self._handle(self._get(max(0.1, deadline - time.monotonic())))
                except LearnerError:
                    break
        self._proc.join(timeout=5)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()
        self._inbox.cancel_join_thread()  # a dead child leaves messages nobody will read
        self._inbox.close()
        self._outbox.close()
        if self.deterministic and self.error:
            raise LearnerError(f"learner failed: {self.error}")
