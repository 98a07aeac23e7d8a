"""The scene config (docs/contracts.md) plus detector, tracker, observer and crop settings.

Defaults are the paper's values where the paper gives one (MOG2 as OpenCV ships it, its memory
counted in belt travel at our reference belt, docs/detection.md; tolerance d =
radius of the circumscribing circle, 64x64 crops)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from checkedtoml import Table, TableError, load_toml
from daemon.errors import ConfigError

DIRECTIONS = ("+x", "-x", "+y", "-y")
Point = tuple[int, int]


@dataclass(frozen=True)
class BeltConfig:
    speed_cm_s: float = 50.0
    direction: str = "+x"
    # Each camera also measures the belt's travel between frames from its texture, objects or
    # none (daemon/vision/belt_flow.py), where no whole object measured the frame: a moving
    # empty belt is then measured too (a stop is still the tracks' to see).
    texture_flow: bool = True


@dataclass(frozen=True)
class CameraConfig:
    name: str
    source: str
    # Polygon in full-resolution pixels; None watches the whole image.
    roi: tuple[Point, ...] | None = None
    # A recording's capture stamps, one per frame (daemon.sources.stamps); None: index / fps.
    timestamps: str | None = None
    # A live camera's stamps are this much later than the middle of the frame's exposure
    # (measured with `vegbot latency`, docs/clock.md); subtracted from each of them. Files
    # ignore it: their stamps are what they are.
    latency_ms: float = 0.0


@dataclass(frozen=True)
class CamerasConfig:
    fps: float
    distance_cm: float
    px_per_cm: float
    anterior: CameraConfig
    posterior: CameraConfig


@dataclass(frozen=True)
class DetectConfig:
    # OpenCV's MOG2 default, as in the paper, in frames. Used only with history_cm = 0 (and by
    # callers that give no travel, as unit tests do); otherwise history_cm alone sets the memory.
    history: int = 500
    # MOG2's memory in belt travel (500 frames of a belt moving 50 cm/s filmed at 30 fps), which
    # the daemon uses: MOG2 forgets in belt that has passed, not in frames, so a large uniform
    # object on a slow belt at a high frame rate is not taken into the background while it
    # crosses the view (docs/detection.md). In time that is history_cm / speed: 17 s at 50 cm/s,
    # 2 minutes at 7 cm/s (a new shadow or lamp is taken in that slowly). For the first half of
    # it (a minute at 7 cm/s) MOG2 is still a running mean and can take such an object in. The
    # belt model still forgets frame by frame. 0: MOG2 forgets frame by frame too (OpenCV's
    # schedule, history frames).
    history_cm: float = 500 * 50.0 / 30.0
    var_threshold: float = 16.0
    scale: float = 0.5  # MOG2 runs on a downscaled image; crops come from full resolution
    min_area_cm2: float = 4.0  # smaller blobs are noise or slivers
    open_px: int = 3
    close_px: int = 7
    normalize_brightness: bool = True  # cancels exposure jumps and drift before MOG2 sees them
    freeze_below_cm_s: float = 3.0  # background learning stops while the belt stands still
    split_touching: bool = True
    split_min_solidity: float = 0.95  # blobs less convex than this are tried for a split
    # Drop blobs no 1.4 cm disc fits in (painted lines, seam edges). Off by default: where MOG2
    # sees only the rim of a dark object on a belt of its colour, the rim is thin too, and on
    # our tuning looks it lost more objects than it removed marks (docs/detection.md).
    drop_thin: bool = False
    # A blob that shows no sign of a body is paint or a seam: lit as the belt is lit (its
    # lightness over the belt's, fitted by a smooth surface, varies by less than this share)
    # with no shadow beside it on the side this camera's bodies cast theirs (learned from
    # clearly shaded blobs; the shadow keeps produce lit flat from above). Off (0) by default:
    # it costs 10-30 % of detection time, above the replay budget; 0.02 is the measured setting
    # (docs/detection.md, "A body takes light from the belt beside it").
    min_shading: float = 0.0
    # MOG2 reads a body darker than the belt at the belt's hue (a plum on a purple belt) as
    # certain foreground and shadow interleaved, with no solid certain part: such a region is a
    # candidate body, judged by the usual tests. Off by default: on a marked light belt it takes
    # marks in too, and it moved one label on two geometry clips (docs/detection.md).
    faint_bodies: bool = False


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
    # A posterior object this far in chromaticity (b, g, r) / (b + g + r) is another object,
    # however close. Chromaticity ignores brightness, so exposure, the light and the belt's own
    # brightness do not move it; one object across the two views differs by <= 0.06 on our
    # simulator (dark and light belts) and the foreign clip, kinds of other colours by >= 0.2.
    chroma_tolerance: float = 0.1


@dataclass(frozen=True)
class CropConfig:
    size: int = 64
    per_track: int = 8  # crops kept per track for the learner


AGGREGATES = ("mean", "logit", "max")
# New inputs go at the end: a checkpoint records the index (daemon/learn/trainer.py _shape).
COLOUR_INPUTS = ("rgb", "centred", "rgb+centred", "detail", "rgb+detail", "ratio", "rgb+ratio")
HEADS = ("flat", "flat+max", "flat+anomaly")  # daemon/learn/net.py ProduceNet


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
    # What the net sees of a crop's colour (daemon/learn/net.py ColourInput): "rgb", "centred"
    # (each pixel minus its object's mean colour: a bruise is a departure from the object's
    # own colour, whatever the kind), "detail" (each pixel minus its object's local mean, so
    # the smooth shading of a round body drops out as well), "ratio" (each pixel's relative
    # departure from that local mean, so shading that multiplies drops out) or any of them with
    # "rgb+" (six channels). "rgb+detail" by default: on the subtle task it gains 1.6 points over
    # "rgb+centred" tuned on and 0.4 held out, with more recall on both, and the rgb channels
    # keep the object's own colour (unripe green tomatoes among red ones differ in nothing
    # else; docs/learning.md, "The colour input" and "Fourth pass"). "rgb+ratio" tied it tuned
    # on over three draws and lost held out at both (ninth pass).
    input_colour: str = "rgb+detail"
    batch: int = 32
    # RMSProp eta: ten times the paper's 1e-4. The paper's net sees each crop in 20 steps of its
    # iota buffer; here each labelled crop is drawn 13-36 times in all, from a memory of 8000,
    # and a subtle defect is learnt no sooner than that allows (docs/learning.md, "Fifth pass").
    lr: float = 1e-3
    beta: float = 0.9  # RMSProp decay
    eps: float = 1e-10
    l2: float = 1e-4  # L2 regularisation, as weight decay
    buffer_frames: int = 100  # iota: crops labelled within the last this many anterior frames
    step_every_frames: int = 5  # xi: one RMSProp step per this many anterior frames
    # Imbalance and forgetting: the paper's buffer holds 3-4 objects, so the rare class is
    # absent from most steps. Each batch comes from a memory of each class's most recent
    # crops (500 objects of 8 crops), drawn half and half; 0 turns the memory off (the paper's
    # exact scheme). With none of the batch from the iota buffer, a run of sound objects
    # cannot crowd the rare class out of a step.
    memory_per_class: int = 4000
    recent_fraction: float = 0.0  # share of a batch from the iota buffer when memory is on
    augment: bool = True  # random flips: produce has no up or left
    # Beside the flips, each training crop turned by up to jitter_degrees, zoomed within
    # (1 + jitter_scale), moved by up to jitter_shift of its side and relit within (1 +
    # jitter_gain): how one object's crops differ from frame to frame (daemon/learn/augment.py).
    # The mild setting is the default: it beat none on the tuned clip and on both held-out clips
    # (docs/learning.md, seventh pass); 15/0.1/0.05/0.1 lost recall held out.
    jitter_degrees: float = 8.0
    jitter_scale: float = 0.05
    jitter_shift: float = 0.03
    jitter_gain: float = 0.05
    # That share of training crops blended with another crop of the same label
    # (daemon/learn/augment.py mix_within_class): a label that holds by construction, and a
    # defect seen fainter than it was labelled. 0 turns it off: 0.5 fitted less offline without
    # generalising better (docs/learning.md, eighth pass).
    mix_within_class: float = 0.0
    # The detail and ratio inputs' local mean is a Gaussian of sigma = input_size / detail_span
    # (daemon/learn/net.py ColourInput): 6 px at 48. 12 gained offline and lost prequentially
    # (it shows harmless small marks as sharply as small bruises; eighth pass).
    detail_span: float = 8.0
    # What the fully connected layers see of the last convolution (daemon/learn/net.py HEADS):
    # "flat" its pooled map; "flat+max" also each channel's maximum anywhere; "flat+anomaly" also
    # a learnt score's maximum anywhere, added to the removed logit.
    head: str = "flat"
    dropout: float = 0.0  # share of the fully connected layer's inputs zeroed while training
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
    # Storage budget (docs/service.md): weights and optimiser every this many belt seconds, the
    # class memories (tens of MB) every memory_every_s; each only if labels came since.
    checkpoint_every_s: float = 900.0
    memory_every_s: float = 14400.0
    min_free_mb: float = 100.0  # below this free, checkpoints are skipped (serving goes on)
    # Replay: a model exported at step s serves predictions from step s + this, the hand-off
    # a live export takes, so replay is deterministic and the trainer may run ahead in parallel.
    handoff_steps: int = 3
    seed: int = 0
    train_threads: int = 1
    infer_threads: int = 1


JET_MODES = ("observe", "assist", "active")


@dataclass(frozen=True)
class JetLane:
    """One jet: the lateral span of the belt it covers (belt cm from the view centre line, left
    of travel negative, as TrackSummary.across_cm) and the [io] lane whose coil drives it."""

    from_cm: float
    to_cm: float
    io_lane: int


# One lane across the whole belt, on [io] lane 0: what a scene config with only mode and
# distance_cm runs with (docs/jets.md).
WHOLE_BELT = (JetLane(-math.inf, math.inf, 0),)


@dataclass(frozen=True)
class JetsConfig:
    """The jets and the trust gate (docs/jets.md says how the defaults were chosen)."""

    mode: str = "observe"
    distance_cm: float = 0.0  # anterior view centre to the jet line; required unless observe
    lanes: tuple[JetLane, ...] = WHOLE_BELT
    # Pulse width: the time this fraction of the object's length takes to pass the jet at the
    # current speed, centred on the object's centre, within [pulse_min_ms, pulse_max_ms].
    pulse_cover: float = 0.5
    pulse_min_ms: float = 10.0
    pulse_max_ms: float = 60.0
    # The pulse is handed to the I/O writer this long before its on-edge: later means a fresher
    # speed estimate; it must exceed a frame interval plus the processing delay.
    commit_s: float = 0.1
    # No pulse while the belt is slower than this (its arrival is then unknown).
    min_speed_cm_s: float = 5.0
    audit_fraction: float = 0.1  # of would-fire objects, left to the worker on purpose
    audit_seed: int = 0
    # The trust gate (daemon/jets/gate.py): Wilson 95 % lower bounds over the last judged
    # objects, per stratum of the model's decision.
    keep_window: int = 200  # judged objects the model would keep
    remove_window: int = 40  # judged objects the model would remove
    agreement_bar: float = 0.93
    precision_bar: float = 0.80
    recall_bar: float = 0.70
    # Evidence (nats, Page's CUSUM over judged would-keep objects while open) that recall has
    # fallen below its bar: a task change shows there first (daemon/jets/gate.py).
    change_evidence: float = 3.0
    hysteresis: float = 0.10  # closes once a bound is this far below its bar
    stale_model_s: float = 300.0  # no new model for this long (run seconds) closes the gate


@dataclass(frozen=True)
class AuditConfig:
    """Retention of the audit log (STATE/audit.db): the oldest rows go first."""

    keep_days: float = 365.0
    max_mb: float = 1000.0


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
    jets: JetsConfig = field(default_factory=JetsConfig)
    audit: AuditConfig = field(default_factory=AuditConfig)

    def resolve_source(self, source: str) -> str:
        """Relative file paths are relative to the config file, so a scene travels as a folder."""
        if is_device(source) or self.path is None:
            return source
        p = Path(source)
        return str(p if p.is_absolute() else self.path.parent / p)

    def timestamps_of(self, camera: str) -> str | None:
        """The camera's timestamps file, resolved like its source; None when it has none."""
        stamps = getattr(self.cameras, camera).timestamps
        return None if stamps is None else self.resolve_source(stamps)


