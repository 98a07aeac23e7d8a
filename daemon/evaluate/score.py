"""`vegbot score`: the paper's Table I (detection accuracy per camera), label accuracy, and Table II
(selective identification).

Detection (docs/contracts.md, "Scoring"): a detection is correct when its centre lies within the
radius of an object's circumscribing circle, one detection per object; per camera,
accuracy = matched / (ground-truth objects + unmatched detections), over all frames. *Strict*
counts every object the truth lists (any part in the image); *centre in view* counts an object
only in frames where its centre is inside the image, and a detection matched to one whose centre
is outside neither counts nor is penalised (the matching itself is the same).

One track per object: each complete object (its posterior passage ends inside the footage) should
carry exactly one labelled anterior track, a track belonging to the object most of its detections
matched; the figure is objects with exactly one / (objects + extra labelled tracks of an object +
labelled tracks that belong to no object).

Labels: each anterior track is the object most of its detections matched. Every object that
crossed the anterior view early enough to have reached the posterior view before the footage
ended is judged; one with no label counts as wrong, and so does a label on a track that is no
object.

Table II: the same judged objects, those entering the anterior view in a window of belt time (by
default after minute 10, as the paper's "5 min after 10 min online training"), each scored from
the last `prediction` on its track made no later than that track's label, against `removed` (the
worker) and `target` (the task). An object with no such prediction counts as wrong."""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from daemon.evaluate.jets_score import JetsScore, score_jets
from daemon.evaluate.truth import Truth
from daemon.events import judge_stream
from daemon.vision.matching import greedy_pairs

DEFAULT_AFTER_MINUTE = 10.0
DEFAULT_THRESHOLD = 0.5

Votes = dict[int, Counter[int]]  # anterior track -> object id -> matched detections
Detections = dict[int, list[tuple[float, float, int]]]  # frame -> (cx, cy, track)


@dataclass
class DetectionScore:
    objects: int = 0
    matched: int = 0
    false: int = 0

    @property
    def accuracy(self) -> float:
        return self.matched / max(1, self.objects + self.false)


@dataclass
class OneTrackScore:
    objects: int = 0  # complete objects
    exactly_one: int = 0
    unlabelled: int = 0  # complete objects with no labelled track
    extra: int = 0  # labelled tracks of a complete object beyond its first
    stray: int = 0  # labelled tracks that belong to no object

    @property
    def figure(self) -> float:
        return self.exactly_one / max(1, self.objects + self.extra + self.stray)


@dataclass
class LabelScore:
    judged: int = 0
    correct: int = 0
    unlabelled: int = 0
    spurious: int = 0  # labels on tracks that match no object
    true_removed: int = 0  # removed, and labelled removed
    labelled_removed: int = 0
    actually_removed: int = 0

    @property
    def accuracy(self) -> float:
        return self.correct / max(1, self.judged + self.spurious)

    @property
    def recall(self) -> float:
        return self.true_removed / max(1, self.actually_removed)

    @property
    def precision(self) -> float:
        return self.true_removed / max(1, self.labelled_removed)


@dataclass(frozen=True)
class ObjectRecord:
    """One ground-truth object as Table II and the learning curves see it."""

    id: int
    t_enter: float  # first anterior truth frame / fps
    removed: bool  # what the worker did
    target: bool  # what the task wanted
    p_remove: float | None  # last prediction no later than the label; None: predicted nothing
    model: int | None  # model version of that prediction (0 = no model yet)
    label_t: float | None  # when its track was labelled; None: never
    judged: bool  # crossed early enough for its posterior verdict to fit in the footage


@dataclass
class AgreementScore:
    """Predictions against one reference: the worker's action or the task's target."""

    judged: int = 0
    correct: int = 0
    true_removed: int = 0
    predicted_removed: int = 0
    actually_removed: int = 0

    @property
    def accuracy(self) -> float:
        return self.correct / max(1, self.judged)

    @property
    def recall(self) -> float:
        return self.true_removed / max(1, self.actually_removed)

    @property
    def precision(self) -> float:
        return self.true_removed / max(1, self.predicted_removed)

    @property
    def never_remove(self) -> float:
        """Accuracy of always predicting "kept", the base rate to beat."""
        return (self.judged - self.actually_removed) / max(1, self.judged)

    def as_dict(self) -> dict[str, Any]:
        return {
            **asdict(self),
            "accuracy": self.accuracy,
            "recall": self.recall,
            "precision": self.precision,
            "never_remove": self.never_remove,
        }


