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

from daemon.config import LearnConfig
from daemon.events import PredictionEvent
from daemon.learn.process import LearnerProcess
from daemon.serve.infer import InferenceThread, Prediction, Predictor
from daemon.serve.modelstore import ModelStore
from daemon.serve.preprocess import prepare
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
    ) -> None:
        self.cfg = cfg
        self.deterministic = deterministic
        predictor = Predictor(ModelStore(state_dir / "models"), cfg.infer_threads)
        self.learner = LearnerProcess(
            cfg, state_dir, fps, resume=resume, deterministic=deterministic,
            on_model=predictor.offer,
        )
        self.inference = InferenceThread(predictor)
        self.anterior_frame = 0
        self.predictions = 0
        # Asked for, not yet written: (track, frame, t) and the inference thread's answer.
        self._pending: list[tuple[tuple[int, int, float], Future[Prediction]]] = []

    @property
    def model(self) -> int:
        """The version serving now (0: none yet)."""
        return self.inference.predictor.version

    def on_anterior_frame(self, frame: int, t: float) -> None:
        self.anterior_frame = frame
        self.learner.tick(frame, t)

    def predict(self, track: TrackSummary, frame: int, t: float) -> None:
        if len(track.crops) < self.cfg.min_crops:
            return
        version = self.learner.serving_version() if self.deterministic else None
        future = self.inference.submit(prepare(track.crops, self.cfg.input_size), version)
        self._pending.append(((track.id, frame, t), future))

    def on_label(self, track: TrackSummary, removed: bool) -> None:
        if track.crops:
            self.learner.label(
                self.anterior_frame, removed, prepare(track.crops, self.cfg.input_size)
            )

    def events(self) -> list[PredictionEvent]:
        """Finished predictions, in the order they were asked for. Replay waits for each, so the
        event stream is the same on every run; live takes only those already done."""
        out: list[PredictionEvent] = []
        while self._pending:
            (track, frame, t), future = self._pending[0]
            if not (self.deterministic or future.done()):
                break
            self._pending.pop(0)
            p = future.result()
            out.append(
                {
                    "type": "prediction",
                    "track": track,
                    "frame": frame,
                    "t": round(t, 4),
                    "p_remove": round(p.p_remove, 4),
                    "model": p.model,
                }
            )
            self.predictions += 1
        return out

    def close(self) -> list[PredictionEvent]:
        """The last predictions, then stop inference and checkpoint the learner."""
        self.deterministic = True  # wait for what is still in flight
        out = self.events()
        self.inference.close()
        self.learner.close()
        return out
