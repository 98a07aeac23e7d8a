#!/usr/bin/env python3
"""What the belt's texture flow costs a frame (daemon/vision/belt_flow.py): `see`, which runs
on every frame, and `measure`, which runs where no whole view measured the frame and on the
calibration's tenth of the others. Synthetic textured bands at the detector's half scale of
common frame sizes; one thread, median of the frames after the warm-up, best of --rounds.

    .venv/bin/python tools/bench_flow.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from daemon.vision.belt_flow import WARMUP, BeltFlow

SIZES = {"320x240 frame (twin)": (160, 90), "640x480 frame": (320, 180),
         "640x480, whole frame as belt": (320, 240)}


def one_round(w: int, h: int, frames: int = 60) -> tuple[float, float]:
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur(rng.normal(0.0, 1.0, (h, w + 8 * frames)).astype(np.float32),
                           (0, 0), 1.5)
    flow = BeltFlow((0, 0, w, h), (1.0, 0.0), px_per_cm=3.0)
    see, measure = [], []
    for k in range(frames):
        x = 8 * frames - 7 * k
        band = np.clip(100 + 40 * tex[:, x : x + w], 0, 255).astype(np.uint8)
        t0 = time.perf_counter()
        flow.see(band, k / 15.0)
        t1 = time.perf_counter()
        flow.measure()
        t2 = time.perf_counter()
        if k > WARMUP:
            see.append(t1 - t0)
            measure.append(t2 - t1)
    return float(np.median(see)) * 1000, float(np.median(measure)) * 1000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", action="store_true", help="leave OpenCV's threads as they are")
    args = ap.parse_args()
    if not args.threads:
        cv2.setNumThreads(1)
    for name, (w, h) in SIZES.items():
        rounds = [one_round(w, h) for _ in range(args.rounds)]
        see = min(r[0] for r in rounds)
        measure = min(r[1] for r in rounds)
        print(f"{name:30s} band {w}x{h}: see {see:.3f} ms, measure {measure:.3f} ms a frame")


if __name__ == "__main__":
    main()
