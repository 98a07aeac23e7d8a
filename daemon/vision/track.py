"""One track per physical object per camera, associated by predicted belt travel.

A blob clipped by the edge of the view has a wrong centre. Its detection is held back until the
track has seen the whole object once; then it is placed where that full view says the object was,
moved by the belt's travel — outside the image, too, when only part of the object is in view: the
object is there (ground truth lists it while any part is in the image), and it is the same track
as its whole view, so it stays one track per object."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from daemon.config import ObserveConfig, TrackConfig
from daemon.events import DetectionEvent
from daemon.vision.belt import BeltFrame, BeltMotion
from daemon.vision.detect import Blob
from daemon.vision.matching import greedy_pairs


@dataclass
class Observation:
    frame: int
    t: float
    blob: Blob
    crop: np.ndarray | None = None
    # Carried by belt travel, not seen on its own: the object lies inside a blob merged with a
    # neighbour's (touching). Its blob is its last own one, moved; it gives no speed sample.
    coasted: bool = False


@dataclass
class Track:
    id: int
    camera: str
    obs: list[Observation] = field(default_factory=list)
    missed: int = 0
    emitted: int = 0  # obs[:emitted] have been written as detection events
    # Other tracks seen in the same frame as this one with their boxes touching (id -> frames),
    # and those ever seen with a gap between the boxes: pieces of one object never part.
    touched: dict[int, int] = field(default_factory=dict)
    apart: set[int] = field(default_factory=set)
    # The track whose blob, in the frame before, held this one's first centre: it was born by a
    # split of that blob, not as an object of its own coming into view.
    born_in: int | None = None
    # The tracks touching this one in the last frame it was seen in.
    contacts: frozenset[int] = frozenset()
    # obs[clean_from:] were followed frame to frame with nothing that moves a blob's centre
    # off the belt's travel (a cut, a merge, coasting, a contact made or lost): a speed sample
    # may span any stretch of them.
    clean_from: int = 0

    @property
    def last(self) -> Observation:
        return self.obs[-1]

    def full_views(self) -> list[Observation]:
        return [o for o in self.obs if not o.blob.clipped]


@dataclass(frozen=True)
class TrackSummary:
    """What the observer needs of a finished track, in belt centimetres."""

    id: int
    camera: str
    first_frame: int
    last_frame: int
    first_t: float
    last_t: float
    mark_cm: float  # odometer reading when the object was at the view centre
    across_cm: float
    radius_cm: float
    colour: tuple[float, float, float]  # median over full views, BGR
    hits: int
    crops: tuple[np.ndarray, ...]
    # Median over full views of the colour's chromaticity, (b, g, r) / (b + g + r): blind to
    # brightness, so to each camera's exposure and to how bright its belt is.
    chroma: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)
    elongation: float = 1.0  # median long / short side of the box: kept when the object turns
    # An earlier-finished track of this camera that was this same object: the splitter cut the
    # object for some frames, and the pieces became two tracks that overlap in time. One object,
    # one label: the observer joins the two.
    same_as: int | None = None
    # The time of the view nearest the centre, and mark_cm less the odometer's reading then:
    # a later reading at that time (the odometer re-integrated a held run it then confirmed)
    # gives the mark the same correction (the jets' Schedule does). None: the mark stands.
    mark_t: float | None = None
    mark_from_t_cm: float = 0.0
    # The chromaticities of the tracks it touched in at least half its frames. The cut between
    # touching objects gives each blob some of the other's pixels, so the median colour of a
    # track that touched for most of its pass lies between its own and its neighbour's: on the
    # hard-case clip a cucumber touching a tomato read 20 % tomato, 0.11 off its posterior view
    # alone (tolerance 0.1). The observer allows for that mix along these directions.
    neighbours: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class _Footprint:
    """Where a finished track's object lay on the belt, to tell a piece of it later."""

    mark_cm: float
    across_cm: float
    box: tuple[float, float, float]  # w, h, angle of its median-area full view, in pixels
    chroma: tuple[float, float, float]
    born_in: int | None


