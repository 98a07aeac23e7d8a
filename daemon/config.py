"""The scene config (DESIGN.md "Contracts") plus detector, tracker, observer and crop settings.

Defaults are the paper's values where the paper gives one (MOG2 as OpenCV ships it, tolerance d =
radius of the circumscribing circle, 64x64 crops)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daemon.checked import Table
from daemon.errors import ConfigError

DIRECTIONS = ("+x", "-x", "+y", "-y")
Point = tuple[int, int]


@dataclass(frozen=True)
class BeltConfig:
    speed_cm_s: float = 50.0
    direction: str = "+x"


@dataclass(frozen=True)
class CameraConfig:
    name: str
    source: str
    # Polygon in full-resolution pixels; None watches the whole image.
    roi: tuple[Point, ...] | None = None


@dataclass(frozen=True)
class CamerasConfig:
    fps: float
    distance_cm: float
    px_per_cm: float
    anterior: CameraConfig
    posterior: CameraConfig


@dataclass(frozen=True)
class DetectConfig:
    history: int = 500  # OpenCV's MOG2 default, as in the paper
    var_threshold: float = 16.0
    scale: float = 0.5  # MOG2 runs on a downscaled image; crops come from full resolution
    min_area_cm2: float = 4.0  # smaller blobs are noise or slivers
    open_px: int = 3
    close_px: int = 7
    normalize_brightness: bool = True  # cancels exposure jumps and drift before MOG2 sees them
    freeze_below_cm_s: float = 3.0  # background learning stops while the belt stands still
    split_touching: bool = True
    split_min_solidity: float = 0.95  # blobs less convex than this are tried for a split


@dataclass(frozen=True)
class TrackConfig:
    gate_factor: float = 0.8  # association gate, in object radii, around the predicted centre
    max_missed: int = 3  # frames a track may go unseen (dropped frames, flicker) before it ends
    min_hits: int = 5  # detections before a track counts as an object (specks, flicker)


@dataclass(frozen=True)
class ObserveConfig:
    tolerance: float = 1.0  # d, in circumscribing-circle radii (the paper: 1 radius)
    moved_tolerance: float = 2.5  # a leftover posterior object this close was moved, not removed
    settle_s: float = 0.3  # wait past the posterior exit before calling a label
    # A posterior object this far in mean colour (BGR, 0..441) is another object, however close.
    colour_tolerance: float = 60.0


@dataclass(frozen=True)
class CropConfig:
    size: int = 64
    per_track: int = 8  # crops kept per track for the learner


AGGREGATES = ("mean", "logit", "max")


@dataclass(frozen=True)
class LearnConfig:
    """The online learner. The optimiser, buffer and stride are the paper's; the widths and the
    input size were chosen by measurement (README, "Learning"): the paper-size net is far too slow
    for a step every 5 frames on one core."""

    enabled: bool = True
    input_size: int = 48  # crops are resized to this square before the net
    kernel: int = 3  # convolution kernel side; 5 (the paper's) costs twice as much here
    conv1: int = 8
    conv2: int = 16
    fc: int = 64
    # The second pooling over the whole crop (max and mean per channel) instead of 2x2: the net
    # then looks for features anywhere, not at places, and cannot memorise objects by layout.
    global_pool: bool = False
    batch: int = 32
    lr: float = 1e-4  # RMSProp eta
    beta: float = 0.9  # RMSProp decay
    eps: float = 1e-10
    l2: float = 1e-4  # L2 regularisation, as weight decay
    buffer_frames: int = 100  # iota: crops labelled within the last this many anterior frames
    step_every_frames: int = 5  # xi: one RMSProp step per this many anterior frames
    # Imbalance and forgetting: the paper's buffer holds 3-4 objects, so the rare class is
    # absent from most steps. Part of each batch comes from a memory of each class's most
    # recent crops, drawn half and half. 0 turns the memory off (the paper's exact scheme).
    memory_per_class: int = 2000
    recent_fraction: float = 0.5  # share of a batch from the iota buffer when memory is on
    augment: bool = True  # random flips: produce has no up or left
    # Noisy labels: the target is (1 - s) on the label and s/2 on each class, so one mislabelled
    # object pulls less hard (0: plain cross-entropy).
    label_smoothing: float = 0.0
    # Served models carry a bias shift that turns the balanced batches' odds into the belt's
    # (Bayes' rule), so threshold 0.5 means "more likely removed than not" on this belt.
    calibrate: bool = True
    # Instead of the prior shift alone: fit p_remove = sigmoid(a * margin + b) (Platt scaling) to
    # the served net's margins on each object's crops when its label arrives, before it is
    # trained on, over the last PLATT_WINDOW objects, and fold a and b into the exported model.
    platt: bool = False
    # Serve an exponential moving average of the weights (0: serve the weights themselves).
    average_decay: float = 0.99
    min_crops: int = 3  # a track needs this many crops for a prediction
    # How a track's crops make one p_remove: "mean" of their p, "logit" (mean log-odds: a few
    # sure crops outweigh unsure ones), or "max" (the worst crop decides).
    aggregate: str = "mean"
    threshold: float = 0.5  # p_remove at or above this means "remove"
    export_every_steps: int = 25
    export_every_s: float = 10.0  # belt seconds; whichever of the two comes first
    checkpoint_every_steps: int = 200
    # Replay: a model exported at step s serves predictions from step s + this, the hand-off
    # a live export takes, so replay is deterministic and the trainer may run ahead in parallel.
    handoff_steps: int = 3
    seed: int = 0
    train_threads: int = 1
    infer_threads: int = 1


@dataclass(frozen=True)
class Config:
    path: Path | None
    belt: BeltConfig
    cameras: CamerasConfig
    detect: DetectConfig = field(default_factory=DetectConfig)
    track: TrackConfig = field(default_factory=TrackConfig)
    observe: ObserveConfig = field(default_factory=ObserveConfig)
    crops: CropConfig = field(default_factory=CropConfig)
    learn: LearnConfig = field(default_factory=LearnConfig)
    io: Any = None  # firmware_io.config.IoConfig when an [io] table is present

    def resolve_source(self, source: str) -> str:
        """Relative file paths are relative to the config file, so a scene travels as a folder."""
        if source.startswith("/dev/") or source.isdigit() or self.path is None:
            return source
        p = Path(source)
        return str(p if p.is_absolute() else self.path.parent / p)


def load_config(path: str | Path) -> Config:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: config file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{p}: cannot read config file: {e}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None
    try:
        return parse_config(data, p)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None


def parse_config(data: dict[str, Any], path: Path | None = None) -> Config:
    root = Table(data, "")
    belt = _belt(root.table("belt", required=True))
    cameras = _cameras(root.table("cameras", required=True))
    cfg = Config(
        path=path,
        belt=belt,
        cameras=cameras,
        detect=_detect(root.table("detect")),
        track=_track(root.table("track")),
        observe=_observe(root.table("observe")),
        crops=_crops(root.table("crops")),
        learn=_learn(root.table("learn")),
        io=_io(root),
    )
    root.check_unused()
    return cfg


def _belt(t: Table) -> BeltConfig:
    cfg = BeltConfig(
        speed_cm_s=t.getfloat("speed_cm_s", 50.0, above=0.0, maxval=500.0),
        direction=t.getstr("direction", "+x", choices=DIRECTIONS),
    )
    t.check_unused()
    return cfg


def _cameras(t: Table) -> CamerasConfig:
    cfg = CamerasConfig(
        fps=t.getfloat("fps", 30.0, above=0.0, maxval=240.0),
        distance_cm=t.getfloat("distance_cm", above=0.0, maxval=10000.0),
        px_per_cm=t.getfloat("px_per_cm", above=0.0, maxval=1000.0),
        anterior=_camera(t.table("anterior", required=True), "anterior"),
        posterior=_camera(t.table("posterior", required=True), "posterior"),
    )
    t.check_unused()
    return cfg


def _camera(t: Table, name: str) -> CameraConfig:
    source = t.getstr("source")
    if not source:
        raise ConfigError(f"{t.key('source')}: must not be empty")
    roi = parse_roi(t.raw("roi", None), t.key("roi"))
    t.check_unused()
    return CameraConfig(name=name, source=source, roi=roi)


def parse_roi(value: Any, key: str) -> tuple[Point, ...] | None:
    """A rectangle [x0, y0, x1, y1] or a polygon [[x, y], ...] of at least three points."""
    if value is None:
        return None
    allowed = "a rectangle [x0, y0, x1, y1] or a polygon [[x, y], [x, y], [x, y], ...]"
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{key}: {value!r} is not {allowed}")
    if all(_is_int(v) for v in value):
        if len(value) != 4:
            raise ConfigError(f"{key}: {value!r} is not {allowed}")
        x0, y0, x1, y1 = value
        if x1 <= x0 or y1 <= y0 or min(value) < 0:
            raise ConfigError(f"{key}: rectangle {value!r} needs 0 <= x0 < x1 and 0 <= y0 < y1")
        return ((x0, y0), (x1, y0), (x1, y1), (x0, y1))
    points = []
    for p in value:
        if not (isinstance(p, list) and len(p) == 2 and all(_is_int(c) for c in p)):
            raise ConfigError(f"{key}: point {p!r} is not [x, y] in integer pixels; use {allowed}")
        if min(p) < 0:
            raise ConfigError(f"{key}: point {p!r} has a negative coordinate")
        points.append((p[0], p[1]))
    if len(points) < 3:
        raise ConfigError(f"{key}: a polygon needs at least 3 points, got {len(points)}")
    return tuple(points)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _detect(t: Table) -> DetectConfig:
    d = DetectConfig()
    cfg = DetectConfig(
        history=t.getint("history", d.history, minval=1, maxval=100000),
        var_threshold=t.getfloat("var_threshold", d.var_threshold, above=0.0, maxval=1000.0),
        scale=t.getfloat("scale", d.scale, above=0.05, maxval=1.0),
        min_area_cm2=t.getfloat("min_area_cm2", d.min_area_cm2, minval=0.0, maxval=10000.0),
        open_px=t.getint("open_px", d.open_px, minval=0, maxval=51),
        close_px=t.getint("close_px", d.close_px, minval=0, maxval=51),
        normalize_brightness=t.getbool("normalize_brightness", d.normalize_brightness),
        freeze_below_cm_s=t.getfloat("freeze_below_cm_s", d.freeze_below_cm_s, minval=0.0),
        split_touching=t.getbool("split_touching", d.split_touching),
        split_min_solidity=t.getfloat(
            "split_min_solidity", d.split_min_solidity, minval=0.0, maxval=1.0
        ),
    )
    t.check_unused()
    return cfg


def _track(t: Table) -> TrackConfig:
    d = TrackConfig()
    cfg = TrackConfig(
        gate_factor=t.getfloat("gate_factor", d.gate_factor, above=0.0, maxval=10.0),
        max_missed=t.getint("max_missed", d.max_missed, minval=0, maxval=300),
        min_hits=t.getint("min_hits", d.min_hits, minval=1, maxval=300),
    )
    t.check_unused()
    return cfg


def _observe(t: Table) -> ObserveConfig:
    d = ObserveConfig()
    cfg = ObserveConfig(
        tolerance=t.getfloat("tolerance", d.tolerance, above=0.0, maxval=20.0),
        moved_tolerance=t.getfloat("moved_tolerance", d.moved_tolerance, minval=0.0, maxval=50.0),
        settle_s=t.getfloat("settle_s", d.settle_s, minval=0.0, maxval=60.0),
        colour_tolerance=t.getfloat(
            "colour_tolerance", d.colour_tolerance, above=0.0, maxval=442.0
        ),
    )
    t.check_unused()
    return cfg


def _crops(t: Table) -> CropConfig:
    d = CropConfig()
    cfg = CropConfig(
        size=t.getint("size", d.size, minval=8, maxval=512),
        per_track=t.getint("per_track", d.per_track, minval=1, maxval=1000),
    )
    t.check_unused()
    return cfg


def _learn(t: Table) -> LearnConfig:
    d = LearnConfig()
    cfg = LearnConfig(
        enabled=t.getbool("enabled", d.enabled),
        input_size=t.getint("input_size", d.input_size, minval=16, maxval=256),
        kernel=t.getint("kernel", d.kernel, minval=1, maxval=15),
        conv1=t.getint("conv1", d.conv1, minval=1, maxval=512),
        conv2=t.getint("conv2", d.conv2, minval=1, maxval=512),
        fc=t.getint("fc", d.fc, minval=1, maxval=4096),
        global_pool=t.getbool("global_pool", d.global_pool),
        batch=t.getint("batch", d.batch, minval=1, maxval=1024),
        lr=t.getfloat("lr", d.lr, above=0.0, maxval=1.0),
        beta=t.getfloat("beta", d.beta, minval=0.0, maxval=0.9999),
        eps=t.getfloat("eps", d.eps, above=0.0, maxval=1.0),
        l2=t.getfloat("l2", d.l2, minval=0.0, maxval=1.0),
        buffer_frames=t.getint("buffer_frames", d.buffer_frames, minval=1, maxval=1_000_000),
        step_every_frames=t.getint("step_every_frames", d.step_every_frames, minval=1,
                                   maxval=100_000),
        memory_per_class=t.getint("memory_per_class", d.memory_per_class, minval=0,
                                  maxval=1_000_000),
        recent_fraction=t.getfloat("recent_fraction", d.recent_fraction, minval=0.0, maxval=1.0),
        augment=t.getbool("augment", d.augment),
        label_smoothing=t.getfloat("label_smoothing", d.label_smoothing, minval=0.0, maxval=0.5),
        calibrate=t.getbool("calibrate", d.calibrate),
        platt=t.getbool("platt", d.platt),
        average_decay=t.getfloat("average_decay", d.average_decay, minval=0.0, maxval=0.9999),
        min_crops=t.getint("min_crops", d.min_crops, minval=1, maxval=1000),
        aggregate=t.getstr("aggregate", d.aggregate, choices=AGGREGATES),
        threshold=t.getfloat("threshold", d.threshold, above=0.0, maxval=1.0),
        export_every_steps=t.getint("export_every_steps", d.export_every_steps, minval=1,
                                    maxval=1_000_000),
        export_every_s=t.getfloat("export_every_s", d.export_every_s, above=0.0),
        checkpoint_every_steps=t.getint("checkpoint_every_steps", d.checkpoint_every_steps,
                                        minval=1, maxval=1_000_000),
        handoff_steps=t.getint("handoff_steps", d.handoff_steps, minval=0, maxval=100_000),
        seed=t.getint("seed", d.seed, minval=0, maxval=2**31 - 1),
        train_threads=t.getint("train_threads", d.train_threads, minval=1, maxval=64),
        infer_threads=t.getint("infer_threads", d.infer_threads, minval=1, maxval=64),
    )
    if cfg.kernel % 2 == 0:
        raise ConfigError(f"{t.key('kernel')}: {cfg.kernel} must be odd (same-size convolutions)")
    t.check_unused()
    return cfg


def _io(root: Table) -> Any:
    if not root.has("io"):
        return None
    # firmware_io validates its own table so that pymodbus details stay inside that package.
    from firmware_io.config import IoConfigError, parse_io_config

    try:
        return parse_io_config(root.raw("io"), "io")
    except IoConfigError as e:
        raise ConfigError(str(e)) from None
