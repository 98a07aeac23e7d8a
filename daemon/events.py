"""The event stream (docs/contracts.md, "Replay events"): one JSON object per line, one
TypedDict per type.

These are the types every stage writes and every reader (score, curves, the audit log) reads;
extra keys beyond the contract's are ours and scorers may ignore them."""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import IO, Any, Literal, TypedDict

from daemon.errors import DataError, VegbotError


class DetectionEvent(TypedDict):
    type: Literal["detection"]
    camera: str
    frame: int  # 0-based index in that camera's stream
    t: float  # seconds, that camera's frame time
    cx: float
    cy: float
    w: float
    h: float
    angle: float
    track: int


class LabelEvent(TypedDict):
    type: Literal["label"]
    track: int  # the anterior track
    removed: bool
    frame: int  # the posterior frame when the label was decided
    t: float
    posterior_track: int | None  # ours: the posterior track that proved the object present
    moved: bool  # ours: found only within the moved tolerance


class PredictionEvent(TypedDict):
    type: Literal["prediction"]
    track: int
    frame: int  # the anterior frame when the track ended
    t: float
    p_remove: float
    model: int  # version of the model that made it; 0 = none served yet


class RejectEvent(TypedDict):
    type: Literal["reject"]
    track: int  # the anterior track fired at
    lane: int  # the [io] lane (the first, when the object spans two)
    t_fire: float  # when the coil goes on, run seconds (the clock of every `t`)
    lanes: list[int]  # ours: every lane fired
    ms: float  # ours: pulse width
    frame: int  # ours: the anterior frame when the pulse was scheduled
    t: float


Event = DetectionEvent | LabelEvent | PredictionEvent | RejectEvent


class PredictionLedger:
    """The one join of predictions and labels: a label is judged by the last prediction its
    track had when the label was made, stamped no later than the label (predict first, learn
    afterwards). The pipeline (for the audit log and the prequential score) and `vegbot score`
    both judge through it."""

    # Predictions that will never be judged (the second track of a stitched object, a live
    # prediction finishing after its label, a track that never reaches a label) must not pile up
    # in a daemon that runs for a year. A label comes seconds after its prediction; this many
    # outstanding predictions is over half an hour of a busy belt.
    CAPACITY = 4096

    def __init__(self, capacity: int = CAPACITY) -> None:
        self.capacity = capacity
        self._latest: dict[int, PredictionEvent] = {}  # insertion order: oldest first
        self.forgotten = 0  # predictions dropped unjudged to stay within capacity

    def predicted(self, event: PredictionEvent) -> None:
        self._latest.pop(event["track"], None)
        self._latest[event["track"]] = event
        while len(self._latest) > self.capacity:
            del self._latest[next(iter(self._latest))]
            self.forgotten += 1

    def judge(self, track: int, label_t: float) -> PredictionEvent | None:
        """The prediction that counts for `track`'s label made at label_t; forgotten after."""
        p = self._latest.pop(track, None)
        return p if p is not None and p["t"] <= label_t else None

    def keep_only(self, tracks: set[int]) -> None:
        """Forget the predictions of every other track (live: those no label can come for)."""
        for track in [t for t in self._latest if t not in tracks]:
            del self._latest[track]

    def unlabelled(self) -> dict[int, PredictionEvent]:
        """Tracks predicted that have no label (yet): their latest prediction."""
        return dict(self._latest)


def judge_stream(
    events: Iterable[dict[str, Any]],
) -> tuple[dict[int, PredictionEvent | None], dict[int, PredictionEvent]]:
    """A recorded stream through the ledger, in order: for each labelled track the prediction
    its label is judged by (None: none before it), and for each predicted track without a
    label its latest prediction."""
    ledger = PredictionLedger()
    judged: dict[int, PredictionEvent | None] = {}
    for e in events:
        if e["type"] == "prediction":
            ledger.predicted(e)  # type: ignore[arg-type]
        elif e["type"] == "label":
            judged[int(e["track"])] = ledger.judge(int(e["track"]), float(e.get("t", math.inf)))
    return judged, ledger.unlabelled()


class EventWriter:
    """Events as JSON lines. Thread-safe, and a write after close is dropped and counted rather
    than raised: live, a processing thread that overran its stop budget may still be writing
    when the file is closed under it."""

    def __init__(self, path: str | Path | None) -> None:
        self._fh: IO[str] | None = None
        self._lock = threading.Lock()
        self.after_close = 0  # events that arrived once the file was closed
        self._closed = False
        if path is not None:
            try:
                self._fh = open(path, "w", encoding="utf-8")  # noqa: SIM115 - closed in close()
            except OSError as e:
                raise VegbotError(f"{path}: cannot write events: {e.strerror}") from None

    def write(self, event: Mapping[str, object]) -> None:
        with self._lock:
            if self._fh is not None:
                self._fh.write(json.dumps(event, separators=(",", ":")) + "\n")
            elif self._closed:
                self.after_close += 1

    def write_all(self, events: Iterable[Mapping[str, object]]) -> None:
        for e in events:
            self.write(e)

    def close(self) -> None:
        with self._lock:
            self._closed = True
            if self._fh is not None:
                self._fh.close()
                self._fh = None


def read_events(path: str | Path) -> list[dict[str, Any]]:
    """Events as read from a file (any producer's): plain dicts, checked only for "type"."""
    events = []
    try:
        with open(path, encoding="utf-8") as fh:
            for n, line in enumerate(fh, 1):
                if not line.strip():
                    continue
                try:
                    event = json.loads(line)
                except json.JSONDecodeError as e:
                    raise DataError(f"{path}:{n}: not a JSON object: {e.msg}") from None
                if not isinstance(event, dict) or "type" not in event:
                    raise DataError(f'{path}:{n}: event has no "type"')
                events.append(event)
    except FileNotFoundError:
        raise DataError(f"{path}: events file not found") from None
    except OSError as e:
        raise DataError(f"{path}: cannot read events: {e.strerror}") from None
    return events