def load_config(path: str | Path) -> Config:
    p = Path(path)
    try:
        data = load_toml(p)
    except TableError as e:
        raise ConfigError(str(e)) from None
    try:
        return parse_config(data, p)
    except ConfigError as e:
        raise ConfigError(f"{p}: {e}") from None


def parse_config(data: dict[str, Any], path: Path | None = None) -> Config:
    try:
        return _parse(data, path)
    except TableError as e:
        raise ConfigError(str(e)) from None


def _parse(data: dict[str, Any], path: Path | None) -> Config:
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
        audit=_audit(root.table("audit")),
    )
    cfg = replace(cfg, jets=_jets(root.table("jets"), cfg))
    root.check_unused()
    _check_distinct_cameras(cfg)
    return cfg


def schema_keys() -> set[str]:
    """Every key a config may hold ("learn.lr", "io.lanes[].coil"), as the readers ask for
    them: a config with every table present is read, and the readers record what they read."""
    from checkedtoml import recording

    sample = {
        "belt": {},
        "cameras": {"distance_cm": 90.0, "px_per_cm": 4.9, "anterior": {"source": "a.mp4"},
                    "posterior": {"source": "p.mp4"}},
        "io": {"lanes": [{"coil": 0, "name": "left"}]},
    }
    with recording() as keys:
        _parse(sample, None)
    return keys


