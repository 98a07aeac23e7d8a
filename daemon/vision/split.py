"""Splitting a foreground blob that is two or more touching objects — the paper's open problem.

Seeds are the distance transform's peaks (one per object core). Pixels go to the seed that wins a
power-distance contest (|p - c| - r), which cuts touching discs of unequal size at their contact
point. A cut between two pieces is kept where any of three things says they are two objects:

- Notches: both ends of the cut lie inside the pair's convex hull by a good fraction of the
  smaller piece's radius. Two convex objects pressed together leave a notch on each side of the
  contact, however wide it is.
- Hue: the two pieces, and their cores (the pixels around each seed), differ plainly in chroma
  (Lab a, b; shading and highlights change lightness, not hue). A cucumber lying along a tomato
  may leave only one notch, but differs in hue. The cores lie well inside their objects even
  where the power-distance cut misses the true contact and a piece takes in part of its
  neighbour. Cores of four fifths of their seed's radius, and the pieces' medians besides, keep
  a bruise or a banana's green tip from passing for another object.
- Rims: one end is notched and the lightness dips on the line between the two cores. Produce is
  lit brightest in its middle and shaded towards its rim, so between the cores of two cucumbers
  lying end to end the line crosses two rims; a bruise between two cores of one banana is a dip
  too, but with no notch beside it.

A banana has seeds along its ridge, but every cut across it ends on its convex outer side, its
cores and pieces are the same yellow and its ridge is evenly lit, so it stays whole; its tapered
tip, greener and darker, is a core too thin to be judged by colour or rims (TIP_CORE). Where the
seeds find nothing to cut, a thin object lying along a round one (no core of its own in the
distance transform) is cut off between two deep concavities of the outline, if both pieces come
out clearly more convex."""

from __future__ import annotations

import cv2
import numpy as np

MAX_SEEDS = 12  # a blob is at most a handful of objects; this bounds the cost of a bad blob
# Chroma distance (OpenCV's 8-bit Lab a, b) that marks two objects, for cores and pieces alike.
# Measured on two touching clips: 20 over-splits, 30 misses more pairs.
HUE_SPLIT = 25.0
CORE_FRACTION = 0.8  # a core is the disc of this fraction of its seed's inscribed radius
# Dip in lightness on the line between two cores, as a fraction of the darker core's, that marks
# the two rims of objects pressed together (measured: 0.2 and 0.25 work alike, 0.15 over-splits).
VALLEY_SPLIT = 0.2
NOTCH_FLOOR_PX = 2.5  # the jaggies of a low-resolution outline reach one or two pixels
# Hue and rims (the tests without a notch on each side) judge between two cores; a core barely
# above the thinnest seed there is (min_radius_px) is where an elongated object tapers, the tip
# of a banana or the stalk end of a cucumber, darker and greener than its body. Such a core must
# show notches on both sides to count as an object of its own. (Measured: the tips that cut
# single bananas on foreign footage were 1.03 x the floor; the thinnest object split by hue or
# rims in our touching footage, 1.5 x.)
TIP_CORE = 1.25
# A seed whose core differs from its own piece's colour by this much lies where two objects meet
# (at their crotch the union is thick), not inside one. Twice the hue split: a real object's
# core disc can reach over its rim into a neighbour and take in some of its colour (measured up
# to 26 on touching footage; a crotch seed between a cucumber and a tomato, 67).
STRADDLE = 2 * HUE_SPLIT


def split_blob(
    mask: np.ndarray,
    min_radius_px: float,
    lab: np.ndarray | None = None,
    notch_ratio: float = 0.25,
) -> list[np.ndarray]:
    """mask: uint8 0/1 image of one connected blob; lab: the same crop in Lab colour, if the
    hue and rim tests are wanted (without it, only the outline decides). Returns one 0/1 mask
    per object."""
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
    dmax = float(dist.max())
    if dmax < 2 * min_radius_px:
        return [mask]
    seeds = _seeds(dist, dmax, min_radius_px)
    if len(seeds) < 2:
        return _split_at_defects(mask, min_radius_px)
    labels = _assign(mask, dist, seeds)
    groups = _merge_weak_cuts(labels, seeds, notch_ratio, lab, TIP_CORE * min_radius_px)
    if len(groups) < 2:
        return _split_at_defects(mask, min_radius_px)
    pieces = []
    for g in groups:  # a piece may still be a thin object along a round one
        pieces += _split_at_defects(np.isin(labels, list(g)).astype(np.uint8), min_radius_px)
    return pieces