@dataclass
class SelectionScore:
    after_minute: float
    until_minute: float | None
    threshold: float
    judged: int = 0
    unpredicted: int = 0  # judged objects with no prediction before their label: counted wrong
    model_zero: int = 0  # judged objects decided by a prediction made with no model yet
    worker: AgreementScore = field(default_factory=AgreementScore)  # against `removed`
    task: AgreementScore = field(default_factory=AgreementScore)  # against `target`

    def as_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in asdict(self).items() if k not in ("worker", "task")}
        return {**d, "worker": self.worker.as_dict(), "task": self.task.as_dict()}

    def window(self) -> str:
        end = f"minute {self.until_minute:g}" if self.until_minute is not None else "the end"
        return f"from minute {self.after_minute:g} to {end}"


@dataclass
class Score:
    detection: dict[str, DetectionScore]  # strict
    labels: LabelScore
    # Centre in view; None when the image size is unknown (truth without width/height).
    detection_in_view: dict[str, DetectionScore] | None = None
    one_track: OneTrackScore = field(default_factory=OneTrackScore)
    selection: SelectionScore | None = None  # None: the events hold no predictions
    predictions: int = 0  # prediction events
    predictions_model_zero: int = 0  # of them, made with no model yet
    predictions_spurious: int = 0  # tracks with predictions that match no object
    jets: JetsScore | None = None  # None: the events hold no rejects

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "detection": {
                c: {**asdict(s), "accuracy": s.accuracy} for c, s in self.detection.items()
            },
            "detection_in_view": None
            if self.detection_in_view is None
            else {
                c: {**asdict(s), "accuracy": s.accuracy}
                for c, s in self.detection_in_view.items()
            },
            "one_track": {**asdict(self.one_track), "figure": self.one_track.figure},
            "labels": {
                **asdict(self.labels),
                "accuracy": self.labels.accuracy,
                "recall": self.labels.recall,
                "precision": self.labels.precision,
            },
            "predictions": {
                "events": self.predictions,
                "model_zero": self.predictions_model_zero,
                "spurious_tracks": self.predictions_spurious,
            },
            "selection": self.selection.as_dict() if self.selection else None,
            "jets": self.jets.as_dict() if self.jets else None,
        }
        return d

    def lines(self) -> list[str]:
        out = [
            "Table I - detection accuracy: strict (every object with any part in view) and "
            "centre in view",
            f"  {'camera':<10} {'objects':>8} {'matched':>8} {'false':>6} {'strict':>8}   "
            f"{'objects':>8} {'matched':>8} {'false':>6} {'in view':>8}",
        ]
        for cam, s in self.detection.items():
            line = (
                f"  {cam:<10} {s.objects:>8} {s.matched:>8} {s.false:>6} {100 * s.accuracy:>7.2f}%"
            )
            v = None if self.detection_in_view is None else self.detection_in_view.get(cam)
            if v is None:
                line += "   centre in view: image size unknown (truth has no width/height)"
            else:
                line += f"   {v.objects:>8} {v.matched:>8} {v.false:>6} {100 * v.accuracy:>7.2f}%"
            out.append(line)
        one = self.one_track
        lab = self.labels
        out += [
            f"One track per object: {one.exactly_one} of {one.objects} complete objects carry "
            f"exactly one labelled anterior track: {100 * one.figure:.2f}%",
            f"  ({one.unlabelled} with none, {one.extra} extra labelled tracks on an object, "
            f"{one.stray} labelled tracks on no object)",
            "Labels - removed vs kept, against what the worker did",
            f"  judged {lab.judged} objects: accuracy {100 * lab.accuracy:.2f}%  "
            f"({lab.unlabelled} unlabelled, {lab.spurious} labels on non-objects)",
            f"  removed class: recall {100 * lab.recall:.2f}%  precision {100 * lab.precision:.2f}%"
            f"  ({lab.actually_removed} removed by the worker)",
        ]
        return out + self._selection_lines() + (self.jets.lines() if self.jets else [])

    def _selection_lines(self) -> list[str]:
        sel = self.selection
        if sel is None:
            return ["Table II - no prediction events: nothing to score selective identification on"]
        if sel.judged == 0:
            return [
                f"Table II - no judged object enters the anterior view in {sel.window()} "
                "(try a smaller --after-minute)"
            ]
        out = [
            f"Table II - selective identification, objects entering {sel.window()}",
            f"  judged {sel.judged} objects, removed when p_remove >= {sel.threshold:g}: "
            f"{sel.unpredicted} unpredicted (counted wrong), {sel.model_zero} decided with "
            "no model yet",
            f"  ({self.predictions} predictions, {self.predictions_model_zero} with model 0, "
            f"{self.predictions_spurious} tracks predicted that are no object)",
            f"  {'against':<10} {'removed':>8} {'accuracy':>9} {'recall':>8} {'precision':>10}"
            f" {'never-remove':>13}",
        ]
        for name, a in (("worker", sel.worker), ("task", sel.task)):
            out.append(
                f"  {name:<10} {a.actually_removed:>8} {100 * a.accuracy:>8.2f}%"
                f" {100 * a.recall:>7.2f}% {100 * a.precision:>9.2f}%"
                f" {100 * a.never_remove:>12.2f}%"
            )
        return out