def is_device(source: str) -> bool:
    """A V4L2 camera (anything under /dev/, or a bare index), not recorded footage."""
    return source.startswith("/dev/") or source.isdigit()


def _device_identity(source: str) -> str:
    """The node a camera source ends at: /dev/v4l/by-id/... links resolve to /dev/videoN, and a
    bare index N is /dev/videoN."""
    if source.isdigit():
        source = f"/dev/video{int(source)}"
    return os.path.realpath(source)


def _check_distinct_cameras(cfg: Config) -> None:
    """Two cameras on one device would both read the same frames (or one would find it busy):
    every object would be "kept" and nothing learned. Recorded footage may be shared (tests)."""
    a, p = cfg.cameras.anterior.source, cfg.cameras.posterior.source
    if is_device(a) and is_device(p) and _device_identity(a) == _device_identity(p):
        same = _device_identity(a)
        raise ConfigError(
            f"cameras.posterior.source: {p!r} is the same device as cameras.anterior.source "
            f"{a!r} ({same}); each camera needs its own"
        )


def _belt(t: Table) -> BeltConfig:
    cfg = BeltConfig(
        speed_cm_s=t.getfloat("speed_cm_s", 50.0, above=0.0, maxval=500.0),
        direction=t.getstr("direction", "+x", choices=DIRECTIONS),
        texture_flow=t.getbool("texture_flow", True),
    )
    t.check_unused()
    return cfg


