"""The pipeline: camera frames in, events and judged labels out. One place connects the stages;
each stage knows nothing of the others.

    frame ─► detect ─► track ─┬─► crops (anterior) ─► learning: predictions ─► ledger
                              └─► observe (both cameras) ─► labels ─┬─► learning: training
                                                                    └─► ledger ─► JudgedLabel
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from daemon.config import Config, DetectConfig, Point, TrackConfig
from daemon.events import Event, PredictionEvent, PredictionLedger
from daemon.jets.stage import JetStage
from daemon.learn.stage import LearningStage
from daemon.observe import Label, Observer
from daemon.sources.source import Frame
from daemon.timebase import Clocks
from daemon.vision.belt import BeltFrame, BeltMotion
from daemon.vision.belt_flow import BeltFlow, FlowScale, band_of
from daemon.vision.crops import crop_object
from daemon.vision.detect import Detector
from daemon.vision.marks import MarkFilter
from daemon.vision.track import Tracker, TrackSummary, TrackUpdate

CAMERAS = ("anterior", "posterior")
# A posterior gap longer than this (camera unplugged and reopened, or stalled) makes its span of
# belt blind to the observer. Longer than a queue's worth of dropped frames (~0.27 s live).
GAP_S = 0.5


@dataclass
class Camera:
    geom: BeltFrame
    detector: Detector
    tracker: Tracker
    marks: MarkFilter
    flow: BeltFlow | None = None
    flow_scale: FlowScale = field(default_factory=FlowScale)

    def measure_belt(self, belt: BeltMotion, t: float, update: TrackUpdate) -> None:
        """The tick at t into the odometer: the tracks' samples, and where no whole view
        measured this frame, the belt's travel since this camera's last frame from its texture,
        in the tracks' units (FlowScale); it then replaces cut blobs' samples
        (BeltMotion.advance). Only there: where whole views are, they measure the belt as well,
        and the flow's cost is saved (on the twin with speed changes the flow in every frame
        gave a worse median plan, docs/clock.md); a tenth of those frames calibrate it."""
        belt.advance(t, update.speed_samples)
        if self.flow is None or self.detector.grey is None:
            return
        self.flow.see(self.detector.grey, t)
        if not self.flow_scale.wants(update.whole_views):
            return
        whole = update.speed_samples if update.whole_views else []
        v = self.flow_scale.take(self.flow.measure(), whole)
        if v is not None:
            belt.advance(t, [v])


def build_camera(
    name: str,
    size: tuple[int, int],
    *,
    detect: DetectConfig,
    track: TrackConfig,
    direction: str,
    px_per_cm: float,
    roi: tuple[Point, ...] | None,
    belt: BeltMotion,
    ids: Iterator[int] | None = None,
    keep_crops: int = 8,
    texture_flow: bool = True,
) -> Camera:
    """One camera's detector and tracker, for an image of `size` (w, h): the same for the
    two-camera pipeline and for `vegbot detect`."""
    w, h = size
    geom = BeltFrame(direction, px_per_cm, w, h)
    detector = Detector(detect, (w, h), roi, px_per_cm, direction)
    tracker = Tracker(name, track, geom, belt, ids, keep_crops,
                      centre_quantum_px=1.0 / detect.scale)
    flow = None
    if texture_flow:
        band = band_of(detector.roi_mask)
        if band is not None:
            # The detector's own scale along the belt (its small image's size is rounded).
            scale = (detector.small_size[0] / w if geom.axis[0] else detector.small_size[1] / h)
            flow = BeltFlow(band, geom.axis, px_per_cm * scale)
    return Camera(geom, detector, tracker, MarkFilter(geom, belt), flow)


def build_pipeline(
    cfg: Config,
    state_dir: Path | None,
    *,
    resume: bool = False,
    deterministic: bool = True,
    record: Path | None = None,
) -> Pipeline:
    """The one place a pipeline is put together, for replay and live alike. With [learn]
    enabled and a state directory, it learns: a learner process and an inference thread whose
    models, checkpoints and state live under state_dir. deterministic: replay waits for each
    prediction and hand-off, so the event stream is the same on every run; live never waits.
    record: keep what the learner was given there, for `vegbot study`."""
    learning = None
    if cfg.learn.enabled and state_dir is not None:
        learning = LearningStage(
            cfg.learn,
            state_dir,
            cfg.cameras.fps,
            resume=resume,
            deterministic=deterministic,
            record=record,
        )
    return Pipeline(cfg, learning)


@dataclass(frozen=True)
class JudgedLabel:
    """A label with the prediction it is judged by (the last one its track had; None: the
    object was never predicted): what the audit log records and the prequential score counts."""

    label: Label
    prediction: PredictionEvent | None


@dataclass
class Output:
    """What one step of the pipeline produced, in the order it happened."""

    events: list[Event] = field(default_factory=list)
    labels: list[JudgedLabel] = field(default_factory=list)

    def __iadd__(self, other: Output) -> Output:
        self.events += other.events
        self.labels += other.labels
        return self


@dataclass
class Pipeline:
    cfg: Config
    learning: LearningStage | None = None
    belt: BeltMotion = field(init=False)
    clocks: Clocks = field(init=False)
    observer: Observer = field(init=False)
    cameras: dict[str, Camera] = field(default_factory=dict)
    frames: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CAMERAS, 0))
    detections: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CAMERAS, 0))
    track_counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(CAMERAS, 0))
    ledger: PredictionLedger = field(default_factory=PredictionLedger)

    def __post_init__(self) -> None:
        self.belt = BeltMotion(self.cfg.belt.speed_cm_s)
        self.clocks = Clocks(self.cfg.cameras.fps, self.belt)
        self.jets = JetStage(self.cfg, self.clocks)
        self._ids = itertools.count(1)
        self._last_posterior = (0, 0.0)
        self._last_anterior = (0, 0.0)
        self._last_posterior_odo: float | None = None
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
        cam = build_camera(
            name,
            (w, h),
            detect=self.cfg.detect,
            track=self.cfg.track,
            direction=self.cfg.belt.direction,
            px_per_cm=c.px_per_cm,
            roi=(c.anterior if name == "anterior" else c.posterior).roi,
            belt=self.belt,
            ids=self._ids,
            keep_crops=self.cfg.crops.per_track,
            texture_flow=self.cfg.belt.texture_flow,
        )
        self.cameras[name] = cam
        if name == "posterior":
            self.observer.posterior_half_view_cm = cam.geom.half_view_cm()
        return cam

    @staticmethod
    def clock(frame: Frame) -> float:
        """The frame's time on the pipeline clock: its capture stamp (live) or what the recording
        says (index / fps, or its timestamps file), never corrected by a guess. A frame a camera
        lost is a gap in the stamps; a recording that hides its gaps must carry timestamps."""
        return frame.t

    def process(self, name: str, frame: Frame) -> Output:
        """One frame of one camera; frames must arrive in time order across both cameras."""
        cam = self._camera(name, frame)
        self.frames[name] += 1
        moving = self.belt.speed_cm_s >= self.cfg.detect.freeze_below_cm_s
        t = self.clock(frame)
        # MOG2 forgets in belt travel, not frames (Detector.detect, [detect] history_cm).
        travel_cm = self.belt.speed_cm_s / self.cfg.cameras.fps
        blobs = cam.detector.detect(frame.image, learn=moving, travel_cm=travel_cm)
        crops = None
        if name == "anterior":
            size = self.cfg.crops.size
            crops = [None if b.clipped else crop_object(frame.image, b, size) for b in blobs]
        update = cam.tracker.update(frame.index, t, blobs, crops)
        cam.measure_belt(self.belt, t, update)
        detections = cam.marks.detections(update, blobs)
        out = Output(events=list(detections))
        self.detections[name] += len(detections)
        if name == "anterior":
            self._last_anterior = (frame.index, t)
            if self.learning is not None:
                self.learning.on_anterior_frame(frame.index, t)
        self._finished(cam, update.finished, frame.index, t)
        if name == "posterior":
            self._posterior_gap(t)
            self._last_posterior = (frame.index, t)
            out += self._labelled(self.observer.update(frame.index, t))
            for track in self.observer.drain_unlabelled():
                # Left unlabelled (it passed while the posterior camera was gone): its
                # prediction is never judged; judging it now with no label forgets it.
                self.ledger.judge(track.id, -math.inf)
        out += self._predictions()
        out.events += self._jets(out.events, t)
        return out

    def _jets(self, events: list[Event], t: float) -> list[Event]:
        alive = None if self.learning is None else self.learning.learner.alive
        return list(self.jets.step(events, self._last_anterior[0], t, alive))

    def _posterior_gap(self, t: float) -> None:
        odo = self.belt.odometer(t)
        last = self._last_posterior_odo
        if last is not None and t - self._last_posterior[1] > GAP_S:
            self.observer.blind(last, odo)
        self._last_posterior_odo = odo

    def _labelled(self, labels: list[Label]) -> Output:
        out = Output()
        for label in labels:
            out.events.append(label.event())
            out.labels.append(JudgedLabel(label, self.ledger.judge(label.track.id, label.t)))
            # A label the jets may have caused never trains (daemon/jets/stage.py).
            trainable = self.jets.on_label(label.track.id, label.removed, label.t)
            if trainable and self.learning is not None:
                self.learning.on_label(label.track, label.removed)
        return out

    def _predictions(self, final: bool = False) -> Output:
        if self.learning is None:
            return Output()
        made = self.learning.close() if final else self.learning.events()
        for p in made:
            self.ledger.predicted(p)
        return Output(events=list(made))

    def _finished(self, cam: Camera, tracks: list[TrackSummary], frame: int, t: float) -> None:
        for tr in tracks:
            if cam.marks.finished(tr):
                continue  # a mark of the belt, come round again with the loop
            self.track_counts[tr.camera] += 1
            if tr.camera == "anterior":
                if self.learning is not None:
                    self.learning.predict(tr, frame, t)
                if self.observer.add_anterior(tr) == tr.id:
                    # A stitched object's second track gets no decision of its own: the object
                    # has one (its first track's), one pulse at most, and one label.
                    self.jets.on_track(tr)
            else:
                self.observer.add_posterior(tr)

    def flush(self) -> Output:
        out = Output()
        for name in CAMERAS:
            cam = self.cameras.get(name)
            if cam is not None:
                update = cam.tracker.flush()
                detections = cam.marks.detections(update, [])
                out.events += detections
                self.detections[name] += len(detections)
                last = self._last_anterior if name == "anterior" else self._last_posterior
                self._finished(cam, update.finished, *last)
        # Every posterior track is finished now: no verdict has to wait for one to settle.
        self.observer.settle_cm = 0.0
        try:
            out += self._labelled(self.observer.update(*self._last_posterior))
            self.observer.finish()
            out += self._predictions()
        finally:
            # Whatever failed above, the learner still gets its last checkpoint and the
            # inference thread stops.
            out += self._predictions(final=True)
            self.jets.flush()
        return out
