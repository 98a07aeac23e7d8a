"""Writing what the simulator knows: scene.toml (the scene contract) and truth.json.

Both follow the contracts in DESIGN.md. scene.toml carries only the contract's keys (a strict
config reader must accept it); truth.json carries the contract's fields plus extras that scorers
and tests may use, which readers of the contract simply ignore.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from daemon.sim.geometry import CAMERAS, Geometry


@dataclass
class Track:
    """Everything recorded about one object while the clip was rendered."""

    frames: dict[str, list[list[float]]] = field(
        default_factory=lambda: {cam: [] for cam in CAMERAS})

    def add(self, camera: str, frame: int, cx: float, cy: float, radius: float) -> None:
        self.frames[camera].append([frame, round(cx, 1), round(cy, 1), round(radius, 1)])


def scene_toml(g: Geometry, fps: float) -> str:
    def roi() -> str:
        return "[" + ", ".join(str(v) for v in g.roi) + "]"

    return (
        "# Written by `vegbot simulate`; nominal settings of the simulated belt.\n"
        "[belt]\n"
        f"speed_cm_s = {float(g.speed_cm_s)!r}\n"
        f'direction = "{g.direction}"\n'
        "[cameras]\n"
        f"fps = {float(fps)!r}\n"
        f"distance_cm = {float(g.distance_cm)!r}\n"
        f"px_per_cm = {float(g.px_per_cm)!r}\n"
        "[cameras.anterior]\n"
        'source = "anterior.mp4"\n'
        f"roi = {roi()}  # belt band, x0 y0 x1 y1 px\n"
        "[cameras.posterior]\n"
        'source = "posterior.mp4"\n'
        f"roi = {roi()}\n"
    )


def write_text_atomic(path: Path, text: str) -> None:
    # A reader (or a crash) never sees half a file: write beside it, then rename over it.
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def write_truth(path: Path, truth: dict[str, Any]) -> None:
    write_text_atomic(path, json.dumps(truth, separators=(",", ":")) + "\n")