# A USB camera's stamp lies within a few frame periods of its exposure (docs/clock.md); an offset
# beyond this is a mistake (seconds for ms), not a camera.
MAX_LATENCY_MS = 200.0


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
    stamps = t.raw("timestamps", None)
    if stamps is not None and (not isinstance(stamps, str) or not stamps):
        raise ConfigError(f"{t.key('timestamps')}: {stamps!r} is not a file name")
    latency_ms = t.getfloat("latency_ms", 0.0, minval=-MAX_LATENCY_MS, maxval=MAX_LATENCY_MS)
    t.check_unused()
    return CameraConfig(name=name, source=source, roi=roi, timestamps=stamps,
                        latency_ms=latency_ms)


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
        history_cm=t.getfloat("history_cm", d.history_cm, minval=0.0, maxval=1e6),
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
        drop_thin=t.getbool("drop_thin", d.drop_thin),
        min_shading=t.getfloat("min_shading", d.min_shading, minval=0.0, maxval=0.5),
        faint_bodies=t.getbool("faint_bodies", d.faint_bodies),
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
        chroma_tolerance=t.getfloat(
            "chroma_tolerance", d.chroma_tolerance, above=0.0, maxval=1.5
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
        input_colour=t.getstr("input_colour", d.input_colour, choices=COLOUR_INPUTS),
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
        jitter_degrees=t.getfloat("jitter_degrees", d.jitter_degrees, minval=0.0, maxval=180.0),
        jitter_scale=t.getfloat("jitter_scale", d.jitter_scale, minval=0.0, maxval=0.5),
        jitter_shift=t.getfloat("jitter_shift", d.jitter_shift, minval=0.0, maxval=0.25),
        jitter_gain=t.getfloat("jitter_gain", d.jitter_gain, minval=0.0, maxval=0.5),
        mix_within_class=t.getfloat("mix_within_class", d.mix_within_class, minval=0.0,
                                    maxval=1.0),
        detail_span=t.getfloat("detail_span", d.detail_span, minval=2.0, maxval=64.0),
        head=t.getstr("head", d.head, choices=HEADS),
        dropout=t.getfloat("dropout", d.dropout, minval=0.0, maxval=0.9),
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
        checkpoint_every_s=t.getfloat("checkpoint_every_s", d.checkpoint_every_s, above=0.0,
                                      maxval=1e7),
        memory_every_s=t.getfloat("memory_every_s", d.memory_every_s, above=0.0, maxval=1e7),
        min_free_mb=t.getfloat("min_free_mb", d.min_free_mb, minval=0.0, maxval=1e7),
        handoff_steps=t.getint("handoff_steps", d.handoff_steps, minval=0, maxval=100_000),
        seed=t.getint("seed", d.seed, minval=0, maxval=2**31 - 1),
        train_threads=t.getint("train_threads", d.train_threads, minval=1, maxval=64),
        infer_threads=t.getint("infer_threads", d.infer_threads, minval=1, maxval=64),
    )
    if cfg.kernel % 2 == 0:
        raise ConfigError(f"{t.key('kernel')}: {cfg.kernel} must be odd (same-size convolutions)")
    t.check_unused()
    return cfg


