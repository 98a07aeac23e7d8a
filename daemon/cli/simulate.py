"""`vegbot simulate`: render two-camera belt footage with ground truth."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from daemon.sim.geometry import DIRECTIONS
from daemon.sim.kinds import KIND_NAMES
from daemon.sim.scenario import SimOptions, SimSummary, simulate
from daemon.sim.style import (
    HELD_OUT_SEEDS,
    HELD_OUT_STYLES,
    STYLE_NAMES,
    is_held_out,
    style_for,
)
from daemon.sim.worker import BRUISE_TASK

EX_USAGE = 64
EX_CANTCREAT = 73  # sysexits: cannot create an output file


def _positive(value: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value}")
    return v


def _probability(value: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {value!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"must be within 0..1, got {value}")
    return v


def _frame_size(value: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not WxH (e.g. 640x480): {value!r}") from None
    return w, h


def _bgr(value: str) -> tuple[float, float, float]:
    """B,G,R (0..255 each), or a hex colour #RRGGBB."""
    v = value.strip()
    try:
        if v.startswith("#") and len(v) == 7:
            r, g, b = (int(v[i : i + 2], 16) for i in (1, 3, 5))
            return float(b), float(g), float(r)
        b_, g_, r_ = (float(c) for c in v.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not B,G,R or #RRGGBB: {value!r}") from None
    return b_, g_, r_


def _task(value: str) -> int:
    """An int 0..7 (checked by choices); "bruise" or "bruised" is another name for 0."""
    if value.strip().lower() in ("bruise", "bruised", "bruises"):
        return BRUISE_TASK
    try:
        return int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not a task: {value!r} (0 or 'bruise': bruised objects; 1..7: a kind)") from None


def task_name(task: int) -> str:
    if task == BRUISE_TASK:
        return "remove bruised objects"
    return f"remove kind {task} ({KIND_NAMES[task]})"


def add_subcommand(subparsers: Any) -> None:
    kinds = ", ".join(f"{k} {name}" for k, name in KIND_NAMES.items())
    p = subparsers.add_parser(
        "simulate",
        help="render two-camera belt footage with ground truth",
        description="Render anterior.mp4, posterior.mp4, scene.toml and truth.json into DIR. "
        f"Kinds: {kinds}. Task 0 (or 'bruise'): some objects of every kind carry dark bruises "
        "(3-10 % of their surface, about 1 in 7 objects), and the worker removes those.",
    )
    p.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder")
    p.add_argument("--minutes", type=_positive, default=3.0, help="belt time (default 3)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--task", type=_task, default=None, choices=range(0, max(KIND_NAMES) + 1),
                   metavar="K",
                   help="what the worker removes: 0 (or 'bruise') bruised objects of any kind, "
                   f"1..{max(KIND_NAMES)} every object of that kind (default 1, or the style's "
                   "first kind where it draws no kind 1)")
    p.add_argument("--lighting", action="store_true",
                   help="light drift, flicker and exposure jumps")
    p.add_argument("--speed-changes", action="store_true",
                   help="belt speed 30-70 cm/s with full stops")
    p.add_argument("--touching", action="store_true", help="objects arrive in touching groups")
    p.add_argument("--dropped-frames", action="store_true",
                   help="cameras skip frames; a few corrupt frames")
    p.add_argument("--worker-error", type=_probability, default=0.01, metavar="E",
                   help="P(worker misses a target); non-targets are taken at E/2 (default 0.01)")
    p.add_argument("--hands", type=_probability, default=0.0, metavar="P",
                   help="P(the worker's hands, picking an object, shift and turn a neighbour "
                   "near it) (default 0)")
    geo = p.add_argument_group("belt geometry (written into scene.toml; truth in image pixels)")
    geo.add_argument("--direction", choices=DIRECTIONS, default="+x",
                     help="image direction of travel, both cameras (default +x)")
    geo.add_argument("--fps", type=_positive, default=30.0, help="camera rate (default 30)")
    geo.add_argument("--px-per-cm", type=_positive, default=12.0, help="image scale (default 12)")
    geo.add_argument("--distance-cm", type=_positive, default=90.0,
                     help="anterior to posterior view centre along the belt (default 90)")
    geo.add_argument("--frame-size", type=_frame_size, default=(640, 480), metavar="WxH",
                     help="image size (default 640x480)")
    geo.add_argument("--belt-width-cm", type=_positive, default=30.0,
                     help="belt width; wider than the view fills it (default 30)")
    geo.add_argument("--speed", type=_positive, default=50.0, metavar="CM_S",
                     help="nominal belt speed, cm/s (default 50)")
    look = p.add_argument_group("look (daemon/sim/style.py)")
    look.add_argument("--style", choices=STYLE_NAMES, default="default",
                      help="named look, or 'random' with --style-seed. HELD-OUT, never tune on: "
                      f"{', '.join(HELD_OUT_STYLES)} and random seeds "
                      f"{HELD_OUT_SEEDS.start}..{HELD_OUT_SEEDS.stop - 1} (default: default)")
    look.add_argument("--style-seed", type=int, default=None, metavar="N",
                      help="seed of a random style")
    look.add_argument("--belt-colour", type=_bgr, default=None, metavar="B,G,R",
                      help="belt colour (B,G,R 0..255 or #RRGGBB), over the style's")
    look.add_argument("--centre-truth", dest="truth_edges", action="store_false",
                      help="truth lists objects only while their centre is in view (the old "
                      "simulator's truth), not while any part is (docs/contracts.md)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    task = args.task
    if task is None:
        try:
            task = style_for(args.style, args.style_seed).default_task()
        except ValueError as e:
            print(f"vegbot simulate: {e}", file=sys.stderr)
            return EX_USAGE
    opts = SimOptions(minutes=args.minutes, seed=args.seed, task=task,
                      lighting=args.lighting, speed_changes=args.speed_changes,
                      touching=args.touching, dropped_frames=args.dropped_frames,
                      worker_error=args.worker_error, fps=args.fps, direction=args.direction,
                      px_per_cm=args.px_per_cm, distance_cm=args.distance_cm,
                      width=args.frame_size[0], height=args.frame_size[1],
                      belt_width_cm=args.belt_width_cm, speed_cm_s=args.speed,
                      style=args.style, style_seed=args.style_seed,
                      belt_colour=args.belt_colour, truth_edges=args.truth_edges,
                      hands=args.hands)
    show = sys.stderr.isatty()
    started = time.perf_counter()

    def progress(frac: float) -> None:
        if show:
            elapsed = time.perf_counter() - started
            sys.stderr.write(f"\rsimulating {frac * 100:5.1f}%  {elapsed:5.1f} s")
            sys.stderr.flush()

    try:
        summary = simulate(args.out, opts, progress)
    except ValueError as e:
        print(f"vegbot simulate: {e}", file=sys.stderr)
        return EX_USAGE
    except (OSError, RuntimeError) as e:
        print(f"vegbot simulate: cannot write {args.out}: {e}", file=sys.stderr)
        return EX_CANTCREAT
    finally:
        if show:
            sys.stderr.write("\n")
    print(report(args.out, opts, summary))
    return 0


def report(out: Path, opts: SimOptions, s: SimSummary) -> str:
    flags = (("lighting", opts.lighting), ("speed changes", opts.speed_changes),
             ("touching", opts.touching), ("dropped frames", opts.dropped_frames))
    hard = [name for name, on in flags if on]
    written = ", ".join(f"{cam} {n}" for cam, n in s.frames_written.items())
    wanted = "bruised" if opts.task == BRUISE_TASK else "of the task's kind"
    return "\n".join([
        f"simulated {s.belt_seconds:.0f} s of belt into {out}",
        f"  task:      {task_name(opts.task)}, worker error {opts.worker_error:g}",
        f"  belt:      {opts.direction}, {opts.speed_cm_s:g} cm/s, {opts.px_per_cm:g} px/cm, "
        f"cameras {opts.distance_cm:g} cm apart, {opts.width}x{opts.height}, "
        f"belt {opts.belt_width_cm:g} cm wide",
        f"  style:     {opts.style}" + (f" seed {opts.style_seed}" if opts.style_seed is not None
                                         else "")
        + ("  (HELD-OUT: report apart, never tune on)"
           if is_held_out(opts.style, opts.style_seed) else ""),
        f"  hard:      {', '.join(hard) if hard else 'none'}",
        f"  objects:   {s.objects} ({s.targets} {wanted}), {s.removed} removed, "
        f"{s.nudged} nudged",
        f"  frames:    {s.frames} per camera at {opts.fps:g} fps; written: {written}",
        f"  wall:      {s.seconds:.1f} s  ({s.realtime_factor:.1f}x real time)",
        "  files:     anterior.mp4 posterior.mp4 scene.toml truth.json",
    ])