def score(
    truth: Truth,
    events: list[dict[str, Any]],
    after_minute: float = DEFAULT_AFTER_MINUTE,
    until_minute: float | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    size: tuple[int, int] | None = None,
) -> Score:
    """size: the image's (width, height) where the truth does not give it."""
    size = truth.size or size
    detections = detections_by_frame(events)
    votes: Votes = defaultdict(Counter)
    det_scores, in_view = {}, {}
    for cam, by_frame in detections.items():
        det_scores[cam], in_view[cam] = _score_camera(
            truth_by_frame(truth, cam), by_frame, votes if cam == "anterior" else None, size
        )
    result = Score(
        det_scores,
        _score_labels(truth, events, votes),
        detection_in_view=None if size is None else in_view,
        one_track=_score_one_track(truth, events, votes),
    )
    preds = [e for e in events if e["type"] == "prediction"]
    if preds:
        result.predictions = len(preds)
        result.predictions_model_zero = sum(int(e.get("model", 0)) == 0 for e in preds)
        result.predictions_spurious = len({int(e["track"]) for e in preds} - set(votes))
        records = _records(truth, events, votes)
        result.selection = score_selection(records, after_minute, until_minute, threshold)
    if any(e["type"] == "reject" for e in events):
        result.jets = score_jets(truth, events, _track_objects(votes), after_minute)
    return result


def object_records(truth: Truth, events: list[dict[str, Any]]) -> list[ObjectRecord]:
    """Every object seen in the anterior view, with the prediction Table II scores it by."""
    votes: Votes = defaultdict(Counter)
    dets = detections_by_frame(events)["anterior"]
    _score_camera(truth_by_frame(truth, "anterior"), dets, votes, None)
    return _records(truth, events, votes)


def score_selection(
    records: Iterable[ObjectRecord],
    after_minute: float = DEFAULT_AFTER_MINUTE,
    until_minute: float | None = None,
    threshold: float = DEFAULT_THRESHOLD,
) -> SelectionScore:
    """Table II over the judged objects entering the anterior view in [after, until) minutes."""
    s = SelectionScore(after_minute, until_minute, threshold)
    lo, hi = 60.0 * after_minute, math.inf if until_minute is None else 60.0 * until_minute
    for r in records:
        if not r.judged or not lo <= r.t_enter < hi:
            continue
        s.judged += 1
        if r.p_remove is None:
            s.unpredicted += 1
        elif r.model == 0:
            s.model_zero += 1
        said = None if r.p_remove is None else r.p_remove >= threshold
        tally(s.worker, said, r.removed)
        tally(s.task, said, r.target)
    return s


def tally(a: AgreementScore, said: bool | None, truly: bool) -> None:
    a.judged += 1
    a.actually_removed += truly
    if said is None:  # predicted nothing: wrong either way, and no removal claimed
        return
    a.correct += said == truly
    a.predicted_removed += said
    a.true_removed += said and truly


