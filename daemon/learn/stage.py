"""The learning stage of the pipeline: predict each anterior object, then learn from its label.

    anterior track finished ─► prediction event (inference thread, current model)
    label from the observer ─► crops + label to the learner process
    every anterior frame    ─► the learner's schedule (steps, exports, checkpoints)

Predictions come strictly before labels: an object is predicted when its anterior track ends,
and the observer cannot label it before it has crossed the posterior view."""

from __future__ import annotations

import logging
from concurrent.futures import Future
from pathlib import Path
from typing import Any

from daemon.config import LearnConfig
from daemon.learn.net import prepare
from daemon.learn.process import LearnerProcess
from daemon.learn.recording import Recorder
from daemon.serve.infer import InferenceThread, Prediction, Predictor
from daemon.serve.modelstore import ModelStore
from daemon.vision.track import TrackSummary

log = logging.getLogger("vegbot.learn")


class LearningStage:
    def __init__(
        self,
        cfg: LearnConfig,
        state_dir: Path,
        fps: float,
        *,
        resume: bool = False,
        deterministic: bool = True,
        record: Path | None = None,
    ) -> None:
        """record: write what the learner was given here, for `vegbot study` (replay only)."""
        self.cfg = cfg
        self.deterministic = deterministic
        self.learner = LearnerProcess(
            cfg, state_dir, fps, resume=resume, deterministic=deterministic
        )
        self.inference = InferenceThread(Predictor(ModelStore(state_dir / "models"),
                                                   cfg.infer_threads, cfg.aggregate))
        self.anterior_frame = 0
        self.predictions = 0
        self._pending: list[tuple[dict[str, Any], Future[Prediction]]] = []
        self.recorder = Recorder(record, cfg, fps) if record is not None else None

    @property
    def model(self) -> int:
        """The version serving now (0: none yet)."""
        return self.inference.predictor.version

    def on_anterior_frame(self, frame: int, t: float) -> None:
        self.anterior_frame = frame
        self.learner.tick(frame, t)
        if self.recorder is not None:
            self.recorder.tick(frame, t)

    def predict(self, track: TrackSummary, frame: int, t: float) -> None:
        if self.recorder is not None and track.crops:
            # Before the min_crops test: the study may try another minimum.
            served = self.learner.serving_version() if len(track.crops) >= self.cfg.min_crops else 0
            self.recorder.predict(track.id, frame, t, track.crops, served)
        if len(track.crops) < self.cfg.min_crops:
            return
        version = self.learner.serving_version() if self.deterministic else None
        future = self.inference.submit(prepare(track.crops, self.cfg.input_size), version)
        event = {"type": "prediction", "track": track.id, "frame": frame, "t": round(t, 4)}
        self._pending.append((event, future))

    def on_label(self, track: TrackSummary, removed: bool) -> None:
        if track.crops and self.recorder is not None:
            self.recorder.label(track.id, self.anterior_frame, removed, track.crops)
        if track.crops:
            self.learner.label(
                self.anterior_frame, removed, prepare(track.crops, self.cfg.input_size)
            )

    def events(self) -> list[dict[str, Any]]:
        """Finished predictions, in the order they were asked for. Replay waits for each, so the
        event stream is the same on every run; live takes only those already done."""
        out = []
        while self._pending:
            event, future = self._pending[0]
            if not (self.deterministic or future.done()):
                break
            self._pending.pop(0)
            p = future.result()
            out.append({**event, "p_remove": round(p.p_remove, 4), "model": p.model})
            self.predictions += 1
        return out

    def close(self) -> list[dict[str, Any]]:
        """The last predictions, then stop inference and checkpoint the learner."""
        self.deterministic = True  # wait for what is still in flight
        out = self.events()
        self.inference.close()
        self.learner.close()
        if self.recorder is not None:
            self.recorder.save()
            self.recorder = None
        return out
