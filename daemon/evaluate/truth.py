"""Reading the simulator's (or anyone's) ground truth, docs/contracts.md "Ground truth"."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daemon.errors import DataError


@dataclass(frozen=True)
class TruthObject:
    id: int
    kind: int
    target: bool
    removed: bool
    # camera -> list of (frame, cx, cy, radius)
    frames: dict[str, list[tuple[int, float, float, float]]]
    # The truth's own word on whether the object's posterior passage ends inside the footage;
    # None: it does not say (the scorer then estimates it).
    complete: bool | None = None


@dataclass(frozen=True)
class Truth:
    fps: float
    objects: list[TruthObject]
    # Image size in pixels, for "centre in view" scoring; None where the truth does not say.
    size: tuple[int, int] | None = None


def load_truth(path: str | Path) -> Truth:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataError(f"{path}: truth file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(f"{path}: cannot read truth: {e}") from None
    except json.JSONDecodeError as e:
        raise DataError(f"{path}: not JSON: {e.msg} at line {e.lineno}") from None
    try:
        return _parse(data)
    except (KeyError, TypeError, ValueError) as e:
        raise DataError(f"{path}: not a truth file ({type(e).__name__}: {e})") from None


def _parse(data: Any) -> Truth:
    objects = []
    for o in data["objects"]:
        frames = {
            cam: [(int(f), float(x), float(y), float(r)) for f, x, y, r in o["frames"].get(cam, [])]
            for cam in ("anterior", "posterior")
        }
        objects.append(
            TruthObject(
                int(o["id"]),
                int(o.get("kind", 0)),
                bool(o.get("target", False)),
                bool(o["removed"]),
                frames,
                None if o.get("complete") is None else bool(o["complete"]),
            )
        )
    size = None
    if data.get("width") is not None and data.get("height") is not None:
        size = (int(data["width"]), int(data["height"]))
    return Truth(float(data["fps"]), objects, size)