def _audit(t: Table) -> AuditConfig:
    d = AuditConfig()
    cfg = AuditConfig(keep_days=t.getfloat("keep_days", d.keep_days, above=0.0, maxval=1e5),
                      max_mb=t.getfloat("max_mb", d.max_mb, minval=1.0, maxval=1e7))
    t.check_unused()
    return cfg


def _io(root: Table) -> Any:
    if not root.has("io"):
        return None
    # firmware_io validates its own table so that pymodbus details stay inside that package;
    # its IoConfigError is a TableError, which parse_config turns into ConfigError.
    from firmware_io.config import parse_io_config

    return parse_io_config(root.raw("io"), "io")


def _jets(t: Table, cfg: Config) -> JetsConfig:
    d = JetsConfig()
    mode = t.getstr("mode", d.mode, choices=JET_MODES)
    if mode == "observe" and not t.has("distance_cm"):
        distance = d.distance_cm
    else:
        distance = t.getfloat("distance_cm", above=0.0, maxval=cfg.cameras.distance_cm)
    io_lanes = len(cfg.io.lanes) if cfg.io is not None else 4  # [io]'s default: 4 dry-run lanes
    max_on = cfg.io.max_on_ms if cfg.io is not None else 250.0
    jets = JetsConfig(
        mode=mode,
        distance_cm=distance,
        lanes=_jet_lanes(t, io_lanes),
        pulse_cover=t.getfloat("pulse_cover", d.pulse_cover, above=0.0, maxval=2.0),
        pulse_min_ms=t.getfloat("pulse_min_ms", d.pulse_min_ms, above=0.0, maxval=max_on),
        pulse_max_ms=t.getfloat("pulse_max_ms", d.pulse_max_ms, above=0.0, maxval=max_on),
        commit_s=t.getfloat("commit_s", d.commit_s, above=0.0, maxval=5.0),
        min_speed_cm_s=t.getfloat("min_speed_cm_s", d.min_speed_cm_s, above=0.0, maxval=500.0),
        audit_fraction=t.getfloat("audit_fraction", d.audit_fraction, minval=0.0, maxval=1.0),
        audit_seed=t.getint("audit_seed", d.audit_seed, minval=0, maxval=2**31 - 1),
        keep_window=t.getint("keep_window", d.keep_window, minval=10, maxval=100_000),
        remove_window=t.getint("remove_window", d.remove_window, minval=10, maxval=100_000),
        agreement_bar=t.getfloat("agreement_bar", d.agreement_bar, above=0.0, maxval=1.0),
        precision_bar=t.getfloat("precision_bar", d.precision_bar, minval=0.0, maxval=1.0),
        recall_bar=t.getfloat("recall_bar", d.recall_bar, minval=0.0, maxval=1.0),
        change_evidence=t.getfloat("change_evidence", d.change_evidence, minval=0.5,
                                   maxval=100.0),
        hysteresis=t.getfloat("hysteresis", d.hysteresis, minval=0.0, maxval=0.5),
        stale_model_s=t.getfloat("stale_model_s", d.stale_model_s, above=0.0),
    )
    if jets.pulse_min_ms > jets.pulse_max_ms:
        raise ConfigError(
            f"{t.key('pulse_min_ms')}: {jets.pulse_min_ms:g} is above pulse_max_ms "
            f"{jets.pulse_max_ms:g}"
        )
    t.check_unused()
    return jets