@dataclass
class TrackUpdate:
    detections: list[DetectionEvent] = field(default_factory=list)
    finished: list[TrackSummary] = field(default_factory=list)
    speed_samples: list[float] = field(default_factory=list)
    # Whether speed_samples are whole views' (not cut blobs' weighed ones, not none at all).
    whole_views: bool = False
    # The association, per blob of this frame (same order): the id of the track it joined or
    # started, or None when that track ended with this frame.
    blob_tracks: list[int | None] = field(default_factory=list)


# Chromaticity distance within which two pieces are one object's colour: the observer's default
# colour tolerance for one object seen by two cameras, far looser than one camera's two pieces.
CHROMA_SAME = ObserveConfig.chroma_tolerance


class Tracker:
    # A clipped object close in time to its whole view is placed by belt travel (precise to a
    # pixel); further off, the speed estimate may be stale (the belt slowing while the object
    # is half out of view), so its own edge still in view places it.
    TRAVEL_HORIZON_S = 0.2
    # Splits and merges judged over time (issue 9, item 5). A track seen whole as one blob for
    # this many frames is one object: pieces of it in a later frame are put back together
    # rather than starting a second track. Two tracks that entered apart and then lie in one
    # blob (touching, not split) both go on by belt travel until they part.
    SPLIT_MEMORY = 10
    # Pieces rejoin, or a blob counts as a merge, when its area is the object's (the tracks')
    # usual area within this factor: segmentation of one object varies by far less.
    AREA_FACTOR = 1.35
    # A speed sample spans at least this many steps of a blob centre's quantum (see __init__)
    # of nominal belt travel. A centre moves in steps of the detector's pixel: on a slow belt
    # at a high frame rate (7 cm/s at 90 fps, 12 px/cm: 0.9 px a frame, a 2 px quantum) a
    # one-frame sample read 0 or 15 cm/s, never 7, and the odometer, which confirms
    # slowdowns, ratcheted to a stop. Over four quanta one quantum at each end is a quarter of
    # the travel or less. Where a frame already carries that much travel (the usual belt: 20
    # px a frame at 50 cm/s, 30 fps, 12 px/cm) a sample spans one frame, as before.
    SAMPLE_QUANTA = 4.0
    # ... but no longer than this: the odometer's speed fit spans 0.3 s, and a longer sample
    # would smear a stop's onset past it.
    MAX_SAMPLE_S = 0.15

    def __init__(
        self,
        camera: str,
        cfg: TrackConfig,
        geom: BeltFrame,
        belt: BeltMotion,
        ids: Iterator[int] | None = None,
        keep_crops: int = 8,
        centre_quantum_px: float = 1.0,
    ) -> None:
        """centre_quantum_px: the step a blob's centre moves in, in image pixels (the
        detector's own pixel: 1 / its scale)."""
        self.keep_crops = keep_crops
        self.camera = camera
        self.cfg = cfg
        self.geom = geom
        self.belt = belt
        nominal_px_s = abs(belt.nominal_cm_s) * geom.px_per_cm
        self.sample_s = (min(self.MAX_SAMPLE_S, self.SAMPLE_QUANTA * centre_quantum_px
                             / nominal_px_s) if nominal_px_s > 0 else 0.0)
        self._ids = ids if ids is not None else itertools.count(1)
        self.active: list[Track] = []
        self.noise_tracks = 0  # tracks that ended before min_hits: flicker, specks
        self.pieces = 0  # tracks found to be a piece of another track's object (same_as)
        # Recently finished tracks, oldest first, for the piece test of those finishing later.
        self._finished: dict[int, _Footprint] = {}
        self.intrusions = 0  # tracks never seen whole: hands and arms reaching over an edge

    def update(
        self, frame: int, t: float, blobs: list[Blob], crops: list[np.ndarray | None] | None = None
    ) -> TrackUpdate:
        out = TrackUpdate()
        crops = crops if crops is not None else [None] * len(blobs)
        pieces = self._rejoin(t, blobs)
        if pieces:
            blobs, crops, source = _joined(blobs, crops, pieces)
        else:
            source = [[j] for j in range(len(blobs))]
        matched = self._associate(t, blobs)
        coasting = self._merged(t, blobs, matched)
        taken = set()
        owner: list[Track | None] = [None] * len(blobs)
        sampled: list[tuple[Track, list[float], list[float]]] = []
        for track, j in matched:
            prev = track.last
            if track.id in coasting:
                obs = self._coasted(track, frame, t)
            else:
                obs = Observation(frame, t, blobs[j], crops[j])
            track.obs.append(obs)
            track.missed = 0
            taken.add(j)
            owner[j] = track
            if not (obs.coasted or prev.coasted):
                whole: list[float] = []
                edge: list[float] = []
                self._speed_sample(track, whole, edge)
                sampled.append((track, whole, edge))
            else:
                track.clean_from = len(track.obs) - 1
        for track in self.active:
            if track.id in coasting and track.last.frame != frame:
                track.obs.append(self._coasted(track, frame, t))
                track.missed = 0
        born = [j for j in range(len(blobs)) if j not in taken]
        parents = [self._born_in(frame, t, blobs[j]) for j in born]
        for j, parent in zip(born, parents, strict=True):
            track = Track(next(self._ids), self.camera, [Observation(frame, t, blobs[j], crops[j])])
            track.born_in = parent
            self.active.append(track)
            owner[j] = track
        before = {track.id: track.contacts for track, _, _ in sampled}
        self._contacts(frame)
        edge_samples: list[float] = []
        for track, whole, edge in sampled:
            if track.contacts != before[track.id]:
                # A contact began or ended since its last frame, or a piece appeared or went
                # inside its touching group: the blobs of the group were cut anew, and its
                # centre moved by the change of cut, not by the belt (the area test above sees
                # that only where one blob alone changed enough). On the hard-case clip a
                # touching pair seen as two tracks and, every other frame, a piece between them
                # gave samples of 38-50 and 80-90 cm/s on a belt at 65: the slow ones, within
                # the tolerance, bent the speed to a stop that was not.
                track.clean_from = len(track.obs) - 1
                continue
            out.speed_samples += whole
            edge_samples += edge
        out.whole_views = bool(out.speed_samples)
        if not out.speed_samples:
            # An object cut by the edge of the view tells the speed by its own edge only: the
            # box of a cut blob turns and grows as more of it shows (on the twin such samples
            # scattered ten times wider than whole views, and ran fast by 7 %). So they count
            # only in a frame with no whole view, where they are all there is (an object
            # parked across the edge still tells of a stop). Even then, one within the
            # tolerance of the prediction is weighed against it (BeltMotion.coarse_sample).
            coarse = [self.belt.coarse_sample(t, s) for s in edge_samples]
            out.speed_samples = [s for s in coarse if s is not None]
        still = []
        for track in self.active:
            if track.obs[-1].frame != frame:
                track.missed += 1
            if track.missed > self.cfg.max_missed or self._left_view(track, t):
                self._finish(track, out)
            else:
                self._emit(track, out.detections, final=False)
                still.append(track)
        self.active = still
        alive = {id(tr) for tr in still}
        ids = [tr.id if tr is not None and id(tr) in alive else None for tr in owner]
        out.blob_tracks = [None] * sum(len(src) for src in source)
        for j, src in enumerate(source):
            for k in src:
                out.blob_tracks[k] = ids[j]
        return out

    # --- splits and merges over time -----------------------------------------------------------

    def _born_in(self, frame: int, t: float, blob: Blob) -> int | None:
        """The track whose box in its last frame before this one, moved by belt travel, holds
        this new blob's centre."""
        for track in self.active:
            before = [o for o in track.obs[-2:] if o.frame != frame and not o.coasted]
            if not before:
                continue
            b = before[-1].blob
            dx, dy = self.geom.shift_px(self.belt.travel(before[-1].t, t))
            box = cv2.boxPoints(((b.box_centre[0] + dx, b.box_centre[1] + dy), (b.w, b.h),
                                 b.angle)).reshape(-1, 1, 2)
            if cv2.pointPolygonTest(box, (blob.cx, blob.cy), False) >= 0:
                return track.id
        return None

    def _contacts(self, frame: int) -> None:
        """Which tracks seen in this frame touch, and which lie apart (boxes grown by 2 px)."""
        seen = [tr for tr in self.active if tr.last.frame == frame and not tr.last.coasted]
        contacts: dict[int, set[int]] = {tr.id: set() for tr in seen}
        for i, a in enumerate(seen):
            ba = a.last.blob
            for b in seen[i + 1:]:
                bb = b.last.blob
                ra = (ba.box_centre, (ba.w + 2, ba.h + 2), ba.angle)
                rb = (bb.box_centre, (bb.w + 2, bb.h + 2), bb.angle)
                far = math.hypot(ba.cx - bb.cx, ba.cy - bb.cy) > ba.radius + bb.radius + 4
                if far or cv2.rotatedRectangleIntersection(ra, rb)[0] == cv2.INTERSECT_NONE:
                    a.apart.add(b.id)
                    b.apart.add(a.id)
                else:
                    a.touched[b.id] = a.touched.get(b.id, 0) + 1
                    b.touched[a.id] = b.touched.get(a.id, 0) + 1
                    contacts[a.id].add(b.id)
                    contacts[b.id].add(a.id)
        for tr in seen:
            tr.contacts = frozenset(contacts[tr.id])

    # Finished tracks kept for the piece test: far more than can touch one object.
    FOOTPRINTS = 256

    def _piece_of(self, summary: TrackSummary, track: Track, box: tuple[float, float, float]
                  ) -> int | None:
        """The finished track whose object this one was a piece of, if any: one of the two was
        born inside the other's blob (a split of it), they touched in every frame they were
        both seen, and the object's centre on the belt lies inside the other's box (two
        touching objects each have their centre outside the other), in the same colour."""
        best: tuple[int, int] | None = None
        for other_id, frames in track.touched.items():
            other = self._finished.get(other_id)
            if other is None or other_id in track.apart:
                continue
            if track.born_in != other_id and other.born_in != track.id:
                continue  # each came into view as a blob of its own
            if math.dist(summary.chroma, other.chroma) > CHROMA_SAME:
                continue
            d = (summary.mark_cm - other.mark_cm, summary.across_cm - other.across_cm)
            inside = self._inside(d, other.box) or self._inside((-d[0], -d[1]), box)
            if inside and (best is None or frames > best[1]):
                best = (other_id, frames)
        return None if best is None else best[0]

    def _inside(self, d_cm: tuple[float, float], box: tuple[float, float, float]) -> bool:
        """Whether a point d_cm (along, across) from a box's centre lies inside that box."""
        ux, uy = self.geom.axis
        ppc = self.geom.px_per_cm
        dx = (d_cm[0] * ux - d_cm[1] * uy) * ppc
        dy = (d_cm[0] * uy + d_cm[1] * ux) * ppc
        w, h, angle = box
        corners = cv2.boxPoints(((0.0, 0.0), (w, h), angle)).reshape(-1, 1, 2)
        return cv2.pointPolygonTest(corners, (float(dx), float(dy)), False) >= 0

    def _established(self, track: Track) -> bool:
        recent = track.obs[-self.SPLIT_MEMORY:]
        return len(recent) == self.SPLIT_MEMORY and not any(o.blob.clipped for o in recent)

    def _usual_area(self, track: Track) -> float:
        own = [o.blob.area for o in track.obs[-2 * self.SPLIT_MEMORY:] if not o.coasted]
        return float(np.median(own)) if own else track.last.blob.area

    def _footprint(self, track: Track, t: float) -> np.ndarray:
        """The track's last box moved by belt travel to t, grown a little (segmentation jitter)."""
        b = track.last.blob
        px, py = self._predict(track, t)
        grow = 1.15
        return cv2.boxPoints(((px + b.box_centre[0] - b.cx, py + b.box_centre[1] - b.cy),
                              (b.w * grow + 4, b.h * grow + 4), b.angle))

    def _nearest_track(self, t: float, blob: Blob) -> Track | None:
        best: tuple[float, Track] | None = None
        for track in self.active:
            px, py = self._predict(track, t)
            d = math.hypot(blob.cx - px, blob.cy - py)
            if best is None or d < best[0]:
                best = (d, track)
        return None if best is None else best[1]

    def _rejoin(self, t: float, blobs: list[Blob]) -> list[list[int]]:
        """Groups of blobs that are pieces of one established track: each piece lies in the
        track's footprint and nearer its prediction than any other track's, none is the whole
        object by itself, and together they are its usual area."""
        groups: list[list[int]] = []
        used: set[int] = set()
        for track in self.active:
            if not self._established(track):
                continue
            box = self._footprint(track, t).reshape(-1, 1, 2)
            inside = [j for j, b in enumerate(blobs) if j not in used
                      and cv2.pointPolygonTest(box, (b.cx, b.cy), False) >= 0
                      and self._nearest_track(t, b) is track]
            if len(inside) < 2:
                continue
            usual = self._usual_area(track)
            total = sum(blobs[j].area for j in inside)
            if (usual / self.AREA_FACTOR <= total <= usual * self.AREA_FACTOR
                    and max(blobs[j].area for j in inside) < usual / self.AREA_FACTOR):
                groups.append(inside)
                used.update(inside)
        return groups

    def _merged(self, t: float, blobs: list[Blob], matched: list[tuple[Track, int]]) -> set[int]:
        """Ids of tracks to carry by belt travel this frame: established tracks left unmatched
        whose prediction lies in a blob matched to another established track, that were seen
        apart from it (not two pieces of one object), where that blob is about their usual
        areas together (touching neighbours seen as one blob)."""
        seen = {track.id for track, _ in matched}
        coasting: set[int] = set()
        for owner, j in matched:
            if not self._established(owner) and not owner.last.coasted:
                continue
            b = blobs[j]
            contour = cv2.boxPoints((b.box_centre, (b.w + 4, b.h + 4), b.angle)).reshape(-1, 1, 2)
            lost = [tr for tr in self.active if tr.id not in seen and tr is not owner
                    and (self._established(tr) or tr.last.coasted)
                    and cv2.pointPolygonTest(contour, self._predict(tr, t), False) >= 0
                    and _were_apart(tr, owner, self.SPLIT_MEMORY * 2)]
            if not lost:
                continue
            together = self._usual_area(owner) + sum(self._usual_area(tr) for tr in lost)
            if together / self.AREA_FACTOR <= b.area <= together * self.AREA_FACTOR:
                coasting.add(owner.id)
                coasting.update(tr.id for tr in lost)
        return coasting

    def _coasted(self, track: Track, frame: int, t: float) -> Observation:
        own = next((o for o in reversed(track.obs) if not o.coasted), track.last)
        dx, dy = self.geom.shift_px(self.belt.travel(own.t, t))
        b = own.blob
        moved = replace(b, cx=b.cx + dx, cy=b.cy + dy, box_cx=b.box_centre[0] + dx,
                        box_cy=b.box_centre[1] + dy)
        return Observation(frame, t, moved, None, coasted=True)

    def flush(self) -> TrackUpdate:
        """End of stream: finish every track."""
        out = TrackUpdate()
        for track in self.active:
            self._finish(track, out)
        self.active = []
        return out

    def _predict(self, track: Track, t: float) -> tuple[float, float]:
        last = track.last
        dx, dy = self.geom.shift_px(self.belt.travel(last.t, t))
        return last.blob.cx + dx, last.blob.cy + dy

    def _associate(self, t: float, blobs: list[Blob]) -> list[tuple[Track, int]]:
        candidates = []
        for track in self.active:
            px, py = self._predict(track, t)
            shift = math.hypot(px - track.last.blob.cx, py - track.last.blob.cy)
            for j, b in enumerate(blobs):
                d = math.hypot(b.cx - px, b.cy - py)
                gate = self.cfg.gate_factor * max(b.radius, track.last.blob.radius) + 0.3 * shift
                if d <= gate:
                    candidates.append((d, track.id, j))
        by_id = {track.id: track for track in self.active}
        return [(by_id[tid], j) for tid, j in greedy_pairs(candidates)]

    def _speed_sample(self, track: Track, samples: list[float],
                      edge_samples: list[float]) -> None:
        """The belt velocity a track saw, over its last frame or, where a frame moves a blob
        by too few of its centre's steps, over the last `sample_s` it was followed cleanly."""
        prev, obs = track.obs[-2], track.obs[-1]
        if obs.t <= prev.t or not self._clean_step(prev.blob, obs.blob):
            track.clean_from = len(track.obs) - 1
            return
        start = self._sample_start(track)
        if start is None:
            return  # followed cleanly for less than sample_s
        a, b, dt = start.blob, obs.blob, obs.t - start.t
        if b.ends_clipped:
            # Half out of view, the centre moves by half the travel; the edge still in view
            # moves with the belt. So an object parked across the edge still tells of a stop.
            entering = self._entering(b)
            moved = self._true_edge(b, entering) - self._true_edge(a, entering)
            edge_samples.append(moved / dt)
            return
        moved = self.geom.along_cm(b.cx, b.cy) - self.geom.along_cm(a.cx, a.cy)
        samples.append(moved / dt)

    def _clean_step(self, a: Blob, b: Blob) -> bool:
        """Whether a blob's centre moved from a to b (consecutive views) by the belt alone."""
        # Only a cut at an end along the belt moves the centre off the object's travel: a seam
        # clipped by both belt edges is followed by its centre, not by one of its edges (twice
        # the jitter, ±20 % of the speed at 8 px/cm, which ratcheted the odometer by 2.5 cm in
        # six frames when such a seam was alone in view).
        if a.ends_clipped != b.ends_clipped:
            return False  # the centre jumps as the object comes wholly into view
        if a.ends_clipped:
            return self._entering(a) == self._entering(b)
        # Merged with a neighbour, or cut by the splitter, since the last frame: the centre
        # moved by the change of blob, not by the belt (two touching objects merging and
        # parting as they left the view made a stop of a running belt).
        return a.area / self.AREA_FACTOR <= b.area <= a.area * self.AREA_FACTOR

    def _sample_start(self, track: Track) -> Observation | None:
        """The latest clean view at least sample_s before the track's last one, give or take
        half a frame: so sample_s rounds to whole frames, and where it is under one frame a
        sample spans one frame whatever the capture stamps' jitter."""
        obs = track.obs
        latest = obs[-1].t - self.sample_s + 0.5 * (obs[-1].t - obs[-2].t)
        for i in range(len(track.obs) - 2, track.clean_from - 1, -1):
            if track.obs[i].t <= latest:
                return track.obs[i]
        return None

    def _entering(self, blob: Blob) -> bool:
        return self.geom.along_cm(blob.cx, blob.cy) < 0

    def _extent(self, blob: Blob) -> tuple[float, float]:
        """Along-belt extent of the blob's box, in cm from the view centre."""
        pts = cv2.boxPoints((blob.box_centre, (blob.w, blob.h), blob.angle))
        along = [self.geom.along_cm(float(x), float(y)) for x, y in pts]
        return min(along), max(along)

    def _true_edge(self, blob: Blob, entering: bool) -> float:
        """The box edge that is the object's own, not the edge of the view."""
        lo, hi = self._extent(blob)
        return hi if entering else lo

    def _left_view(self, track: Track, t: float) -> bool:
        px, py = self._predict(track, t)
        along = self.geom.along_cm(px, py)
        return along - track.last.blob.radius / self.geom.px_per_cm > self.geom.half_view_cm()

    def _emit(self, track: Track, events: list[DetectionEvent], final: bool) -> None:
        pending = track.obs[track.emitted :]
        if len(track.obs) < self.cfg.min_hits or not pending:
            return
        if not final and all(o.blob.clipped for o in track.obs):
            return  # wait: a full view may still come and place the clipped ones
        # Only a clipped view is placed by the full ones: every track, every frame, listed
        # them all for nothing otherwise.
        full = track.full_views() if any(o.blob.clipped for o in pending) else []
        for obs in pending:
            events.append(self._detection(track, obs, full))
        track.emitted = len(track.obs)

    def _detection(
        self, track: Track, obs: Observation, full: list[Observation]
    ) -> DetectionEvent:
        b = obs.blob
        cx, cy, w, h, angle = b.cx, b.cy, b.w, b.h, b.angle
        if b.clipped and full:
            ref = min(full, key=lambda o: abs(o.t - obs.t))
            if abs(obs.t - ref.t) <= self.TRAVEL_HORIZON_S:
                dx, dy = self.geom.shift_px(self.belt.travel(ref.t, obs.t))
                cx, cy = ref.blob.cx + dx, ref.blob.cy + dy
            else:
                cx, cy = self._placed(b, ref.blob)
            w, h, angle = ref.blob.w, ref.blob.h, ref.blob.angle
        return {
            "type": "detection",
            "camera": self.camera,
            "frame": obs.frame,
            "t": round(obs.t, 4),
            "cx": round(cx, 1),
            "cy": round(cy, 1),
            "w": round(w, 1),
            "h": round(h, 1),
            "angle": round(angle, 1),
            "track": track.id,
        }

    def _placed(self, clipped: Blob, whole: Blob) -> tuple[float, float]:
        """Where a clipped object's centre is: its own edge still in view, plus the distance from
        that edge to the centre as its whole view showed. Needs no speed estimate, so it stays
        right while the belt slows to a stop with the object half out of view."""
        entering = self._entering(clipped)
        edge = self._true_edge(clipped, entering)
        offset = self.geom.along_cm(whole.cx, whole.cy) - self._true_edge(whole, entering)
        shift = (edge + offset - self.geom.along_cm(whole.cx, whole.cy)) * self.geom.px_per_cm
        ux, uy = self.geom.axis
        return whole.cx + shift * ux, whole.cy + shift * uy

    def _finish(self, track: Track, out: TrackUpdate) -> None:
        if len(track.obs) < self.cfg.min_hits:
            self.noise_tracks += 1
            return
        if _is_intrusion(track):
            self.intrusions += 1
            return
        self._emit(track, out.detections, final=True)
        summary = self._summary(track)
        views = track.full_views() or track.obs
        median = sorted(views, key=lambda o: o.blob.area)[len(views) // 2].blob
        box = (median.w, median.h, median.angle)
        same = self._piece_of(summary, track, box)
        if same is not None:
            summary = replace(summary, same_as=same)
            self.pieces += 1
        self._finished[track.id] = _Footprint(summary.mark_cm, summary.across_cm, box,
                                              summary.chroma, track.born_in)
        while len(self._finished) > self.FOOTPRINTS:
            del self._finished[next(iter(self._finished))]
        out.finished.append(summary)

    def _summary(self, track: Track) -> TrackSummary:
        views = track.full_views() or track.obs
        g = self.geom
        marks = [self.belt.odometer(o.t) - g.along_cm(o.blob.cx, o.blob.cy) for o in views]
        mark = float(np.median(marks))
        nearest = views[int(np.argmin([abs(m - mark) for m in marks]))]
        across = [g.across_cm(o.blob.cx, o.blob.cy) for o in views]
        radii = [o.blob.radius / g.px_per_cm for o in views]
        return TrackSummary(
            id=track.id,
            camera=track.camera,
            first_frame=track.obs[0].frame,
            last_frame=track.obs[-1].frame,
            first_t=track.obs[0].t,
            last_t=track.obs[-1].t,
            mark_cm=mark,
            across_cm=float(np.median(across)),
            radius_cm=float(np.median(radii)),
            colour=_median_colour(views),
            hits=len(track.obs),
            crops=_evenly(tuple(o.crop for o in track.obs if o.crop is not None), self.keep_crops),
            chroma=_median_chroma(views),
            elongation=float(np.median([_elongation(o.blob) for o in views])),
            mark_t=nearest.t,
            mark_from_t_cm=mark - self.belt.odometer(nearest.t),
            neighbours=self._neighbour_chromas(track),
        )

    def _neighbour_chromas(self, track: Track) -> tuple[tuple[float, float, float], ...]:
        """The chromaticity of each track this one touched in at least half its frames: enough
        for the median over its views to be a view in contact."""
        active = {tr.id: tr for tr in self.active}
        out = []
        for other_id, frames in sorted(track.touched.items()):
            if 2 * frames < len(track.obs):
                continue
            if other_id in self._finished:
                out.append(self._finished[other_id].chroma)
            elif other_id in active:
                other = active[other_id]
                out.append(_median_chroma(other.full_views() or other.obs))
        return tuple(out)


def _is_intrusion(track: Track) -> bool:
    """Never once seen whole: a hand or an arm reaching in over an edge of the view and
    withdrawing, not something riding the belt through it (which is whole in between). Its
    detections were all held back for want of a full view, so dropping it loses nothing."""
    return not track.full_views()


def _median_colour(views: list[Observation]) -> tuple[float, float, float]:
    b, g, r = np.median([o.blob.colour for o in views], axis=0)
    return float(b), float(g), float(r)


def _median_chroma(views: list[Observation]) -> tuple[float, float, float]:
    colours = np.array([o.blob.colour for o in views], np.float64)
    sums = colours.sum(axis=1, keepdims=True)
    b, g, r = np.median(colours / np.maximum(sums, 1e-6), axis=0)
    return float(b), float(g), float(r)


def _elongation(blob: Blob) -> float:
    return max(blob.w, blob.h) / max(min(blob.w, blob.h), 1e-6)


def _evenly(items: tuple[np.ndarray, ...], n: int) -> tuple[np.ndarray, ...]:
    if len(items) <= n:
        return items
    idx = np.linspace(0, len(items) - 1, n).round().astype(int)
    return tuple(items[i] for i in idx)


def _were_apart(a: Track, b: Track, frames: int) -> bool:
    """Seen in one frame with a gap between their boxes, in their last `frames` own views."""
    theirs = {o.frame: o.blob for o in b.obs[-frames:] if not o.coasted}
    for o in a.obs[-frames:]:
        other = theirs.get(o.frame)
        if other is None or o.coasted:
            continue
        # grown by 2 px: boxes closer than that touch (or are one object's pieces)
        ra = (o.blob.box_centre, (o.blob.w + 2, o.blob.h + 2), o.blob.angle)
        rb = (other.box_centre, (other.w + 2, other.h + 2), other.angle)
        if cv2.rotatedRectangleIntersection(ra, rb)[0] == cv2.INTERSECT_NONE:
            return True
    return False


def _joined(blobs: list[Blob], crops: list[np.ndarray | None], groups: list[list[int]]
            ) -> tuple[list[Blob], list[np.ndarray | None], list[list[int]]]:
    """The frame's blobs with each group of pieces replaced by one blob around them all (its
    crop dropped: no piece shows the whole object). Also, per new blob, its original indices."""
    in_group = {j for g in groups for j in g}
    out_b: list[Blob] = []
    out_c: list[np.ndarray | None] = []
    source: list[list[int]] = []
    for j, (b, c) in enumerate(zip(blobs, crops, strict=True)):
        if j not in in_group:
            out_b.append(b)
            out_c.append(c)
            source.append([j])
    for g in groups:
        out_b.append(_union([blobs[j] for j in g]))
        out_c.append(None)
        source.append(list(g))
    return out_b, out_c, source


def _union(parts: list[Blob]) -> Blob:
    pts = np.concatenate([cv2.boxPoints((p.box_centre, (p.w, p.h), p.angle)) for p in parts])
    pts = pts.astype(np.float32)
    (bx, by), (w, h), angle = cv2.minAreaRect(pts)
    (cx, cy), _ = cv2.minEnclosingCircle(pts)
    area = sum(p.area for p in parts)
    colour = tuple(float(sum(p.colour[i] * p.area for p in parts) / max(area, 1e-9))
                   for i in range(3))
    return Blob(float(cx), float(cy), float(w), float(h), float(angle), float(area),
                any(p.clipped for p in parts), float(bx), float(by),
                (colour[0], colour[1], colour[2]), any(p.ends_clipped for p in parts))
