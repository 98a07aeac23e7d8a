"""Change-detection module (CDM): MOG2 foreground → blobs → minimum rotated boxes.

MOG2 runs on a downscaled copy (it is the costliest step); boxes are returned in full-resolution
pixels so that crops can be cut from the full frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from daemon.config import DetectConfig, Point
from daemon.vision.belt_model import BeltModel
from daemon.vision.exposure import ExposureGain
from daemon.vision.fastmedian import median
from daemon.vision.shading import fit_shading
from daemon.vision.shadow import RING_CM, ShadowSide, ring_lean
from daemon.vision.split import split_blob

# An object stands out of the belt by this much, in the median over its blob: in BGR distance
# (a camera's noise and compression stay well below it), and in units of the belt's own spread
# at those pixels (seams, stains and grain travelling with the belt are that spread).
MIN_CONTRAST = 18.0
MIN_CONTRAST_SPREADS = 3.0
# MOG2's learning rate is never above OpenCV's own for a first frame (1 / 2): at 1 OpenCV throws
# its model away and starts afresh.
MAX_MOG_RATE = 0.5
# A blob is a piece of a band across the belt (a splice, a seam, a painted stripe) when the rest
# of the belt across from it, outside any foreground, carries at least this share of the blob's
# own difference from the belt (both taken relative to the belt just before and after it along
# the travel, which cancels broad mottling). An object shares its line only with belt.
BAND_SHARE = 0.5
# The rest of the line must be this share of the belt's width at least, or it says nothing.
BAND_MIN_REST = 0.25
# A blob this many times min_shading or more is shaded beyond doubt: a body, whose shadow side
# teaches the camera's ShadowSide (daemon/vision/shadow.py).
SHADED_BODY = 2.0
# A region MOG2 calls foreground or shadow is a faint body when at least this share of it is
# certain foreground, scattered (no blob's worth of it survives cleaning): a cast shadow lies
# beside a solid body, and a stain of the belt's hue is read as shadow nearly throughout.
FAINT_CERTAIN_SHARE = 0.15


@dataclass(frozen=True)
class Blob:
    # The object's position: the centre of its circumscribing circle, the paper's reference for
    # both the label tolerance d and detection scoring. For a banana or a pear it is not the box
    # centre (several pixels off), which would flip in/out-of-view calls at the image edge.
    cx: float
    cy: float
    w: float  # minimum rotated box, full-resolution pixels
    h: float
    angle: float
    area: float  # full-resolution pixels
    clipped: bool  # touches the region-of-interest border, so part of the object may be outside
    box_cx: float = math.nan  # the box's own centre, where a crop is cut
    box_cy: float = math.nan
    # Mean BGR relative to the belt (belt median brightness = 128): lets the observer tell
    # which of two touching neighbours it sees behind the worker, whatever each camera's
    # exposure.
    colour: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Touches the border at an end along the belt (None: not told apart, as `clipped`). A blob
    # clipped only across the belt (a seam or a painted line from edge to edge) has its own
    # along-belt centre; one clipped at an end has not.
    clipped_along: bool | None = None

    @property
    def ends_clipped(self) -> bool:
        """Whether the along-belt position of the centre may be off: part of it is cut off
        upstream or downstream."""
        return self.clipped if self.clipped_along is None else self.clipped_along

    @property
    def radius(self) -> float:
        """Radius of the circumscribing circle of the box (the paper's tolerance d)."""
        return 0.5 * math.hypot(self.w, self.h)

    @property
    def box_centre(self) -> tuple[float, float]:
        if math.isnan(self.box_cx):
            return self.cx, self.cy
        return self.box_cx, self.box_cy


@dataclass
class DetectStats:
    frames: int = 0
    blobs: int = 0
    faint: int = 0  # blobs dropped as no more than the belt's own marks (stains, seams, grain)
    thin: int = 0  # blobs dropped as thinner than any produce (painted lines, seam edges)
    bands: int = 0  # blobs dropped as pieces of a band across the belt (splices, stripes)
    flat: int = 0  # blobs dropped as lit exactly as the belt is (paint, seams), no 3D body
    flat_kept: int = 0  # blobs lit flat but kept: the belt beside them is darker on the shadow side
    splits: int = 0  # extra objects found by splitting touching blobs


class Detector:
    def __init__(
        self,
        cfg: DetectConfig,
        size: tuple[int, int],
        roi: tuple[Point, ...] | None,
        px_per_cm: float,
        direction: str = "+x",
    ) -> None:
        self.cfg = cfg
        # The belt model's grid axis along which a line across the belt runs: a belt that travels
        # along x is crossed by the grid's columns (axis 0), one along y by its rows (axis 1).
        self._across = 0 if direction.endswith("x") else 1
        self.width, self.height = size
        self.scale = cfg.scale
        self.small_size = (
            max(8, round(self.width * self.scale)),
            max(8, round(self.height * self.scale)),
        )
        self._sx = self.small_size[0] / self.width
        self._sy = self.small_size[1] / self.height
        self.mog = cv2.createBackgroundSubtractorMOG2(
            history=cfg.history, varThreshold=cfg.var_threshold, detectShadows=True
        )
        # Belt travel of one frame of history; 0: every frame counts as one (OpenCV's schedule).
        self._reference_cm = cfg.history_cm / cfg.history
        self._seen = 0.0  # belt seen so far, in those frames
        self.roi_mask = self._roi_mask(roi)
        # A blob reaching outside this eroded mask touches the ROI border: it may be clipped.
        self.inner_mask = _erode(self.roi_mask, (3, 3))
        # Eroded along the belt only: a blob reaching outside it touches the border at an end.
        self._inner_along = _erode(self.roi_mask, (3, 1) if direction.endswith("x") else (1, 3))
        self._sample = self.roi_mask[::4, ::4] > 0
        self.min_area_small = cfg.min_area_cm2 * (px_per_cm**2) * self._sx * self._sy
        self.min_radius_small = 0.7 * px_per_cm * self._sx  # no produce is thinner than 1.4 cm
        self._open = _kernel(cfg.open_px * self._sx)
        self._close = _kernel(cfg.close_px * self._sx)
        self._work = self._work_window()
        rows, cols = self._work
        self._label_type = label_type(rows.stop - rows.start, cols.stop - cols.start)
        self._exposure = ExposureGain()
        self.belt = BeltModel(((self.small_size[1] + 1) // 2, (self.small_size[0] + 1) // 2))
        self._colour_scale = 1.0
        self._dist: np.ndarray = np.zeros((self.small_size[1], self.small_size[0]), np.float32)
        # For the band test, every frame: the foreground mask on the grid (None until the belt
        # model is ready), and the grid frame minus the belt mean (BGR float32). Made from them
        # only when a blob gets that far (`_grid_fg`, `_line_sums`): foreground or outside the
        # ROI, on the grid, and the line sums.
        self._grid_mask: np.ndarray | None = None
        self._diff: np.ndarray = np.zeros((*self.belt.shape, 3), np.float32)
        self._grid_fg: np.ndarray | None = None
        self._line_sums: tuple[np.ndarray, np.ndarray] | None = None
        self._grid_roi = self.belt.coarse(self.roi_mask) > 0
        self._belt_width = int(self._grid_roi.sum(axis=self._across).max())  # grid pixels
        self._spread: np.ndarray = self._dist
        self.shadow_side = ShadowSide()
        self._free: np.ndarray | None = None  # this frame's belt pixels, for the shadow ring
        self._ring_px = RING_CM * px_per_cm * self._sx
        self.stats = DetectStats()
        self.grey: np.ndarray | None = None  # the last frame, downscaled, grey, gain applied

    def _roi_mask(self, roi: tuple[Point, ...] | None) -> np.ndarray:
        w, h = self.small_size
        if roi is None:
            return np.full((h, w), 255, np.uint8)
        mask = np.zeros((h, w), np.uint8)
        pts = np.array([[x * self._sx, y * self._sy] for x, y in roi], np.float32)
        cv2.fillPoly(mask, [np.round(pts).astype(np.int32)], 255)
        return mask

    def _work_window(self) -> tuple[slice, slice]:
        """The rows and columns of the detector's image that MOG2, the mask's cleaning and the
        blob search need: the region of interest's bounding box, grown by as far as cleaning can
        carry a blob outside the region (an opening's dilation, then a closing's dilation and
        the reach of its erosion), so that every pixel of the window comes out as on the whole
        image and every pixel outside it is empty. Each MOG2 pixel is its own model, so nothing
        else changes; off a belt band of 3/4 of the frame, a quarter of the costliest step is
        saved."""
        ys, xs = np.nonzero(self.roi_mask)
        if len(ys) == 0:
            return slice(0, self.small_size[1]), slice(0, self.small_size[0])
        reach = 1 + sum(k.shape[0] // 2 * n for k, n in ((self._open, 1), (self._close, 2))
                        if k is not None)
        w, h = self.small_size
        return (slice(max(0, int(ys.min()) - reach), min(h, int(ys.max()) + 1 + reach)),
                slice(max(0, int(xs.min()) - reach), min(w, int(xs.max()) + 1 + reach)))

    def detect(self, image: np.ndarray, learn: bool = True,
               travel_cm: float | None = None) -> list[Blob]:
        """Blobs in one frame. With learn=False (the belt is stopped) the background model is
        left as it is. travel_cm: how far the belt moves in a frame interval; MOG2 forgets in
        belt travel (history_cm), and where it is not given each frame counts as history_cm /
        history of it (OpenCV's own schedule). Frames that are no picture never
        get here: the sources reject them (daemon.sources.integrity), and a busy frame is never
        refused."""
        self.stats.frames += 1
        rate = self._mog_rate(learn, travel_cm)
        if image.shape[1] != self.width or image.shape[0] != self.height:
            image = cv2.resize(image, (self.width, self.height), interpolation=cv2.INTER_AREA)
        small = cv2.resize(image, self.small_size, interpolation=cv2.INTER_AREA)
        grey = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY)
        sample = grey[::4, ::4][self._sample]
        belt_median = max(1.0, median(sample))
        self._colour_scale = 128.0 / belt_median
        if self.cfg.normalize_brightness:
            gain = self._exposure.gain(sample)
            self._colour_scale /= gain
            if abs(gain - 1.0) > 0.01:
                small = cv2.convertScaleAbs(small, alpha=gain)
                grey = cv2.convertScaleAbs(grey, alpha=gain)
        self.grey = grey  # the belt's texture flow reads it (daemon/vision/belt_flow.py)
        rows, cols = self._work
        fg = self.mog.apply(small[rows, cols], learningRate=rate)
        # Certain foreground only: MOG2 marks shadows 127, the paper keeps mask == max.
        _, window = cv2.threshold(fg, 254, 255, cv2.THRESH_BINARY)
        window = self._clean(cv2.bitwise_and(window, self.roi_mask[rows, cols]))
        if self.cfg.faint_bodies:
            window = cv2.bitwise_or(window, self._faint_bodies(
                fg, window, self.roi_mask[rows, cols]))
        if window.shape == self.roi_mask.shape:
            mask = window  # no roi, or one that fills the image: the window is the image
        else:
            mask = np.zeros_like(self.roi_mask)
            mask[rows, cols] = window
        coarse = self.belt.coarse(small)
        diff = self.belt.difference(coarse)
        dist = self.belt.distance(diff)
        ready = self.belt.frames > 1
        if ready:
            self._dist = dist
            self._spread = self.belt.spread()
        grid_mask = self.belt.coarse(mask)
        self._grid_mask = grid_mask if ready else None
        self._diff = diff
        self._grid_fg = self._line_sums = None
        self._free = None
        blobs = self._blobs(mask, window, small, ready)
        self.stats.blobs += len(blobs)
        if rate != 0:  # 0: frozen (the belt stands, or did not move this frame)
            # Frame by frame, not in travel: the belt model learns only where MOG2 sees no
            # object, and what it must forget quickly is where MOG2 erred (an object taken in at
            # the start). Forgetting in travel kept that for 12 s on a belt at 7 cm/s and 90 fps,
            # and an entering potato, 111 from the belt, was dropped as faint against a spread of
            # 42 (slow-large-90fps: centre in view 100 -> 97.02 %).
            self.belt.learn(coarse, dist, grid_mask)
        return blobs

    def _mog_rate(self, learn: bool, travel_cm: float | None) -> float:
        """MOG2's learning rate this frame: 0 frozen, -1 OpenCV's own 1 / min(2 n, history)
        frame by frame (no travel given, or history_cm = 0), and otherwise the same with n
        counted in frames of history_cm / history cm of belt. A slow belt at a high frame rate
        shows each pixel the same surface for hundreds of frames; a per-frame rate takes a large
        uniform object into the background before it has crossed the view (a 25 x 14 cm white
        part at 7 cm/s and 90 fps: never once whole)."""
        if not learn:
            return 0.0
        if travel_cm is None or self._reference_cm == 0:
            return -1.0
        share = max(0.0, travel_cm) / self._reference_cm  # this frame's belt, in those frames
        self._seen += share
        if share == 0:
            return 0.0
        # At most OpenCV's own first-frame rate: at 1 OpenCV starts its model afresh.
        return min(MAX_MOG_RATE, share / min(2.0 * self._seen, float(self.cfg.history)))

    def _clean(self, mask: np.ndarray) -> np.ndarray:
        if self._open is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open)
        if self._close is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._close)
        return mask

    def _faint_bodies(self, fg: np.ndarray, mask: np.ndarray, roi: np.ndarray) -> np.ndarray:
        """Regions of MOG2 foreground or shadow (fg >= 127), cleaned and filled, that hold
        scattered certain foreground (FAINT_CERTAIN_SHARE) but less than a blob's worth of it
        in the cleaned mask: where MOG2 is torn between the two over a whole body. roi: the
        region of interest over the same pixels as fg."""
        region = self._clean(cv2.bitwise_and(cv2.inRange(fg, 100, 255), roi))
        bodies = np.zeros_like(mask)
        if not region.any():
            return bodies
        certain = cv2.bitwise_and(cv2.inRange(fg, 250, 255), roi)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(region, connectivity=8)
        for i in range(1, n):
            x, y, w, h, area = (int(v) for v in stats[i])
            if area < self.min_area_small:
                continue
            piece = (labels[y : y + h, x : x + w] == i).astype(np.uint8)
            if int((piece & (mask[y : y + h, x : x + w] > 0)).sum()) >= self.min_area_small:
                continue  # a solid body is there already; its shadow is no body
            if (piece & (certain[y : y + h, x : x + w] > 0)).sum() < FAINT_CERTAIN_SHARE * area:
                continue
            contours, _ = cv2.findContours(piece, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(bodies[y : y + h, x : x + w], contours, -1, 255, -1)
        return bodies

    @staticmethod
    def _grid_cells(part: np.ndarray, x: int, y: int) -> tuple[np.ndarray, np.ndarray]:
        """The belt model's grid cell (row, column) under each of a blob's pixels, one entry a
        pixel: the grid is every other pixel of the detector's image."""
        ys, xs = np.nonzero(part)
        return (ys + y) // 2, (xs + x) // 2

    def _stands_out(self, part: np.ndarray, x: int, y: int,
                    cells: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
        """Whether a blob is more than a mark of the belt: see MIN_CONTRAST. cells: its
        `_grid_cells`, where already at hand."""
        gy, gx = self._grid_cells(part, x, y) if cells is None else cells
        d = median(self._dist[gy, gx])
        spread = median(self._spread[gy, gx])
        return d >= max(MIN_CONTRAST, MIN_CONTRAST_SPREADS * spread)

    def _in_band(self, part: np.ndarray, x: int, y: int,
                 cells: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
        """Whether a blob is a piece of a band across the belt: see BAND_SHARE. MOG2 sees a
        splice or a stripe in pieces; each piece alone looks like a flat object, but no object
        lies on the belt all the way across with the same colour."""
        return self._band_share(part, x, y, cells) >= BAND_SHARE

    def _band_share(self, part: np.ndarray, x: int, y: int,
                    cells: tuple[np.ndarray, np.ndarray] | None = None) -> float:
        """The share of a blob's difference from the belt that the rest of its lines across the
        belt carry too (0 where that cannot be told)."""
        if self._grid_mask is None:
            return 0.0
        if self._grid_fg is None:
            self._grid_fg = (self._grid_mask > 0) | ~self._grid_roi
        if self._line_sums is None:
            # Per line across the belt, running totals (from the first line) of the difference
            # and the count of free belt pixels: any run of lines is then two subtractions.
            free = ~self._grid_fg
            # The difference where the belt is free, zero elsewhere, summed line by line: the
            # same sums as numpy's masked product and sum, at a fifth of the cost.
            on_free = np.zeros_like(self._diff)
            cv2.copyTo(self._diff, free.view(np.uint8), on_free)
            h, w = free.shape
            if self._across == 0:
                sums = cv2.reduce(on_free.reshape(h, w * 3), 0, cv2.REDUCE_SUM,
                                  dtype=cv2.CV_32F).reshape(w, 3)
            else:
                sums = cv2.reduce(on_free, 1, cv2.REDUCE_SUM, dtype=cv2.CV_32F).reshape(h, 3)
            counts = free.sum(axis=self._across).astype(np.float64)
            zero = np.zeros((1, 3))
            self._line_sums = (
                np.concatenate([zero, np.cumsum(sums, axis=0)]),
                np.concatenate([[0.0], np.cumsum(counts)]),
            )
        cum_sum, cum_n = self._line_sums
        gy, gx = self._grid_cells(part, x, y) if cells is None else cells
        along = gx if self._across == 0 else gy  # grid lines (columns or rows) the blob spans
        lo, hi = int(along.min()), int(along.max()) + 1
        n_lines = len(cum_n) - 1
        span = hi - lo
        # The reference: one blob length of lines each side, a blob length away.
        runs = [
            (max(0, lo - 2 * span), max(0, lo - span)),
            (min(n_lines, hi + span), min(n_lines, hi + 2 * span)),
        ]
        ref_n = sum(cum_n[b] - cum_n[a] for a, b in runs)
        if ref_n == 0:
            return 0.0
        ref = sum(cum_sum[b] - cum_sum[a] for a, b in runs) / ref_n
        rest_n = cum_n[hi] - cum_n[lo]
        if rest_n < BAND_MIN_REST * self._belt_width * span:
            return 0.0
        rest = (cum_sum[hi] - cum_sum[lo]) / rest_n - ref
        own = self._diff[gy, gx].mean(axis=0) - ref
        power = float(own @ own)
        return float(rest @ own) / power if power > 0 else 0.0

    def _flat(self, piece: np.ndarray, x: int, y: int, small: np.ndarray,
              mask: np.ndarray) -> bool:
        """Whether a blob is paint (min_shading on): it shows no sign of a body standing on the
        belt. A body turns from the light towards its rim; paint is lit flat (its shading's
        spread below min_shading). Produce lit
        from straight above or all round can be as flat as paint, but it still takes light from
        the belt beside it: so a blob with a shadow on the side where this camera's bodies cast
        theirs is a body. A blob shaded beyond doubt teaches that side; while it is not known, a
        flat blob is kept (losing produce silently is worse than keeping a mark). Not judged at
        the view's border (an object coming into view shows too little)."""
        if self._at_border(piece, x, y):
            return False
        shading = None if self.belt.mean is None else fit_shading(piece, x, y, small,
                                                                       self.belt.mean)
        if shading is None:
            return False
        # Curvature (paint darker than the belt never darker towards its rim) was measured and
        # is not used: thin dark cylinders (cucumbers) measure as unbent (docs/detection.md).
        flat = shading.spread < self.cfg.min_shading
        body = shading.spread >= SHADED_BODY * self.cfg.min_shading
        if not (flat or body):
            return False  # shaded, but not beyond doubt: no lesson, no verdict
        assert self.belt.mean is not None  # fit_shading gave a verdict, so the belt is known
        if self._free is None:  # once per frame, when a blob first gets this far
            self._free = cv2.bitwise_and(cv2.bitwise_not(mask), self.roi_mask)
        lean = ring_lean(piece, x, y, small, self._free, self.belt.mean, self._ring_px)
        if lean is None:
            return False
        if body:
            self.shadow_side.learn(lean)
            return False
        if self.shadow_side.shadowed(lean) is False:
            return True
        self.stats.flat_kept += 1
        return False

    def _thin(self, piece: np.ndarray) -> bool:
        """Whether no disc of the thinnest produce's radius fits in the blob: a painted line, a
        seam's edge or a streak travels with the belt, but no fruit or vegetable is that thin."""
        # Padded so that the piece's own border counts as its outline.
        padded = cv2.copyMakeBorder(piece, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
        inscribed = float(cv2.distanceTransform(padded, cv2.DIST_L2, 3).max())
        return inscribed < self.min_radius_small

    def _at_border(self, piece: np.ndarray, x: int, y: int) -> bool:
        # An object coming into view is a sliver at first: thinness says nothing there.
        h, w = piece.shape
        return bool(np.any(piece & (self.inner_mask[y : y + h, x : x + w] == 0)))

    def _blobs(self, mask: np.ndarray, window: np.ndarray, small: np.ndarray,
               ready: bool) -> list[Blob]:
        """mask: the cleaned foreground; window: the same over the work window (nothing lies
        outside it), where the blobs are looked for."""
        n, labels, stats, _ = cv2.connectedComponentsWithStats(window, connectivity=8,
                                                               ltype=self._label_type)
        y0, x0 = self._work[0].start, self._work[1].start
        blobs: list[Blob] = []
        for i in range(1, n):
            wx, wy, w, h, area = (int(v) for v in stats[i])
            if area < self.min_area_small:
                continue
            piece = (labels[wy : wy + h, wx : wx + w] == i).astype(np.uint8)
            x, y = wx + x0, wy + y0
            if self.cfg.drop_thin and self._thin(piece) and not self._at_border(piece, x, y):
                self.stats.thin += 1
                continue
            cells = self._grid_cells(piece, x, y) if ready else None
            if ready and not self._stands_out(piece, x, y, cells):
                self.stats.faint += 1
                continue
            if ready and self._in_band(piece, x, y, cells):
                self.stats.bands += 1
                continue
            if ready and self.cfg.min_shading > 0 and self._flat(piece, x, y, small, mask):
                self.stats.flat += 1
                continue
            for part in self._maybe_split(piece, small[y : y + h, x : x + w]):
                blob = self._blob(part, x, y, small[y : y + h, x : x + w])
                if blob is not None:
                    blobs.append(blob)
        return blobs

    def _maybe_split(self, piece: np.ndarray, colour: np.ndarray) -> list[np.ndarray]:
        if not self.cfg.split_touching:
            return [piece]
        contours, _ = cv2.findContours(piece, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        hull_area = cv2.contourArea(cv2.convexHull(max(contours, key=cv2.contourArea)))
        if hull_area <= 0 or piece.sum() / hull_area >= self.cfg.split_min_solidity:
            return [piece]
        lab = cv2.cvtColor(colour, cv2.COLOR_BGR2LAB)
        parts = split_blob(piece, self.min_radius_small, lab)
        parts = [p for p in parts if p.sum() >= self.min_area_small]
        if len(parts) < 2:
            return [piece]
        self.stats.splits += len(parts) - 1
        return parts

    def _blob(self, part: np.ndarray, x: int, y: int, colour: np.ndarray) -> Blob | None:
        contours, _ = cv2.findContours(part, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if not contours:
            return None
        pts = np.concatenate(contours).reshape(-1, 2).astype(np.float32)
        # Pixel-index coordinates (pixel i is centred on i) at both scales: small pixel i covers
        # full pixels [i/s, (i+1)/s), whose centre is (i + 0.5)/s - 0.5.
        pts[:, 0] = (pts[:, 0] + x + 0.5) / self._sx - 0.5
        pts[:, 1] = (pts[:, 1] + y + 0.5) / self._sy - 0.5
        (bx, by), (w, h), angle = cv2.minAreaRect(pts)
        (cx, cy), _ = cv2.minEnclosingCircle(pts)
        ph, pw = part.shape
        inner = self.inner_mask[y : y + ph, x : x + pw]
        clipped = bool(np.any(part & (inner == 0)))
        along = self._inner_along[y : y + ph, x : x + pw]
        clipped_along = clipped and bool(np.any(part & (along == 0)))
        area = float(part.sum()) / (self._sx * self._sy)
        # The contour runs through pixel centres; a box grown by one small pixel matches the blob.
        pad = 1.0 / self._sx
        b, g, r = (c * self._colour_scale for c in cv2.mean(colour, mask=part)[:3])
        return Blob(cx, cy, w + pad, h + pad, angle, area, clipped, bx, by, (b, g, r),
                    clipped_along)


def label_type(h: int, w: int) -> int:
    """The label type for the blobs of an h x w mask: 16 bits where they cannot overflow,
    which OpenCV labels twice as fast as 32 bits, with the same labels. Two 8-connected blobs
    never share a 2 x 2 block of pixels, so a mask holds at most ceil(h/2) * ceil(w/2) of them,
    and OpenCV refuses a 16-bit labelling that reaches 65 535 labels with the background."""
    most = -(-h // 2) * -(-w // 2)
    return cv2.CV_16U if most < 2**16 - 1 else cv2.CV_32S


def _erode(mask: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    # Outside the image counts as outside the region, so the image border is a border too.
    kernel = np.ones((size[1], size[0]), np.uint8)
    return cv2.erode(mask, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)


def _kernel(size: float) -> np.ndarray | None:
    # Odd sizes only: an even kernel's anchor is off-centre and shifts every blob by half a pixel
    # per operation, which at half resolution biases centres by several full-resolution pixels.
    k = int(round(size)) | 1
    if k < 3:
        return None
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
