"""What the learning stage was given during one replay, in order, for the offline study.

The study (daemon/learn/study.py) re-runs the learner on exactly these calls — every anterior
frame's tick, every prediction request with its crops, every label with its crops — so a learner
setting is judged without detection, tracking or labelling running again. Crops are kept as the
pipeline cut them (crops.size), before they are resized to the net's input, so the study may try
another input size too. No torch here: the recorder lives in the main process.

File (numpy .npz): `ops` int64 N x 6 (kind, frame, track, flag, first crop, crop count), `t`
float64 N, `crops` uint8 K x S x S x 3, `meta` a JSON string. kind 0 is a tick (frame, t),
1 a prediction request (flag: the model version the replay served it with), 2 a label (flag:
removed)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from daemon.config import LearnConfig
from daemon.errors import DataError

TICK, PREDICT, LABEL = 0, 1, 2
FORMAT = 1


@dataclass
class Recording:
    ops: np.ndarray  # N x 6 int64
    t: np.ndarray  # N float64
    crops: np.ndarray  # K x S x S x 3 uint8
    meta: dict[str, Any]

    def crops_of(self, row: np.ndarray) -> np.ndarray:
        start, count = int(row[4]), int(row[5])
        return self.crops[start : start + count]


class Recorder:
    """Collects the learning stage's calls; `save` writes them once, at the end of the replay."""

    def __init__(self, path: Path, cfg: LearnConfig, fps: float) -> None:
        self.path = Path(path)
        self.meta = {"format": FORMAT, "fps": fps, "learn": asdict(cfg)}
        self._ops: list[tuple[int, int, int, int, int, int]] = []
        self._t: list[float] = []
        self._crops: list[np.ndarray] = []
        self._n_crops = 0
        # A track's crops are stored once: its label reuses what its prediction stored.
        self._stored: dict[int, tuple[int, int]] = {}

    def tick(self, frame: int, t: float) -> None:
        self._ops.append((TICK, frame, -1, 0, 0, 0))
        self._t.append(t)

    def predict(self, track: int, frame: int, t: float, crops: Sequence[np.ndarray],
                version: int) -> None:
        start, count = self._store(track, crops)
        self._ops.append((PREDICT, frame, track, version, start, count))
        self._t.append(t)

    def label(self, track: int, frame: int, removed: bool, crops: Sequence[np.ndarray]) -> None:
        start, count = self._store(track, crops)
        self._ops.append((LABEL, frame, track, int(removed), start, count))
        self._t.append(float("nan"))

    def _store(self, track: int, crops: Sequence[np.ndarray]) -> tuple[int, int]:
        known = self._stored.get(track)
        if known is not None and known[1] == len(crops):
            return known
        self._crops.extend(crops)
        span = (self._n_crops, len(crops))
        self._n_crops += len(crops)
        self._stored[track] = span
        return span

    def save(self) -> Path:
        crops = np.stack(self._crops) if self._crops else np.zeros((0, 1, 1, 3), np.uint8)
        tmp = self.path.with_name(self.path.name + ".tmp.npz")
        np.savez(
            tmp,
            ops=np.asarray(self._ops, np.int64).reshape(-1, 6),
            t=np.asarray(self._t, np.float64),
            crops=crops,
            meta=np.asarray(json.dumps(self.meta)),
        )
        os.replace(tmp, self.path)
        return self.path


def load_recording(path: str | Path) -> Recording:
    try:
        with np.load(path, allow_pickle=False) as z:
            rec = Recording(z["ops"], z["t"], z["crops"], json.loads(str(z["meta"])))
    except (OSError, ValueError, KeyError) as e:
        raise DataError(
            f"{path}: not a label recording from `vegbot replay --dump-labels`: {e}"
        ) from None
    if rec.meta.get("format") != FORMAT:
        raise DataError(f"{path}: recording format {rec.meta.get('format')}, expected {FORMAT}")
    return rec