def _jet_lanes(t: Table, io_lanes: int) -> tuple[JetLane, ...]:
    if not t.has("lanes"):
        return WHOLE_BELT
    raw = t.raw("lanes")
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"{t.key('lanes')}: expected a non-empty array of tables "
                          "[[jets.lanes]] with from_cm, to_cm, io_lane")
    lanes = []
    for i, item in enumerate(raw):
        lt = type(t)(item, f"{t.key('lanes')}[{i}]")
        lane = JetLane(
            from_cm=lt.getfloat("from_cm", minval=-1000.0, maxval=1000.0),
            to_cm=lt.getfloat("to_cm", minval=-1000.0, maxval=1000.0),
            io_lane=lt.getint("io_lane", minval=0, maxval=io_lanes - 1),
        )
        if lane.to_cm <= lane.from_cm:
            raise ConfigError(f"{lt.key('to_cm')}: {lane.to_cm:g} must be above from_cm "
                              f"{lane.from_cm:g}")
        lt.check_unused()
        lanes.append(lane)
    lanes.sort(key=lambda ln: ln.from_cm)
    for a, b in zip(lanes, lanes[1:], strict=False):
        if b.from_cm < a.to_cm:
            raise ConfigError(f"{t.key('lanes')}: spans {a.from_cm:g}..{a.to_cm:g} and "
                              f"{b.from_cm:g}..{b.to_cm:g} overlap")
    return tuple(lanes)