def _seeds(dist: np.ndarray, dmax: float, min_radius_px: float) -> list[tuple[np.ndarray, float]]:
    # A small window: a thin cucumber's ridge beside a big tomato is a peak of its own.
    k = max(3, int(2 * min_radius_px) | 1)
    local_max = (
        dist >= cv2.dilate(dist, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))) - 1e-3
    )
    peaks = (local_max & (dist >= max(0.2 * dmax, min_radius_px))).astype(np.uint8)
    n, plateau = cv2.connectedComponents(peaks, connectivity=8)
    seeds = []
    for i in range(1, n):
        ys, xs = np.nonzero(plateau == i)
        centre = np.array([xs.mean(), ys.mean()], dtype=np.float32)
        seeds.append((centre, float(dist[ys, xs].max())))
    seeds.sort(key=lambda s: -s[1])
    return seeds[:MAX_SEEDS]


def _assign(
    mask: np.ndarray, dist: np.ndarray, seeds: list[tuple[np.ndarray, float]]
) -> np.ndarray:
    h, w = mask.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    scores = np.stack([np.hypot(xs - c[0], ys - c[1]) - r for c, r in seeds])
    labels = np.argmin(scores, axis=0).astype(np.int32) + 1
    labels[mask == 0] = 0
    return labels


def _core_hues(
    mask: np.ndarray, seeds: list[tuple[np.ndarray, float]], lab: np.ndarray
) -> np.ndarray:
    """Median chroma (a, b) of each seed's core: a median, so that a spot or a highlight inside
    the core does not move it."""
    hues = np.zeros((len(seeds), 2), np.float32)
    h, w = mask.shape
    for k, (c, r) in enumerate(seeds):
        rad = max(1, int(CORE_FRACTION * r))
        cx, cy = int(round(float(c[0]))), int(round(float(c[1])))
        x0, y0 = max(0, cx - rad), max(0, cy - rad)
        x1, y1 = min(w, cx + rad + 1), min(h, cy + rad + 1)
        core = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.circle(core, (cx - x0, cy - y0), rad, 1, -1)
        inside = (core > 0) & mask[y0:y1, x0:x1]
        if inside.any():
            hues[k] = np.median(lab[y0:y1, x0:x1][inside][:, 1:].astype(np.float32), axis=0)
    return hues


def _piece_hues(labels: np.ndarray, lab: np.ndarray, n: int) -> np.ndarray:
    """Median chroma of each piece: a bruise can fill a core, but not most of a piece."""
    flat = labels.ravel()
    order = np.argsort(flat, kind="stable")
    chroma = lab.reshape(-1, 3)[order, 1:].astype(np.float32)
    bounds = np.searchsorted(flat[order], np.arange(n + 2))
    hues = np.zeros((n, 2), np.float32)
    for k in range(1, n + 1):
        lo, hi = bounds[k], bounds[k + 1]
        if hi > lo:
            hues[k - 1] = np.median(chroma[lo:hi], axis=0)
    return hues


