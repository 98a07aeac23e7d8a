"""`simulate()`: wires layout, worker, belt motion, lighting and faults into two videos and truth.

Every random choice comes from its own stream derived from (seed, purpose), so switching one hard
case on (say, lighting) changes only what it should: the same produce still arrives in the same
order, and the worker still takes the same objects.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from daemon.sim import blemish, lighting
from daemon.sim import faults as camfaults
from daemon.sim.bruise import random_bruise
from daemon.sim.geometry import CAMERAS, Geometry
from daemon.sim.kinds import KIND_NAMES
from daemon.sim.layout import Placed, circle, lay_out
from daemon.sim.records import Track, scene_toml, stamps_name, write_text_atomic, write_truth
from daemon.sim.render import CameraRenderer, Scene
from daemon.sim.style import Style, is_held_out, style_for
from daemon.sim.surface import BeltStrip
from daemon.sim.timeline import BeltTimeline, constant_belt, varying_belt
from daemon.sim.worker import BRUISE_TASK, Outcome, decide
from daemon.sources.stamps import format_timestamps

# Stream numbers for np.random.default_rng([seed, stream]); never renumber (it changes every clip).
# _SUBTLE is 7: stream 6 was taken by the worker's hands first.
_LAYOUT, _WORKER, _SPEED, _BELT, _BRUISES, _HANDS, _SUBTLE = 1, 2, 3, 4, 5, 6, 7
_LIGHT = {"anterior": 10, "posterior": 11}
_FAULTS = {"anterior": 20, "posterior": 21}
_CAMERA = {"anterior": 30, "posterior": 31}


@dataclass(frozen=True)
class SimOptions:
    minutes: float = 3.0
    seed: int = 0
    task: int = 1  # kind 1..7 the worker removes, or 0: bruised objects (of any kind)
    lighting: bool = False  # slow drift + flicker + occasional exposure jumps
    speed_changes: bool = False  # piecewise belt speed 30-70 cm/s + full stops of 2-8 s
    touching: bool = False  # many objects arrive in touching pairs/triples
    dropped_frames: bool = False  # cameras skip ticks now and then; a few corrupt frames
    worker_error: float = 0.01  # P(miss a target); P(remove a non-target) is half that
    # With task 0: the subtle defect task instead of the bruise task (daemon/sim/blemish.py).
    subtle: bool = False
    fps: float = 30.0
    # Geometry (the scene contract, docs/contracts.md): written into scene.toml; truth is in
    # image pixels.
    direction: str = "+x"
    px_per_cm: float = 12.0
    distance_cm: float = 90.0
    width: int = 640
    height: int = 480
    belt_width_cm: float = 30.0
    speed_cm_s: float = 50.0  # nominal belt speed (with speed_changes: varies 0.6-1.4 x this)
    # Look (style.py): a named style, or "random" with style_seed.
    style: str = "default"
    style_seed: int | None = None
    belt_colour: tuple[float, float, float] | None = None  # BGR; overrides the style's
    # Truth lists an object while any of its body is in the image (docs/contracts.md); False
    # lists it only while its centre is, as the simulator did before 2026-12-14.
    truth_edges: bool = True
    hands: float = 0.0  # P(the hands picking an object move a kept neighbour near it)

    def geometry(self) -> Geometry:
        return Geometry(width=self.width, height=self.height, px_per_cm=self.px_per_cm,
                        distance_cm=self.distance_cm, belt_width_cm=self.belt_width_cm,
                        direction=self.direction, speed_cm_s=self.speed_cm_s)

    def look(self) -> Style:
        s = style_for(self.style, self.style_seed)
        return s.with_belt_colour(self.belt_colour) if self.belt_colour is not None else s


@dataclass(frozen=True)
class SimSummary:
    objects: int  # objects that appear in the anterior video
    removed: int  # of those, removed by the worker within the clip
    frames: int  # clock ticks per camera (minutes * 60 * fps)
    seconds: float  # wall time taken
    frames_written: dict[str, int] = field(default_factory=dict)  # per camera, after drops
    targets: int = 0  # objects the task wants removed (of its kind, or bruised)
    nudged: int = 0
    belt_seconds: float = 0.0  # simulated duration

    @property
    def realtime_factor(self) -> float:
        return self.belt_seconds / self.seconds if self.seconds > 0 else math.inf


def validate(opts: SimOptions) -> None:
    if opts.task != BRUISE_TASK and opts.task not in KIND_NAMES:
        raise ValueError(f"task must be 0 (bruised objects) or a kind 1..{max(KIND_NAMES)}, "
                         f"got {opts.task}")
    if opts.subtle and opts.task != BRUISE_TASK:
        raise ValueError(f"subtle defects are a variant of task 0, not of task {opts.task}")
    if not (opts.minutes > 0 and math.isfinite(opts.minutes)):
        raise ValueError(f"minutes must be > 0, got {opts.minutes}")
    if not (opts.fps > 0 and math.isfinite(opts.fps)):
        raise ValueError(f"fps must be > 0, got {opts.fps}")
    if not 0.0 <= opts.worker_error <= 1.0:
        raise ValueError(f"worker_error must be within 0..1, got {opts.worker_error}")
    if not 0.0 <= opts.hands <= 1.0:
        raise ValueError(f"hands must be within 0..1, got {opts.hands}")
    if opts.belt_colour is not None and not all(0 <= c <= 255 for c in opts.belt_colour):
        raise ValueError(f"belt_colour must be B,G,R within 0..255, got {opts.belt_colour}")
    look = opts.look()
    if opts.task != BRUISE_TASK and opts.task not in look.kinds():
        names = ", ".join(f"{k} {KIND_NAMES[k]}" for k in look.kinds())
        raise ValueError(f"task {opts.task} ({KIND_NAMES[opts.task]}): style {opts.style!r} puts "
                         f"no such objects on the belt; it draws {names}")
    opts.geometry().validate(look.max_radius_cm())


def _rng(seed: int, stream: int) -> np.random.Generator:
    return np.random.default_rng([seed, stream])


@dataclass
class _Plan:
    """Everything decided before the first frame is drawn."""

    geometry: Geometry
    belt: BeltTimeline
    travel_px: np.ndarray  # whole pixels, per tick
    travel_subpx: np.ndarray  # what the cameras render at, per tick
    objects: list[Placed]
    outcomes: dict[int, Outcome]
    gains: dict[str, np.ndarray]
    faults: dict[str, camfaults.CameraFaults]


def plan(opts: SimOptions) -> _Plan:
    validate(opts)
    g = opts.geometry()
    style = opts.look()
    ticks = max(1, round(opts.minutes * 60.0 * opts.fps))
    if opts.speed_changes:
        v = g.speed_cm_s
        lo, hi = (30.0, 70.0) if v == 50.0 else (0.6 * v, 1.4 * v)
        belt = varying_belt(ticks, opts.fps, _rng(opts.seed, _SPEED), lo, hi, v)
    else:
        belt = constant_belt(ticks, opts.fps, g.speed_cm_s)
    travel_px = belt.travel_px(g.px_per_cm)
    objects = lay_out(g, int(travel_px[-1]), _rng(opts.seed, _LAYOUT), opts.touching,
                      style.produce)
    error_of = None
    if opts.subtle:
        objects = blemish.subtle_objects(objects, _rng(opts.seed, _SUBTLE))

        def error_of(look: Any) -> tuple[float, float]:
            return blemish.worker_error(look.bruise, look.marks, opts.worker_error)
    elif opts.task == BRUISE_TASK:
        objects = _bruised(objects, _rng(opts.seed, _BRUISES))
    outcomes = decide(objects, opts.task, opts.worker_error, g, _rng(opts.seed, _WORKER),
                      opts.hands, _rng(opts.seed, _HANDS), error_of)
    gains = {cam: lighting.varying(ticks, opts.fps, _rng(opts.seed, _LIGHT[cam]))
             if opts.lighting else lighting.steady(ticks) for cam in CAMERAS}
    faults = {cam: camfaults.random_faults(ticks, opts.fps, g.height, _rng(opts.seed, _FAULTS[cam]))
              if opts.dropped_frames else camfaults.no_faults() for cam in CAMERAS}
    return _Plan(g, belt, travel_px, belt.travel_subpx(g.px_per_cm), objects, outcomes, gains,
                 faults)


def _bruised(objects: list[Placed], rng: np.random.Generator) -> list[Placed]:
    """Bruises for the bruise task, drawn after layout from their own stream: the same produce
    arrives in the same places as in any other task, some of it now bruised."""
    out = []
    for o in objects:
        bruise = random_bruise(rng)
        out.append(o if bruise is None else replace(o, look=replace(o.look, bruise=bruise)))
    return out


def _writer(path: Path, fps: float, g: Geometry) -> cv2.VideoWriter:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (g.width, g.height))
    if not w.isOpened():
        raise RuntimeError(f"cannot open a video writer for {path} (fourcc mp4v)")
    return w


def simulate(out_dir: Path, opts: SimOptions,
             progress: Callable[[float], None] | None = None) -> SimSummary:
    started = time.perf_counter()
    p = plan(opts)
    g = p.geometry
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    style = opts.look()
    scene = Scene(g, p.objects, p.outcomes, BeltStrip(g, _rng(opts.seed, _BELT), style.belt),
                  style.shading, style.max_radius_cm())
    renderers = {cam: CameraRenderer(cam, scene, _rng(opts.seed, _CAMERA[cam]), style,
                                     opts.truth_edges) for cam in CAMERAS}
    writers = {cam: _writer(out_dir / f"{cam}.mp4", opts.fps, g) for cam in CAMERAS}
    tracks: dict[int, Track] = {}
    frame_ticks: dict[str, list[int]] = {cam: [] for cam in CAMERAS}
    corrupt: dict[str, list[dict[str, Any]]] = {cam: [] for cam in CAMERAS}
    ticks = p.belt.ticks
    step = max(1, ticks // 100)
    try:
        for k in range(ticks):
            for cam in CAMERAS:
                if not p.faults[cam].written(k):
                    continue
                frame_no = len(frame_ticks[cam])
                at = p.travel_subpx
                moved = float(at[k] - at[k - 1]) if k else 0.0
                frame, seen = renderers[cam].render(float(at[k]), float(p.gains[cam][k]), moved)
                bad = p.faults[cam].corrupt.get(k)
                if bad is not None:
                    frame = renderers[cam].corrupt(frame, bad)
                    # Only what is still visible counts as truth on a corrupt frame.
                    seen = [s for s in seen if s.cy < bad.valid_rows]
                    corrupt[cam].append({"frame": frame_no, "kind": bad.kind,
                                         "valid_rows": bad.valid_rows})
                writers[cam].write(frame)
                frame_ticks[cam].append(k)
                for s in seen:
                    tracks.setdefault(s.id, Track()).add(cam, frame_no, s.cx, s.cy, s.radius)
            if progress is not None and k % step == 0:
                progress(k / ticks)
    finally:
        for w in writers.values():
            w.release()
    truth = _truth(opts, p, tracks, frame_ticks, corrupt)
    write_truth(out_dir / "truth.json", truth)
    if opts.dropped_frames:
        # The videos hold only the frames written, at a constant rate; the frames a camera
        # lost are knowable only from each frame's own stamp, written beside the video.
        for cam in CAMERAS:
            stamps = format_timestamps([k / opts.fps for k in frame_ticks[cam]])
            write_text_atomic(out_dir / stamps_name(cam), stamps)
    write_text_atomic(out_dir / "scene.toml", scene_toml(g, opts.fps, opts.dropped_frames))
    if progress is not None:
        progress(1.0)
    return _summary(opts, p, truth, frame_ticks, time.perf_counter() - started)


def _truth(opts: SimOptions, p: _Plan, tracks: dict[int, Track],
           frame_ticks: dict[str, list[int]], corrupt: dict[str, list[dict[str, Any]]]
           ) -> dict[str, Any]:
    g = p.geometry
    objects = []
    for o in sorted(p.objects, key=lambda o: o.id):
        track = tracks.get(o.id)
        if track is None:  # never had its centre in a written frame
            continue
        out = p.outcomes[o.id]
        worker_tick = int(np.searchsorted(p.travel_subpx, o.u_px + g.worker_px))
        objects.append({
            "id": o.id,
            "kind": o.look.kind,
            "target": out.target,
            "removed": out.removed,
            "frames": track.frames,
            "kind_name": KIND_NAMES[o.look.kind],
            "bruised": o.look.bruise is not None,
            "bruise_area": round(o.look.bruise.area, 4) if o.look.bruise is not None else None,
            **(_subtle_truth(o.look) if opts.subtle else {}),
            "nudged": out.nudge is not None,
            "nudge_cause": out.nudge.cause if out.nudge is not None else None,
            **(_nudge_fields(g, o, out) if out.nudge is not None else {}),
            "touching_group": o.group,
            "rolling": o.spin != 0.0,
            "lateral_cm": round((o.y_px - g.across_px / 2) / g.px_per_cm, 2),
            # When the anchor passes the anterior view centre and the worker (None: after the clip).
            "t_anterior": round(int(np.searchsorted(p.travel_subpx, o.u_px)) / opts.fps, 3),
            "t_worker": round(worker_tick / opts.fps, 3) if worker_tick < p.belt.ticks else None,
        })
    return {
        "fps": float(opts.fps),
        "width": g.width,  # image size, for scoring with the centre in view
        "height": g.height,
        "objects": objects,
        "version": 1,
        "options": asdict(opts),
        "kinds": {str(k): v for k, v in KIND_NAMES.items()},
        "ticks": p.belt.ticks,
        # The clock tick of each written frame (t = tick / fps): differs from the frame index
        # only where frames were dropped.
        "frame_ticks": frame_ticks,
        "corrupt_frames": corrupt,
        "belt": {
            "travel_cm": [round(float(v), 3) for v in p.belt.travel_cm],
            "stops": [[round(s.start_s, 3), round(s.duration_s, 3)] for s in p.belt.stops],
        },
        "gain": {cam: [round(float(v), 4) for v in p.gains[cam]] for cam in CAMERAS}
        if opts.lighting else None,
        "style": {"name": opts.style, "seed": opts.style_seed,
                  "held_out": is_held_out(opts.style, opts.style_seed)},
        "geometry": {"direction": g.direction, "px_per_cm": g.px_per_cm,
                     "distance_cm": g.distance_cm, "width": g.width, "height": g.height,
                     "belt_width_cm": g.belt_width_cm, "roi": list(g.roi),
                     "speed_cm_s": g.speed_cm_s},
        "notes": "frames entries are [frame, cx, cy, radius] in image pixels of that camera; "
                 "centre and radius of the object's body's circumscribing circle (shadow "
                 "excluded); listed while the centre is in the image"
                 + (", or any of the body is" if opts.truth_edges else "")
                 + ". nudge_dx_cm/nudge_dy_cm: image-axis shift of the centre at the worker; "
                 "nudge_turn_deg: turn, clockwise on screen.",
    }


def _nudge_fields(g: Geometry, o: Placed, out: Outcome) -> dict[str, float]:
    assert out.nudge is not None
    # The shift of the body's centre (not of its anchor: a turn moves the centre too).
    bx, by, _ = circle(o.look, 0, 0, g.px_per_cm)
    ax, ay, _ = circle(out.nudge.look, out.nudge.dx, out.nudge.dy, g.px_per_cm)
    dx, dy = g.vector_to_image(ax - bx, ay - by)
    # Canvas angles grow clockwise on screen (y down); a mirrored view turns the other way.
    turn = math.degrees(out.nudge.look.angle - o.look.angle) * (-1 if g.mirrored else 1)
    return {"nudge_dx_cm": round(dx / g.px_per_cm, 2), "nudge_dy_cm": round(dy / g.px_per_cm, 2),
            "nudge_turn_deg": round(turn, 1)}


def _subtle_truth(look: Any) -> dict[str, Any]:
    b = look.bruise
    return {
        "defect_style": b.style if b is not None else None,
        "hidden_defect": bool(b is not None and b.hidden),  # no crop can show it
        "marks": look.marks.names() if look.marks is not None else [],
    }


def _summary(opts: SimOptions, p: _Plan, truth: dict[str, Any],
             frame_ticks: dict[str, list[int]], seconds: float) -> SimSummary:
    objs = truth["objects"]
    return SimSummary(
        objects=sum(1 for o in objs if o["frames"]["anterior"]),
        removed=sum(1 for o in objs if o["removed"] and o["t_worker"] is not None),
        frames=p.belt.ticks,
        seconds=seconds,
        frames_written={cam: len(v) for cam, v in frame_ticks.items()},
        targets=sum(1 for o in objs if o["target"]),
        nudged=sum(1 for o in objs if o["nudged"]),
        belt_seconds=p.belt.ticks / opts.fps,
    )
