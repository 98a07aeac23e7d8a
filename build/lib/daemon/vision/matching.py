"""Greedy one-to-one matching, nearest first: how the tracker pairs tracks with blobs and how the
scorer pairs objects with detections."""

from __future__ import annotations

from collections.abc import Iterable


def greedy_pairs(candidates: Iterable[tuple[float, int, int]]) -> list[tuple[int, int]]:
    """candidates: (cost, a, b) for every allowed pairing. Takes the cheapest first, each a and
    each b at most once; equal costs go by (a, b), so the result never depends on input order."""
    used_a: set[int] = set()
    used_b: set[int] = set()
    out = []
    for _, a, b in sorted(candidates):
        if a in used_a or b in used_b:
            continue
        used_a.add(a)
        used_b.add(b)
        out.append((a, b))
    return out