def _pair_hull(labels: np.ndarray, a: int, b: int) -> np.ndarray:
    """Hull of the two pieces alone: the whole blob's hull would put a banana's convex outer side
    deep inside when a potato lies next to it."""
    pair = ((labels == a) | (labels == b)).astype(np.uint8)
    contours, _ = cv2.findContours(pair, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    return cv2.convexHull(np.concatenate(contours))


def _valley(seeds: list[tuple[np.ndarray, float]], a: int, b: int, lightness: np.ndarray) -> float:
    """How far the lightness dips on the straight line between two seeds, as a fraction of the
    darker end."""
    ca, cb = seeds[a - 1][0], seeds[b - 1][0]
    n = int(np.linalg.norm(ca - cb)) + 1
    if n < 3:
        return 0.0
    steps = np.linspace(0.0, 1.0, n)
    h, w = lightness.shape
    xs = np.clip(np.round(ca[0] + steps * (cb[0] - ca[0])).astype(int), 0, w - 1)
    ys = np.clip(np.round(ca[1] + steps * (cb[1] - ca[1])).astype(int), 0, h - 1)
    profile = lightness[ys, xs]
    ends = float(min(profile[0], profile[-1]))
    return (ends - float(profile.min())) / max(ends, 1.0)


def _merge_weak_cuts(
    labels: np.ndarray,
    seeds: list[tuple[np.ndarray, float]],
    notch_ratio: float,
    lab: np.ndarray | None,
    min_core: float,
) -> list[set[int]]:
    radii = [r for _, r in seeds]
    # Colour is looked at only once a cut fails the notch test: it costs more than the shape.
    hues = piece_hues = lightness = None
    straddles: np.ndarray | None = None
    n = len(radii)
    parent = list(range(n + 1))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for (a, b), ends in _cut_ends(labels).items():
        need = max(NOTCH_FLOOR_PX, notch_ratio * min(radii[a - 1], radii[b - 1]))
        hull = _pair_hull(labels, a, b)
        depths = [cv2.pointPolygonTest(hull, (float(x), float(y)), True) for x, y in ends]
        if min(depths) >= need:
            continue
        if min(radii[a - 1], radii[b - 1]) < min_core:
            parent[find(a)] = find(b)
            continue
        if lab is not None and hues is None:
            hues = _core_hues(labels > 0, seeds, lab)
            piece_hues = _piece_hues(labels, lab, n)
            lightness = cv2.GaussianBlur(lab[:, :, 0], (3, 3), 0).astype(np.float32)
            straddles = np.linalg.norm(hues - piece_hues, axis=1) >= STRADDLE
        if straddles is not None and (straddles[a - 1] or straddles[b - 1]):
            # A seed whose core is not the colour of its own piece lies where two objects
            # meet (the union is thick at their crotch), not in an object: its core and its
            # line to another core say nothing of where one object ends. Only notches cut it.
            parent[find(a)] = find(b)
            continue
        if (
            hues is not None
            and piece_hues is not None
            and np.linalg.norm(hues[a - 1] - hues[b - 1]) >= HUE_SPLIT
            and np.linalg.norm(piece_hues[a - 1] - piece_hues[b - 1]) >= HUE_SPLIT
        ):
            continue
        if (
            lightness is not None
            and max(depths) >= NOTCH_FLOOR_PX
            and _valley(seeds, a, b, lightness) >= VALLEY_SPLIT
        ):
            continue
        parent[find(a)] = find(b)
    groups: dict[int, set[int]] = {}
    for i in range(1, n + 1):
        groups.setdefault(find(i), set()).add(i)
    return list(groups.values())


def _cut_ends(labels: np.ndarray) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]:
    """The two extreme pixels of each shared border, along the border's main direction."""
    pts: dict[tuple[int, int], list[np.ndarray]] = {}
    h, w = labels.shape
    for dy, dx in ((0, 1), (1, 0)):
        a = labels[: h - dy, : w - dx]
        b = labels[dy:, dx:]
        edge = (a != b) & (a > 0) & (b > 0)
        if not edge.any():
            continue
        ys, xs = np.nonzero(edge)
        lo = np.minimum(a[edge], b[edge])
        hi = np.maximum(a[edge], b[edge])
        for p, q in set(zip(lo.tolist(), hi.tolist(), strict=True)):
            sel = (lo == p) & (hi == q)
            pts.setdefault((p, q), []).append(np.stack([xs[sel], ys[sel]], axis=1))
    ends = {}
    for key, chunks in pts.items():
        xy = np.concatenate(chunks).astype(np.float32)
        centred = xy - xy.mean(axis=0)
        if len(xy) < 2:
            ends[key] = (xy[0], xy[0])
            continue
        _, _, vt = np.linalg.svd(centred, full_matrices=False)
        along = centred @ vt[0]
        ends[key] = (xy[int(along.argmin())], xy[int(along.argmax())])
    return ends


def _split_at_defects(mask: np.ndarray, min_radius_px: float, depth: int = 0) -> list[np.ndarray]:
    """The classic cut between two deep concavities of the outline, for a thin object lying
    along a round one, where the distance transform gives the thin one no core of its own. Kept
    only if both pieces come out clearly more convex than the blob they were cut from."""
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours or depth > 2:
        return [mask]
    contour = max(contours, key=cv2.contourArea)
    if len(contour) < 8:
        return [mask]
    hull_idx = cv2.convexHull(contour, returnPoints=False)
    try:
        defects = cv2.convexityDefects(contour, hull_idx)
    except cv2.error:  # self-intersecting outline: leave it whole
        return [mask]
    if defects is None:
        return [mask]
    area = float(mask.sum())
    deep = [
        contour[f][0]
        for _, _, f, d in defects[:, 0]
        if d / 256.0 >= max(2.0, 0.4 * min_radius_px)  # depths come in 1/256 px
    ]
    best = None
    for i in range(len(deep)):
        for j in range(i + 1, len(deep)):
            a, b = deep[i].astype(float), deep[j].astype(float)
            length = float(np.linalg.norm(a - b))
            if length < 2 or length > 12 * min_radius_px:  # a neck, not a whole side
                continue
            pieces = _cut(mask, a, b)
            if pieces is None:
                continue
            if min(p.sum() for p in pieces) < 0.15 * area:
                continue
            if min(_solidity(p) for p in pieces) < max(0.85, _solidity(mask) + 0.08):
                continue
            if best is None or length < best[0]:
                best = (length, pieces)
    if best is None:
        return [mask]
    out: list[np.ndarray] = []
    for p in best[1]:
        out += _split_at_defects(p, min_radius_px, depth + 1)
    return out


def _cut(mask: np.ndarray, a: np.ndarray, b: np.ndarray) -> list[np.ndarray] | None:
    cut = mask.copy()
    cv2.line(cut, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), 0, 2)
    n, labels = cv2.connectedComponents(cut, connectivity=4)
    if n != 3:
        return None
    return [(labels == k).astype(np.uint8) for k in (1, 2)]


def _solidity(mask: np.ndarray) -> float:
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return 1.0
    hull = cv2.contourArea(cv2.convexHull(max(contours, key=cv2.contourArea)))
    return float(mask.sum()) / hull if hull > 0 else 1.0
