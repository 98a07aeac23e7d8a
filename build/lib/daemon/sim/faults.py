"""Camera faults: which clock ticks a camera skips, and which written frames arrive corrupt.

A skipped tick is simply not written, so the next written frame shows the belt two or more steps
further on, exactly like a USB webcam that drops frames under load.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CORRUPT_KINDS = ("black", "noise", "half_grey")


@dataclass(frozen=True)
class Corruption:
    kind: str  # one of CORRUPT_KINDS
    valid_rows: int  # rows from the top that still show the real image (0 for black/noise)


@dataclass(frozen=True)
class CameraFaults:
    dropped: frozenset[int] = frozenset()  # ticks not written
    corrupt: dict[int, Corruption] = field(default_factory=dict)  # keyed by tick

    def written(self, tick: int) -> bool:
        return tick not in self.dropped


def no_faults() -> CameraFaults:
    return CameraFaults()


def random_faults(ticks: int, fps: float, height: int, rng: np.random.Generator) -> CameraFaults:
    duration = ticks / fps
    dropped: set[int] = set()
    # About one skip every 4 s, each losing 1-3 consecutive ticks; at least one per run.
    for _ in range(max(1, int(rng.poisson(duration / 4.0)))):
        start = int(rng.integers(1, max(2, ticks - 4)))
        dropped.update(range(start, min(ticks - 1, start + int(rng.integers(1, 4)))))
    corrupt: dict[int, Corruption] = {}
    # A few corrupt frames: about one every 30 s, at least one per run.
    candidates = [k for k in range(1, ticks) if k not in dropped]
    n = min(len(candidates), max(1, int(rng.poisson(duration / 30.0))))
    for k in rng.choice(candidates, size=n, replace=False) if n else []:
        kind = CORRUPT_KINDS[int(rng.integers(0, len(CORRUPT_KINDS)))]
        rows = int(rng.integers(height // 3, 2 * height // 3)) if kind == "half_grey" else 0
        corrupt[int(k)] = Corruption(kind, rows)
    return CameraFaults(frozenset(dropped), corrupt)