def detections_by_frame(events: list[dict[str, Any]]) -> dict[str, Detections]:
    detections: dict[str, Detections] = {
        "anterior": defaultdict(list),
        "posterior": defaultdict(list),
    }
    for e in events:
        if e["type"] == "detection" and e.get("camera") in detections:
            detections[e["camera"]][int(e["frame"])].append(
                (float(e["cx"]), float(e["cy"]), int(e.get("track", -1)))
            )
    return detections


def truth_by_frame(truth: Truth, cam: str) -> dict[int, list[tuple[int, float, float, float]]]:
    gt: dict[int, list[tuple[int, float, float, float]]] = defaultdict(list)
    for o in truth.objects:
        for f, x, y, r in o.frames[cam]:
            gt[f].append((o.id, x, y, r))
    return gt


def _score_camera(
    gt: dict[int, list[tuple[int, float, float, float]]],
    dets: Detections,
    votes: Votes | None,
    size: tuple[int, int] | None,
) -> tuple[DetectionScore, DetectionScore]:
    """(strict, centre in view) from one matching; the second is empty when size is None."""
    strict, view = DetectionScore(), DetectionScore()
    width, height = size or (0, 0)
    for f in set(gt) | set(dets):
        objs, ds = gt.get(f, []), dets.get(f, [])
        pairs = match_frame(objs, ds)
        if votes is not None:
            for i, j in pairs:
                votes[ds[j][2]][objs[i][0]] += 1
        strict.objects += len(objs)
        strict.matched += len(pairs)
        strict.false += len(ds) - len(pairs)
        # Pixel-index coordinates: the image's pixel centres run 0..width-1.
        inside = [0.0 <= x <= width - 1 and 0.0 <= y <= height - 1 for _, x, y, _ in objs]
        view.objects += sum(inside)
        view.matched += sum(inside[i] for i, _ in pairs)
        view.false += len(ds) - len(pairs)  # matched to a centre outside: neither way
    return strict, view


def match_frame(
    objs: list[tuple[int, float, float, float]], dets: list[tuple[float, float, int]]
) -> list[tuple[int, int]]:
    """One frame's matches (object index, detection index): nearest pairs first, a detection
    within the object's radius, each object and each detection used once."""
    return greedy_pairs(
        (math.hypot(x - dx, y - dy), i, j)
        for i, (_, x, y, r) in enumerate(objs)
        for j, (dx, dy, _) in enumerate(dets)
        if math.hypot(x - dx, y - dy) <= r
    )


def _track_objects(votes: Votes) -> dict[int, tuple[int, int]]:
    """Anterior track -> (the object most of its detections matched, how many did)."""
    return {tr: c.most_common(1)[0] for tr, c in votes.items() if c}


def _labels(events: list[dict[str, Any]]) -> dict[int, tuple[bool, float]]:
    """Anterior track -> (removed, t) of its label."""
    return {
        int(e["track"]): (bool(e["removed"]), float(e.get("t", math.inf)))
        for e in events
        if e["type"] == "label"
    }


def _strongest(tracks: Iterable[int], track_obj: dict[int, tuple[int, int]]) -> dict[int, int]:
    """Object -> the track among `tracks` that matched it most (the first such, on ties)."""
    best: dict[int, int] = {}
    for tr in tracks:
        if tr not in track_obj:
            continue
        obj, weight = track_obj[tr]
        if obj not in best or weight > track_obj[best[obj]][1]:
            best[obj] = tr
    return best


def _score_labels(truth: Truth, events: list[dict[str, Any]], votes: Votes) -> LabelScore:
    track_obj = _track_objects(votes)
    labels = _labels(events)
    best = _strongest(labels, track_obj)  # object -> its strongest labelled track
    s = LabelScore(spurious=sum(tr not in track_obj for tr in labels))
    for o in _judgeable(truth):
        _judge_label(s, o, labels[best[o.id]][0] if o.id in best else None)
    return s


def _judge_label(s: LabelScore, o: Any, said: bool | None) -> None:
    """One judged object into `s`: `said` is its label (None: it has none)."""
    s.judged += 1
    s.actually_removed += o.removed
    if said is None:
        s.unlabelled += 1
        return
    s.correct += said == o.removed
    s.labelled_removed += said
    s.true_removed += said and o.removed


