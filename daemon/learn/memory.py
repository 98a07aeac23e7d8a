"""What the learner trains on: labelled crops, and how a batch is drawn from them.

The paper's buffer holds the crops labelled within the last iota anterior frames. At one object a
second that is 3-4 objects, so the removed class (one kind in seven) is missing from most steps
and the net forgets it between sightings. Beside that buffer we keep, per class, the most recent
`memory_per_class` crops; when the memory is on, `recent_fraction` of each batch comes from the
buffer and the rest from the memory, half from each class. That balances the classes the net sees
without weighting the loss, so p_remove stays a probability of a balanced prior; the decision
threshold is the place to trade recall for precision."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Sample:
    frame: int  # anterior frame at which the label arrived
    removed: bool
    crops: np.ndarray  # N x S x S x 3 uint8


@dataclass
class TrainingMemory:
    buffer_frames: int
    per_class: int
    recent_fraction: float
    recent: deque[Sample] = field(default_factory=deque)
    # per class: individual crops, newest last
    classes: tuple[deque[np.ndarray], deque[np.ndarray]] = field(init=False)
    now: int = 0
    labels_seen: int = 0

    def __post_init__(self) -> None:
        self.classes = (deque(maxlen=self.per_class or 1), deque(maxlen=self.per_class or 1))

    def add(self, frame: int, removed: bool, crops: np.ndarray) -> None:
        self.labels_seen += 1
        self.recent.append(Sample(frame, removed, crops))
        if self.per_class:
            self.classes[int(removed)].extend(crops)
        self.advance(frame)

    def advance(self, frame: int) -> None:
        self.now = max(self.now, frame)
        while self.recent and self.recent[0].frame <= self.now - self.buffer_frames:
            self.recent.popleft()

    def ready(self) -> bool:
        return bool(self.recent) or (self.per_class > 0 and any(self.classes))

    def batch(self, size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """size crops and their labels (0 kept, 1 removed); empty when nothing is ready."""
        recent = [(c, int(s.removed)) for s in self.recent for c in s.crops]
        pools = [(k, p) for k, p in enumerate(self.classes) if p] if self.per_class else []
        n_recent = size if not pools else min(len(recent), round(size * self.recent_fraction))
        picked = [recent[i] for i in rng.integers(0, len(recent), n_recent)] if recent else []
        for j in range(size - len(picked) if pools else 0):
            label, pool = pools[j % len(pools)]
            picked.append((pool[int(rng.integers(0, len(pool)))], label))
        if not picked:
            return np.empty((0,), np.uint8), np.empty((0,), np.int64)
        return np.stack([c for c, _ in picked]), np.asarray([k for _, k in picked], np.int64)

    def class_arrays(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Each class memory as one N x S x S x 3 array (None when empty), for memory.pt."""
        kept, removed = (np.stack(c) if c else None for c in self.classes)
        return kept, removed

    def restore_classes(self, kept: np.ndarray | None, removed: np.ndarray | None) -> None:
        for pool, arr in zip(self.classes, (kept, removed), strict=True):
            pool.clear()
            if arr is not None:
                pool.extend(arr)

    def restore_recent(self, recent: list[tuple[int, bool, np.ndarray]], now: int,
                       labels_seen: int) -> None:
        self.recent = deque(Sample(f, r, c) for f, r, c in recent)
        self.now = now
        self.labels_seen = labels_seen
