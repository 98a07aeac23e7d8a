#!/usr/bin/env python3
"""Frames per second of detection + tracking + labelling for both camera streams, with a
per-stage breakdown. Decoding is timed separately (frames are decoded into memory first), so the
number is the pipeline's own cost. Run it pinned to one core:

    taskset -c 0 .venv/bin/python tools/bench_pipeline.py --config DIR/scene.toml [--repeat 3]

With no --config it simulates 1 minute of the paper set-up first."""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2

from daemon.config import load_config
from daemon.observe import Observer
from daemon.runtime import pipeline
from daemon.runtime.pipeline import CAMERAS, Camera, build_pipeline
from daemon.sources.source import Frame, open_source
from daemon.vision import crops
from daemon.vision.detect import Detector
from daemon.vision.marks import MarkFilter
from daemon.vision.track import Tracker

STAGES = ("detect", "crops", "track", "belt", "marks", "observe")


def timed(stage: str, fn: Callable[..., Any], acc: dict[str, float]) -> Callable[..., Any]:
    def wrapper(*a: Any, **k: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            acc[stage] += time.perf_counter() - t0

    return wrapper


def decode_all(cfg: Any) -> tuple[list[tuple[str, Frame]], float]:
    t0 = time.perf_counter()
    streams = {
        n: list(open_source(cfg.resolve_source(getattr(cfg.cameras, n).source), cfg.cameras.fps))
        for n in CAMERAS
    }
    seconds = time.perf_counter() - t0
    merged = [(n, f) for n in CAMERAS for f in streams[n]]
    merged.sort(key=lambda nf: (nf[1].t, CAMERAS.index(nf[0])))
    return merged, seconds


def run_once(cfg: Any, frames: list[tuple[str, Frame]]) -> tuple[float, dict[str, float]]:
    acc: dict[str, float] = defaultdict(float)
    # belt: the odometer (the tracks' speed samples, and the belt's texture flow where no whole
    # view measured a frame); marks: the filter of what came round again with the belt loop.
    patches = [
        (Detector, "detect"),
        (Tracker, "update"),
        (Camera, "measure_belt"),
        (MarkFilter, "detections"),
        (Observer, "update"),
    ]
    saved = [(cls, name, getattr(cls, name)) for cls, name in patches]
    saved_crop = pipeline.crop_object
    try:
        stages = ("detect", "track", "belt", "marks", "observe")
        for (cls, name, fn), stage in zip(saved, stages, strict=True):
            setattr(cls, name, timed(stage, fn, acc))
        pipeline.crop_object = timed("crops", crops.crop_object, acc)  # type: ignore[assignment]
        pipe = build_pipeline(cfg, None)
        t0 = time.perf_counter()
        for name, frame in frames:
            pipe.process(name, frame)
        pipe.flush()
        total = time.perf_counter() - t0
    finally:
        for cls, name, fn in saved:
            setattr(cls, name, fn)
        pipeline.crop_object = saved_crop  # type: ignore[assignment]
    return total, dict(acc)


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--config", help="scene.toml of the footage to time")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--minutes", type=float, default=1.0, help="simulated minutes with no --config")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    tmp = None
    if args.config:
        cfg = load_config(args.config)
    else:
        from daemon.sim.scenario import SimOptions, simulate

        tmp = tempfile.TemporaryDirectory(prefix="vegbot-bench-")
        simulate(Path(tmp.name), SimOptions(minutes=args.minutes, seed=3, task=1))
        cfg = load_config(Path(tmp.name) / "scene.toml")
    frames, decode_s = decode_all(cfg)
    n = len(frames)
    cpus = len(os.sched_getaffinity(0))
    print(
        f"{n} frames (both cameras), {n / 2 / cfg.cameras.fps:.0f} s of belt; "
        f"{cpus} CPU(s) allowed; OpenCV threads 1"
    )
    print(f"decode (not counted below): {n / decode_s:.0f} frames/s")
    totals, per_stage = [], defaultdict(list)
    for i in range(args.repeat):
        total, acc = run_once(cfg, frames)
        totals.append(total)
        for s in STAGES:
            per_stage[s].append(acc.get(s, 0.0))
        print(f"  run {i + 1}: {n / total:.0f} frames/s")
    med = statistics.median(totals)
    realtime = 2 * cfg.cameras.fps
    print(
        f"pipeline: median {n / med:.0f} frames/s both cameras = {n / med / realtime:.1f}x real "
        f"time (target >= 4x = {4 * realtime:.0f} frames/s)"
    )
    for s in STAGES:
        ms = statistics.median(per_stage[s]) / n * 1000
        print(f"  {s:<8} {ms:6.3f} ms/frame  {100 * statistics.median(per_stage[s]) / med:5.1f} %")
    other = med - sum(statistics.median(per_stage[s]) for s in STAGES)
    print(f"  {'other':<8} {other / n * 1000:6.3f} ms/frame  {100 * other / med:5.1f} %")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
