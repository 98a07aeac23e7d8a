#!/usr/bin/env python3
"""Milliseconds per frame for the simulator to draw one camera (docs/jets.md, "Sub-pixel
travel"): the same belt and produce drawn at whole-pixel travel (the belt band a plain copy) and at
sub-pixel travel (each sprite and the belt blended by area), alternately, in one process; the
best round of each is printed last.

    .venv/bin/python tools/bench_render.py [--width 320 --height 240 --px-per-cm 6]
        [--seconds 30] [--rounds 2] [--speed-changes]

The twin renders both cameras at 15 fps in real time, so its budget is 33 ms a frame."""

from __future__ import annotations

import argparse
import time

import cv2

from daemon.sim import scenario
from daemon.sim.render import CameraRenderer, Scene
from daemon.sim.scenario import SimOptions, plan
from daemon.sim.surface import BeltStrip


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--px-per-cm", type=float, default=6.0)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--speed-changes", action="store_true")
    a = ap.parse_args()
    cv2.setNumThreads(1)  # as the twin runs it
    opts = SimOptions(minutes=a.seconds / 60.0, seed=0, width=a.width, height=a.height,
                      px_per_cm=a.px_per_cm, speed_changes=a.speed_changes)
    p = plan(opts)
    style = opts.look()
    scene = Scene(p.geometry, p.objects, dict(p.outcomes),
                  BeltStrip(p.geometry, scenario._rng(0, scenario._BELT), style.belt),
                  style.shading, style.max_radius_cm())
    cam = CameraRenderer("anterior", scene, scenario._rng(0, scenario._CAMERA["anterior"]),
                         style, True)
    # Whole-pixel travel: the belt band is a plain copy (produce, laid at sub-pixel u_px, is
    # blended either way). A fraction that never rounds away: the belt is blended too.
    whole = [float(x) for x in p.travel_px]
    sub = [x + 0.37 for x in whole]
    for k in range(len(whole)):  # sprites are built and cached on first sight: not timed
        cam.render(sub[k], 1.0)
        cam.render(whole[k], 1.0)
    best: dict[str, float] = {}
    for r in range(a.rounds):
        for name, travel in (("whole-pixel", whole), ("sub-pixel", sub)):
            t0 = time.perf_counter()
            for x in travel:
                cam.render(x, 1.0)
            ms = 1000.0 * (time.perf_counter() - t0) / len(travel)
            best[name] = min(best.get(name, ms), ms)
            print(f"round {r + 1}  {name:11s} {ms:6.3f} ms/frame ({len(travel)} frames, "
                  f"{a.width}x{a.height} at {a.px_per_cm:g} px/cm)")
    # On a shared machine the least disturbed round is the nearest to the cost itself.
    print("  ".join(f"{k} best {v:.3f} ms/frame" for k, v in best.items()))


if __name__ == "__main__":
    main()
