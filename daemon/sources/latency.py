"""How much later than the middle of its exposure a camera stamps a frame, from a light that a
coil switches at known moments (`vegbot latency`; docs/clock.md, "A camera's latency").

A frame stamped s shows the light on when the middle of its exposure, s - L, came after the
on-edge t: s - t > L. Each edge of the light gives, for the frames around it, the stamp's lead
over the edge (d = s - t) and how far the frame saw the light changed (0 not yet, 1 fully), and
L is where that share passes one half. The camera's frame clock and the coil's edges are
unrelated, so edges at random phases put the frames at every d around L, and the crossing is
found far finer than a frame period: the gap between the last frame that had not yet seen an
edge and the first that had is the resolution. An exposure that straddles the edge sees a share
between 0 and 1, proportional to the part of it after the edge, so such frames lie on a ramp
of slope 1 / exposure through (L, 1/2): fitted, they give L to a fraction of a millisecond and
the exposure time with it. A rolling shutter exposes each row at its own moment, so L is that of
the rows the light is on: put it where the belt's objects are, mid-image.

What is measured is everything between the coil's on-edge as the I/O writer aims it and the
frame's stamp, so an output that switches slowly (a relay, ~5-10 ms) adds its delay: drive the
light from a transistor output, as the valves are.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass

from daemon.errors import DataError

# The light must change the ROI's mean this many times its frame-to-frame noise, and by at
# least a few grey levels, for a frame's share to mean anything.
MIN_CONTRAST_SIGMAS = 8.0
MIN_CONTRAST_LEVELS = 4.0
# A frame whose share is against the crossing (changed before it, or not after it) is a frame
# that does not follow the coil; more than this share of them and the light is not the coil's.
MAX_AGAINST = 0.1
RAMP = (0.1, 0.9)  # shares of frames taken to straddle an edge
MIN_RAMP_FRAMES = 4


@dataclass(frozen=True)
class LatencyEstimate:
    latency_ms: float  # stamp minus the exposure's middle
    resolution_ms: float  # gap between the nearest frames either side of the crossing
    exposure_ms: float | None  # from the ramp of straddling frames; None without enough
    edges: int  # edges with frames around them
    frames: int  # frame-edge samples used
    against: int  # frames whose share contradicts the crossing
    contrast: float  # grey levels between light off and on

    def line(self, camera: str) -> str:
        exposure = ("" if self.exposure_ms is None
                    else f", exposure about {self.exposure_ms:.1f} ms")
        return (f"{camera}: stamps are {self.latency_ms:.1f} ms after the exposure's middle "
                f"({self.edges} edges, {self.frames} frames, resolution "
                f"{self.resolution_ms:.1f} ms{exposure}, contrary frames {self.against}); set "
                f"[cameras.{camera}] latency_ms = {self.latency_ms:.1f}")


def estimate_latency(
    edges: list[tuple[float, bool]], frames: list[tuple[float, float]]
) -> LatencyEstimate:
    """edges: (time.monotonic() s, light on after it) of each coil edge, in order; frames: (stamp
    on the same clock, s; the light's mean grey level in the frame). DataError when the frames
    do not show the light following the edges."""
    if len(edges) < 2 or len(frames) < 10:
        raise DataError(f"latency: {len(edges)} edges and {len(frames)} frames are too few")
    levels = sorted(b for _, b in frames)
    lo = levels[len(levels) // 10]
    hi = levels[(9 * len(levels)) // 10]
    noise = _noise(frames, (lo + hi) / 2)
    contrast = hi - lo
    if contrast < max(MIN_CONTRAST_LEVELS, MIN_CONTRAST_SIGMAS * noise):
        raise DataError(
            f"latency: the light changed the region's grey level by {contrast:.1f} "
            f"(noise {noise:.1f}): is the lane's light in the camera's view and inside --roi?")
    samples, seen_edges = _samples(edges, frames, lo, contrast)
    if len(samples) < 10:
        raise DataError(f"latency: only {len(samples)} frames lie near an edge")
    cut, against = _crossing(samples)
    resolution = samples[cut][0] - samples[cut - 1][0]
    if against > MAX_AGAINST * len(samples):
        raise DataError(
            f"latency: {against} of {len(samples)} frames do not follow the coil (a light "
            "that is not this lane's, or one that flickers)")
    latency = (samples[cut - 1][0] + samples[cut][0]) / 2
    reach = _reach(edges)
    if abs(latency) > 0.8 * reach:
        # Frames are judged against their nearest edge, which is only right while the latency
        # is well inside half the gap between edges.
        raise DataError(
            f"latency: {latency * 1000:.0f} ms is near half the gap between the light's edges "
            f"({reach * 1000:.0f} ms): measure again with a longer --on-ms")
    exposure = None
    ramp = [(d, g) for d, g in samples if RAMP[0] < g < RAMP[1]]
    if len(ramp) >= MIN_RAMP_FRAMES:
        fitted = _ramp(ramp)
        # Trust the ramp only where it agrees with the crossing it refines.
        if fitted is not None and abs(fitted[0] - latency) <= max(resolution, fitted[1] / 2):
            latency, exposure = fitted
    return LatencyEstimate(
        latency_ms=latency * 1000, resolution_ms=resolution * 1000,
        exposure_ms=None if exposure is None else exposure * 1000, edges=seen_edges,
        frames=len(samples), against=against, contrast=contrast)


def _noise(frames: list[tuple[float, float]], middle: float) -> float:
    """Frame-to-frame spread of the level within runs of frames on one side of the middle
    (a robust sigma of successive differences), so the edges themselves do not count."""
    diffs = [abs(b2 - b1) for (_, b1), (_, b2) in zip(frames, frames[1:], strict=False)
             if (b1 > middle) == (b2 > middle)]
    if not diffs:
        return 0.0
    return statistics.median(diffs) * 1.4826 / 2**0.5


def _reach(edges: list[tuple[float, bool]]) -> float:
    """Half the shortest gap between edges: how far from an edge a frame is still its."""
    return min(b[0] - a[0] for a, b in zip(edges, edges[1:], strict=False)) / 2


def _samples(edges: list[tuple[float, bool]], frames: list[tuple[float, float]], lo: float,
             contrast: float) -> tuple[list[tuple[float, float]], int]:
    """(d, share changed) of each frame within half the shortest gap between edges of an
    edge, sorted by d; and how many edges had such frames."""
    out: list[tuple[float, float]] = []
    reach = _reach(edges)
    seen = 0
    for t, on in edges:
        n = len(out)
        for s, b in frames:
            d = s - t
            if -reach < d < reach:
                share = (b - lo) / contrast
                out.append((d, share if on else 1.0 - share))
        seen += len(out) > n
    out.sort()
    return out, seen


def _crossing(samples: list[tuple[float, float]]) -> tuple[int, int]:
    """The index k that best splits the samples into unchanged (share < 1/2) before it and
    changed after it, and how many samples are on the wrong side of it; among equally good
    splits, the middle one."""
    changed = [g >= 0.5 for _, g in samples]
    n = len(samples)
    # wrong(k) = changed before k + unchanged from k on.
    wrong = sum(1 for c in changed if not c)
    best, best_ks = wrong, [0]
    for k in range(1, n + 1):
        wrong += 1 if changed[k - 1] else -1
        if wrong < best:
            best, best_ks = wrong, [k]
        elif wrong == best:
            best_ks.append(k)
    k = best_ks[len(best_ks) // 2]
    return min(max(k, 1), n - 1), best


def _ramp(ramp: list[tuple[float, float]]) -> tuple[float, float] | None:
    """Least squares d = L + E (share - 1/2): (L, E), or None if the fit is no ramp."""
    gs = [g - 0.5 for _, g in ramp]
    ds = [d for d, _ in ramp]
    mg, md = statistics.fmean(gs), statistics.fmean(ds)
    sgg = sum((g - mg) ** 2 for g in gs)
    if sgg <= 0:
        return None
    slope = sum((g - mg) * (d - md) for g, d in zip(gs, ds, strict=True)) / sgg
    if slope <= 0:
        return None
    return md - slope * mg, slope
