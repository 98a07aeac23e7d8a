"""The offline learning study: the learner re-run on a replay's recorded labels, in seconds.

A replay with `--dump-labels` keeps every call the learning stage got (daemon/learn/recording.py).
This module feeds those calls to a Trainer in this process, through the same schedule the
learner process follows (LearnerProcess.tick and serving_version: a step every
step_every_frames anterior frames once a label exists, an export every export_every_steps steps
or export_every_s belt seconds, a model serving from its export step + handoff_steps), and
serves each prediction request with the model that schedule names, in ONNX Runtime, exactly as
the replay did. With the recorded settings the prediction events are the replay's own (tested);
with others they are what that learner would have said about the same objects, seen the same way.

What it cannot change: detection, tracking and labels (the recording holds their output), and
the crop size the pipeline cut (input_size may be anything up to it)."""

from __future__ import annotations

import tempfile
import time
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from checkedtoml import Table, TableError
from daemon.config import LearnConfig, _learn
from daemon.errors import ConfigError
from daemon.learn.recording import LABEL, PREDICT, TICK, Recording
from daemon.learn.trainer import ExportError, Trainer
from daemon.serve.infer import Predictor
from daemon.serve.modelstore import ModelStore
from daemon.serve.preprocess import prepare


@dataclass
class StudyResult:
    predictions: list[dict[str, Any]]  # prediction events, as the replay writes them
    steps: int
    exports: int
    train_s: float  # CPU seconds of this thread in trainer steps (not wall: the machine is shared)
    infer_s: float  # CPU seconds in ONNX Runtime, all predictions
    crops_inferred: int
    seconds: float


def learn_config(recorded: dict[str, Any], settings: list[str]) -> LearnConfig:
    """The recorded [learn] table with KEY=VALUE settings (TOML values) over it, checked the way
    a config file's [learn] is."""
    table = dict(recorded)
    for s in settings:
        key, sep, value = s.partition("=")
        if not sep:
            raise ConfigError(f"--set {s!r}: expected KEY=VALUE, e.g. lr=1e-3")
        try:
            table[key.strip()] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            raise ConfigError(f"--set {s!r}: {value!r} is not a TOML value") from None
    try:
        return _learn(Table({"learn": table}, "").table("learn"))
    except TableError as e:
        raise ConfigError(str(e)) from None


def run_study(rec: Recording, cfg: LearnConfig, state_dir: Path | None = None) -> StudyResult:
    crop_size = int(rec.crops.shape[1]) if len(rec.crops) else cfg.input_size
    if cfg.input_size > crop_size:
        raise ConfigError(
            f"[learn] input_size {cfg.input_size} is larger than the recorded crops "
            f"({crop_size} px): record with a larger [crops] size"
        )
    if state_dir is not None:
        return _run(rec, cfg, Path(state_dir))
    with tempfile.TemporaryDirectory(prefix="vegbot-study-") as tmp:
        return _run(rec, cfg, Path(tmp))


class _Schedule:
    """LearnerProcess.tick and serving_version, without a process (the child is never behind)."""

    def __init__(self, cfg: LearnConfig) -> None:
        self.cfg = cfg
        self.labelled = False
        self.last_step_frame: int | None = None
        self.scheduled = 0
        self.last_export = (0, 0.0)
        self.next_version = 1
        self.exports: list[tuple[int, int]] = []  # (version, scheduled step)
        self.published: set[int] = set()

    def tick(self, frame: int, t: float) -> tuple[bool, int | None]:
        """(step now?, version to export after the step or None)."""
        if not self.labelled:
            return False, None
        last = self.last_step_frame
        if last is not None and frame - last < self.cfg.step_every_frames:
            return False, None
        self.last_step_frame = frame
        self.scheduled += 1
        step, at = self.last_export
        if (self.scheduled - step >= self.cfg.export_every_steps
                or t - at >= self.cfg.export_every_s):
            version = self.next_version
            self.exports.append((version, self.scheduled))
            self.next_version += 1
            self.last_export = (self.scheduled, t)
            return True, version
        return True, None

    def serving(self) -> int:
        due = [v for v, s in self.exports if s + self.cfg.handoff_steps <= self.scheduled]
        for version in reversed(due):
            if version in self.published:
                return version
        return 0


def _run(rec: Recording, cfg: LearnConfig, state_dir: Path) -> StudyResult:
    t_start = time.perf_counter()
    trainer = Trainer(cfg, state_dir)
    predictor = Predictor(ModelStore(state_dir / "models"), cfg.infer_threads, cfg.aggregate)
    schedule = _Schedule(cfg)
    preds: list[dict[str, Any]] = []
    train_s = infer_s = 0.0
    crops_inferred = exports = 0
    for row, t in zip(rec.ops, rec.t, strict=True):
        kind, frame = int(row[0]), int(row[1])
        if kind == TICK:
            step, version = schedule.tick(frame, float(t))
            if step:
                t0 = time.thread_time()
                trainer.step(frame)
                train_s += time.thread_time() - t0
            if version is not None:
                try:
                    trainer.export(version)
                    schedule.published.add(version)
                    exports += 1
                except ExportError:
                    pass  # as live: the version is a gap, the previous model serves
        elif kind == PREDICT:
            crops = rec.crops_of(row)
            if len(crops) < cfg.min_crops:
                continue
            predictor.use(schedule.serving())
            batch = prepare(list(crops), cfg.input_size)
            t0 = time.thread_time()
            p = predictor.predict(batch)
            infer_s += time.thread_time() - t0
            crops_inferred += len(batch)
            preds.append({"type": "prediction", "track": int(row[2]), "frame": frame,
                          "t": round(float(t), 4), "p_remove": round(p.p_remove, 4),
                          "model": p.model})
        elif kind == LABEL:
            trainer.add(frame, bool(row[3]), prepare(list(rec.crops_of(row)), cfg.input_size))
            schedule.labelled = True
    return StudyResult(preds, trainer.step_count, exports, train_s, infer_s, crops_inferred,
                       time.perf_counter() - t_start)


def with_predictions(events: list[dict[str, Any]],
                     predictions: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """A replay's events with its prediction events replaced by the study's, in time order (a
    prediction before a label of the same instant): the ledger that scoring runs the stream
    through (daemon.events.judge_stream) goes by place in the stream, so predictions appended
    at the end would leave every label unpredicted."""
    merged = [e for e in events if e.get("type") != "prediction"] + predictions
    return sorted(merged, key=lambda e: (float(e.get("t", 0.0)), e.get("type") != "prediction"))


def describe(cfg: LearnConfig, recorded: dict[str, Any]) -> str:
    """The settings that differ from the recorded ones, as KEY=VALUE."""
    now = asdict(cfg)
    default = asdict(LearnConfig())
    # A key newer than the recording was at its default there.
    diff = [f"{k}={v}" for k, v in now.items() if recorded.get(k, default[k]) != v]
    return " ".join(diff) if diff else "as recorded"
