"""The wiring: camera frames in, detection and label events out. One place connects the stages;
each stage knows nothing of the others.

    frame ─► detect ─► track ─┬─► crops (anterior) ─► learning: predictions
                              └─► observe (both cameras) ─► labels ─► learning: training
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

from daemon.config import Config
from daemon.jets.stage import JetStage
from daemon.learn.stage import LearningStage
from daemon.observe import Observer
from daemon.sources.source import Frame
from daemon.timebase import Clocks
from daemon.vision.belt import BeltFrame, BeltMotion
from daemon.vision.crops import crop_object
from daemon.vision.detect import Detector
from daemon.vision.track import Tracker, TrackSummary

CAMERAS = ("anterior", "posterior")


@dataclass
class Camera:
    geom: BeltFrame
    detector: Detector
    tracker: Tracker


@dataclass
class Pipeline:
    cfg: Config
    belt: BeltMotion = field(init=False)
    clocks: Clocks = field(init=False)
    observer: Observer = field(init=False)
    cameras: dict[str, Camera] = field(default_factory=dict)
    frames: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CAMERAS, 0))
    detections: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CAMERAS, 0))
    track_counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CAMERAS, 0))
    skipped: dict[str, int] = field(default_factory=dict)  # frames each camera lost, as measured
    learning: LearningStage | None = None

    def __post_init__(self) -> None:
        self.belt = BeltMotion(self.cfg.belt.speed_cm_s)
        self.clocks = Clocks(self.cfg.cameras.fps, self.belt)
        self.jets = JetStage(self.cfg, self.clocks)
        self._ids = itertools.count(1)
        self._last_posterior = (0, 0.0)
        self._last_anterior = (0, 0.0)
        self.observer = Observer(
            self.cfg.observe,
            self.cfg.cameras.distance_cm,
            posterior_half_view_cm=0.0,  # set from the first posterior frame's size
            belt=self.belt,
            settle_cm=self.cfg.observe.settle_s * self.cfg.belt.speed_cm_s,
        )

    def _camera(self, name: str, frame: Frame) -> Camera:
        cam = self.cameras.get(name)
        if cam is not None:
            return cam
        c = self.cfg.cameras
        h, w = frame.image.shape[:2]
        geom = BeltFrame(self.cfg.belt.direction, c.px_per_cm, w, h)
        camcfg = c.anterior if name == "anterior" else c.posterior
        det = Detector(self.cfg.detect, (w, h), camcfg.roi, c.px_per_cm)
        tracker = Tracker(
            name, self.cfg.track, geom, self.belt, self._ids, self.cfg.crops.per_track
        )
        cam = Camera(geom, det, tracker)
        self.cameras[name] = cam
        if name == "posterior":
            self.observer.posterior_half_view_cm = geom.half_view_cm()
        return cam

    def clock(self, name: str, frame: Frame) -> float:
        """The frame's time on the pipeline clock: its stamp plus the frames this camera is
        known to have lost (see Tracker.skipped_frames)."""
        return self.clocks.run_s(frame.t, self.skipped.get(name, 0))

    def process(self, name: str, frame: Frame) -> list[dict[str, Any]]:
        """One frame of one camera; frames must arrive in time order across both cameras."""
        cam = self._camera(name, frame)
        self.frames[name] += 1
        moving = self.belt.speed_cm_s >= self.cfg.detect.freeze_below_cm_s
        blobs = cam.detector.detect(frame.image, learn=moving)
        if blobs is None:
            self.belt.advance(self.clock(name, frame), [])
            return []
        lost = cam.tracker.skipped_frames(self.clock(name, frame), blobs, 1 / self.cfg.cameras.fps)
        self.skipped[name] = self.skipped.get(name, 0) + lost
        t = self.clock(name, frame)
        crops = None
        if name == "anterior":
            size = self.cfg.crops.size
            crops = [None if b.clipped else crop_object(frame.image, b, size) for b in blobs]
        update = cam.tracker.update(frame.index, t, blobs, crops)
        self.belt.advance(t, update.speed_samples)
        events = update.detections
        self.detections[name] += len(events)
        if name == "anterior":
            self._last_anterior = (frame.index, t)
            if self.learning is not None:
                self.learning.on_anterior_frame(frame.index, t)
        self._finished(update.finished, frame.index, t)
        if name == "posterior":
            self._last_posterior = (frame.index, t)
            events += self.observer.update(frame.index, t)
        events += self._learn()
        return events + self._jets(events, t)

    def _jets(self, events: list[dict[str, Any]], t: float) -> list[dict[str, Any]]:
        alive = None if self.learning is None else self.learning.learner.alive
        return self.jets.step(events, self._last_anterior[0], t, alive)

    def _learn(self) -> list[dict[str, Any]]:
        labelled = self.observer.drain_labelled()
        t = self._last_posterior[1]
        # A label the jets may have caused never trains (daemon/jets/stage.py).
        trainable = [(tr, rm) for tr, rm in labelled if self.jets.on_label(tr.id, rm, t)]
        if self.learning is None:
            return []
        for track, removed in trainable:
            self.learning.on_label(track, removed)
        return self.learning.events()

    def _finished(self, tracks: list[TrackSummary], frame: int, t: float) -> None:
        for tr in tracks:
            self.track_counts[tr.camera] += 1
            if tr.camera == "anterior":
                self.jets.on_track(tr)
                if self.learning is not None:
                    self.learning.predict(tr, frame, t)
                self.observer.add_anterior(tr)
            else:
                self.observer.add_posterior(tr)

    def flush(self) -> list[dict[str, Any]]:
        events: list[dict[str, Any]] = []
        for name in CAMERAS:
            cam = self.cameras.get(name)
            if cam is not None:
                update = cam.tracker.flush()
                events += update.detections
                self.detections[name] += len(update.detections)
                last = self._last_anterior if name == "anterior" else self._last_posterior
                self._finished(update.finished, *last)
        events += self.observer.update(*self._last_posterior)
        self.observer.finish()
        events += self._learn()
        if self.learning is not None:
            events += self.learning.close()
        self.jets.flush()
        return events
