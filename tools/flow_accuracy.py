#!/usr/bin/env python3
"""How well the belt's texture flow (daemon/vision/belt_flow.py) measures the belt, frame by
frame, on a clip with ground truth (docs/clock.md, "The belt's own texture").

    .venv/bin/python tools/flow_accuracy.py CLIP [CLIP ...] [--camera anterior]

CLIP is a folder with scene.toml, the camera's video and truth.json (docs/contracts.md), such
as `vegbot simulate` writes. The flow is measured in every frame at the detector's scale, as
`Camera.measure_belt` would where no whole view measured the frame, and compared with the
truth's own belt speed for that frame: the median along-belt shift of the objects the truth
shows in both frames. Frames where the truth shows none are the empty belt, where tracks
measure nothing: for them only the samples' median is printed."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from daemon.config import load_config
from daemon.errors import ConfigError, DataError
from daemon.runtime.pipeline import build_camera
from daemon.vision.belt import BeltFrame, BeltMotion


def truth_speeds(path: Path, camera: str, geom: BeltFrame, fps: float) -> dict[int, float]:
    """Frame -> the belt's speed (cm/s) from frame - 1 to frame, by the truth's objects."""
    shifts: dict[int, list[float]] = {}
    ax, ay = geom.axis
    for o in json.loads(path.read_text())["objects"]:
        at = {int(f): (x, y) for f, x, y, _ in o["frames"].get(camera, [])}
        for f, (x, y) in at.items():
            if f - 1 in at:
                px, py = at[f - 1]
                shifts.setdefault(f, []).append(((x - px) * ax + (y - py) * ay) / geom.px_per_cm)
    return {f: float(np.median(v)) * fps for f, v in shifts.items()}


def measure(clip: Path, camera: str) -> str:
    cfg = load_config(clip / "scene.toml")
    cam = cfg.cameras.anterior if camera == "anterior" else cfg.cameras.posterior
    fps = cfg.cameras.fps
    video = cv2.VideoCapture(str(cfg.resolve_source(cam.source)))
    w, h = int(video.get(cv2.CAP_PROP_FRAME_WIDTH)), int(video.get(cv2.CAP_PROP_FRAME_HEIGHT))
    # The pipeline's own camera: its detector's downscaling and gain, and its flow.
    view = build_camera(camera, (w, h), detect=cfg.detect, track=cfg.track,
                        direction=cfg.belt.direction, px_per_cm=cfg.cameras.px_per_cm,
                        roi=cam.roi, belt=BeltMotion(cfg.belt.speed_cm_s))
    geom, det, flow = view.geom, view.detector, view.flow
    if flow is None:
        return f"{clip}: the region of interest is too small for the flow"
    truth = truth_speeds(clip / "truth.json", camera, geom, fps)
    got: list[tuple[int, float | None]] = []
    spent = 0.0
    f = 0
    while True:
        ok, image = video.read()
        if not ok:
            break
        det.detect(image)
        assert det.grey is not None
        started = time.perf_counter()
        flow.see(det.grey, f / fps)
        v = flow.measure()
        spent += time.perf_counter() - started
        got.append((f, v))
        f += 1
    pairs = got[1:]
    err = np.array([abs(v - truth[f]) for f, v in pairs if v is not None and f in truth])
    empty = [v for f, v in pairs if f not in truth and v is not None]
    n_empty = sum(1 for f, _ in pairs if f not in truth)
    sampled = sum(1 for _, v in pairs if v is not None)
    line = (f"{clip.name}: {sampled} of {len(pairs)} frames with a sample, "
            f"{1000 * spent / max(1, f):.2f} ms a frame (see + measure in every frame)")
    if len(err):
        line += (f"; |error| cm/s median {np.median(err):.3f}, p90 {np.quantile(err, 0.9):.3f},"
                 f" p99 {np.quantile(err, 0.99):.3f}, max {err.max():.2f}")
    median_empty = f"{np.median(empty):.2f} cm/s" if empty else "-"
    line += f"; empty belt: {len(empty)} of {n_empty} frames sampled, median {median_empty}"
    nominal = cfg.belt.speed_cm_s
    if empty and math.isfinite(nominal):
        line += f" (nominal {nominal:g})"
    return line


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("clips", type=Path, nargs="+")
    ap.add_argument("--camera", choices=("anterior", "posterior"), default="anterior")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    for clip in args.clips:
        try:
            print(measure(clip, args.camera), flush=True)
        except (ConfigError, DataError, OSError, ValueError, KeyError) as e:
            print(f"flow_accuracy: {clip}: {e}", file=sys.stderr)
            return 66
    return 0


if __name__ == "__main__":
    sys.exit(main())