def label_minutes(truth: Truth, events: list[dict[str, Any]]) -> list[LabelScore]:
    """Label accuracy per minute of belt, by when each judged object entered the anterior view;
    spurious labels count in the minute their track's label was written. A clock that drifts
    shows here as accuracy falling with time."""
    votes: Votes = defaultdict(Counter)
    dets = detections_by_frame(events)["anterior"]
    _score_camera(truth_by_frame(truth, "anterior"), dets, votes, None)
    track_obj = _track_objects(votes)
    labels = _labels(events)
    best = _strongest(labels, track_obj)
    judged = _judgeable(truth)
    last = max((o.frames["anterior"][0][0] for o in judged), default=0)
    minutes = [LabelScore() for _ in range(int(last / truth.fps // 60) + 1)]
    for tr, (_, t) in labels.items():
        if tr not in track_obj and math.isfinite(t):
            minutes[min(len(minutes) - 1, int(t // 60))].spurious += 1
    for o in judged:
        s = minutes[int(o.frames["anterior"][0][0] / truth.fps // 60)]
        _judge_label(s, o, labels[best[o.id]][0] if o.id in best else None)
    return minutes


def _score_one_track(truth: Truth, events: list[dict[str, Any]], votes: Votes) -> OneTrackScore:
    track_obj = _track_objects(votes)
    complete = {o.id for o in _complete(truth)}
    per_object: Counter[int] = Counter()
    s = OneTrackScore(objects=len(complete))
    for tr in _labels(events):
        if tr not in track_obj:
            s.stray += 1
        elif track_obj[tr][0] in complete:
            per_object[track_obj[tr][0]] += 1
    s.exactly_one = sum(n == 1 for n in per_object.values())
    s.extra = sum(n - 1 for n in per_object.values())
    s.unlabelled = len(complete) - len(per_object)
    return s


def _complete(truth: Truth) -> list[Any]:
    """Objects whose passage is complete: the truth's own `complete` where it gives one, else
    the estimate that judges labels."""
    if any(o.complete is not None for o in truth.objects):
        return [o for o in truth.objects if o.complete and o.frames["anterior"]]
    return _judgeable(truth)


def _records(truth: Truth, events: list[dict[str, Any]], votes: Votes) -> list[ObjectRecord]:
    """An object's track is the one its label came from (as in label scoring); an object never
    labelled takes its strongest track that made a prediction. The prediction that counts is
    the one the ledger judges that track's label by (daemon.events.PredictionLedger), or, with
    no label, the track's latest."""
    track_obj = _track_objects(votes)
    labels = _labels(events)
    judged_by, unlabelled = judge_stream(events)
    predicted_tracks = {int(e["track"]) for e in events if e["type"] == "prediction"}
    labelled = _strongest(labels, track_obj)
    predicted = _strongest(predicted_tracks, track_obj)
    judged = {o.id for o in _judgeable(truth)}
    out = []
    for o in truth.objects:
        if not o.frames["anterior"]:
            continue
        tr = labelled.get(o.id, predicted.get(o.id))
        label_t = labels[tr][1] if tr in labels else None
        last = None if tr is None else judged_by[tr] if tr in labels else unlabelled.get(tr)
        out.append(
            ObjectRecord(
                id=o.id,
                t_enter=o.frames["anterior"][0][0] / truth.fps,
                removed=o.removed,
                target=o.target,
                p_remove=None if last is None else float(last["p_remove"]),
                model=None if last is None else int(last.get("model", 0)),
                label_t=label_t,
                judged=o.id in judged,
            )
        )
    return out


def _judgeable(truth: Truth) -> list[Any]:
    """Objects whose posterior verdict fits inside the footage: the last anterior sighting plus
    the slowest transit seen among kept objects is still before the end."""
    seen = [o for o in truth.objects if o.frames["anterior"]]
    end = max((f for o in truth.objects for c in o.frames.values() for f, *_ in c), default=0)
    transits = [
        o.frames["posterior"][-1][0] - o.frames["anterior"][-1][0]
        for o in seen
        if o.frames["posterior"]
    ]
    if not transits:
        return seen
    slowest = float(np.percentile(transits, 99))
    return [o for o in seen if o.frames["anterior"][-1][0] + slowest <= end]
