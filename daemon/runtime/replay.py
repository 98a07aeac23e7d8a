"""`vegbot replay`: both recorded cameras through the pipeline, as fast as the machine allows."""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from daemon.config import Config
from daemon.evaluate.prequential import PrequentialCounter
from daemon.evaluate.score import AgreementScore
from daemon.events import EventWriter
from daemon.runtime.pipeline import CAMERAS, Output, build_pipeline
from daemon.runtime.progress import Progress
from daemon.sources.source import Frame, Prefetcher, VideoFileSource, open_source


@dataclass
class LearningSummary:
    predictions: int
    steps: int
    models: int
    step_ms: float  # median over the last steps
    waited_s: float  # time replay waited for the learner
    after_minute: float
    score: AgreementScore = field(default_factory=AgreementScore)

    def lines(self) -> list[str]:
        s = self.score
        out = [
            f"learning      {self.steps} steps ({self.step_ms:.0f} ms each), {self.models} models, "
            f"{self.predictions} predictions; waited {self.waited_s:.1f} s for the learner",
        ]
        if s.judged:
            out.append(
                f"vs labels     after minute {self.after_minute:g}: accuracy "
                f"{100 * s.accuracy:.2f} % (never-remove {100 * s.never_remove:.2f} %), removed "
                f"recall {100 * s.recall:.1f} %, precision {100 * s.precision:.1f} % "
                f"({s.judged} objects)"
            )
        else:
            out.append(f"vs labels     no labelled objects after minute {self.after_minute:g}")
        return out


@dataclass
class ReplaySummary:
    frames: dict[str, int]
    corrupt: dict[str, int]  # undecodable frames skipped by the source
    rejected: dict[str, int]  # decoded frames that are no picture (flat, torn, garbled), skipped
    gaps: dict[str, int]  # frames missing from the recording, as its timestamps show
    objects: dict[str, int]  # detection events per camera
    tracks: dict[str, int]
    labels: int
    removed: int
    moved: int
    orphans: int
    splits: int
    seconds: float
    belt_time_s: float
    speed_cm_s: float
    offset_cm: float
    learning: LearningSummary | None = None
    jets: str | None = None  # the jets' state at the end; None in observe mode
    marks: dict[str, int] = field(default_factory=dict)  # tracks that were marks of the belt
    loop_cm: dict[str, float | None] = field(default_factory=dict)

    @property
    def fps(self) -> float:
        return sum(self.frames.values()) / max(self.seconds, 1e-9)

    def lines(self) -> list[str]:
        a, p = CAMERAS
        rt = self.belt_time_s / max(self.seconds, 1e-9)
        return [
            f"frames        {self.frames[a]} anterior, {self.frames[p]} posterior "
            f"({self.belt_time_s:.1f} s of belt)",
            f"speed         {self.fps:.0f} frames/s both cameras together, {rt:.1f}x real time",
            f"dropped       {self.corrupt[a]}/{self.corrupt[p]} undecodable, "
            f"{self.rejected[a]}/{self.rejected[p]} rejected (flat, torn, garbled), "
            f"{self.gaps[a]}/{self.gaps[p]} missing by the stamps (anterior/posterior)",
            f"objects       {self.tracks[a]} anterior tracks, {self.tracks[p]} posterior tracks "
            f"({self.objects[a]}/{self.objects[p]} detections), {self.splits} touching splits",
            f"labels        {self.labels}: {self.removed} removed, {self.labels - self.removed} "
            f"kept ({self.moved} moved by the worker)",
            f"unexplained   {self.orphans} posterior objects with no anterior origin",
            f"belt          {self.speed_cm_s:.1f} cm/s at the end; distance correction "
            f"{self.offset_cm:+.1f} cm",
            f"belt marks    {self.marks.get(a, 0)}/{self.marks.get(p, 0)} tracks came round "
            f"again with the loop ({_loop(self.loop_cm.get(a))}/{_loop(self.loop_cm.get(p))})",
        ] + (self.learning.lines() if self.learning else []) + (
            [f"jets          {self.jets}"] if self.jets else [])


def _loop(cm: float | None) -> str:
    return "loop not seen" if cm is None else f"loop {cm:.0f} cm"


class GapCounter:
    """Frames each camera lost, read off its stamps: the stamps stepped by more frame periods
    than the file's positions did. A frame that is in the file but was skipped (undecodable,
    or rejected as no picture) moves both, so it is no gap. Counted for the summary only: the
    clock is the stamps."""

    def __init__(self, fps: float) -> None:
        self.fps = fps
        self.missing = dict.fromkeys(CAMERAS, 0)
        self._last: dict[str, Frame] = {}

    def see(self, camera: str, frame: Frame) -> None:
        last = self._last.get(camera)
        self._last[camera] = frame
        if last is not None:
            periods = round((frame.t - last.t) * self.fps)
            self.missing[camera] += max(0, periods - (frame.index - last.index))


def run_replay(
    cfg: Config,
    events_path: str | Path | None,
    progress: bool = True,
    *,
    state_dir: Path | None = None,
    resume: bool = False,
    after_minute: float = 10.0,
    record: Path | None = None,
) -> ReplaySummary:
    """With [learn] enabled, the learner's models and checkpoint go to state_dir (a temporary
    folder when None); `record` keeps what the learner was given, for `vegbot study`."""
    if not cfg.learn.enabled:
        return _replay(cfg, events_path, progress, None, after_minute)
    if state_dir is not None:
        return _replay(cfg, events_path, progress, (Path(state_dir), resume), after_minute, record)
    with tempfile.TemporaryDirectory(prefix="vegbot-replay-") as tmp:
        return _replay(cfg, events_path, progress, (Path(tmp), False), after_minute, record)


def _replay(
    cfg: Config,
    events_path: str | Path | None,
    progress: bool,
    learn: tuple[Path, bool] | None,
    after_minute: float,
    record: Path | None = None,
) -> ReplaySummary:
    sources = {
        name: open_source(
            cfg.resolve_source(getattr(cfg.cameras, name).source),
            cfg.cameras.fps,
            cfg.timestamps_of(name),
        )
        for name in CAMERAS
    }
    total = sum(s.frame_count for s in sources.values() if isinstance(s, VideoFileSource))
    feeds = {name: Prefetcher(src) for name, src in sources.items()}
    pipe = build_pipeline(
        cfg,
        None if learn is None else learn[0],
        resume=learn is not None and learn[1],
        deterministic=True,
        record=record,
    )
    writer = EventWriter(events_path)
    counter = PrequentialCounter(60.0 * after_minute, cfg.learn.threshold)

    def emit(out: Output) -> None:
        writer.write_all(out.events)
        for j in out.labels:
            counter.judge(j.label.removed, j.label.t, j.prediction)

    bar = Progress(total, enabled=progress and sys.stderr.isatty())
    t0 = time.perf_counter()
    last_t = 0.0
    gaps = GapCounter(cfg.cameras.fps)
    try:
        heads: dict[str, Frame] = {}
        for name in CAMERAS:
            first = feeds[name].next()
            if first is not None:
                heads[name] = first
        while heads:
            # Time order across the two cameras; at equal times the anterior goes first, as its
            # tracks feed the belt speed the posterior uses.
            name = min(heads, key=lambda n: (pipe.clock(heads[n]), CAMERAS.index(n)))
            frame = heads.pop(name)
            emit(pipe.process(name, frame))
            last_t = max(last_t, pipe.clock(frame))
            gaps.see(name, frame)
            following = feeds[name].next()
            if following is not None:
                heads[name] = following
            bar.step()
        emit(pipe.flush())
    finally:
        if pipe.learning is not None and pipe.learning.learner.alive:
            pipe.learning.close()  # an interrupted replay still stops the learner process
        for f in feeds.values():
            f.close()
        writer.close()
        bar.close()
    seconds = time.perf_counter() - t0
    obs = pipe.observer.stats
    learned = None
    if pipe.learning is not None:
        st = pipe.learning.learner.stats
        learned = LearningSummary(
            predictions=pipe.learning.predictions,
            steps=st.done,
            models=st.exports,
            step_ms=1000 * sorted(st.step_seconds)[len(st.step_seconds) // 2]
            if st.step_seconds else 0.0,
            waited_s=st.waited_s,
            after_minute=after_minute,
            score=counter.score,
        )
    return ReplaySummary(
        frames=dict(pipe.frames),
        corrupt={n: sources[n].stats.corrupt for n in CAMERAS},
        rejected={n: sources[n].stats.rejected for n in CAMERAS},
        gaps=dict(gaps.missing),
        objects=dict(pipe.detections),
        tracks=dict(pipe.track_counts),
        labels=obs.labels,
        removed=obs.removed,
        moved=obs.moved,
        orphans=obs.orphans,
        splits=sum(c.detector.stats.splits for c in pipe.cameras.values()),
        marks={n: c.marks.marks.stats.marks for n, c in pipe.cameras.items()},
        loop_cm={n: c.marks.marks.stats.loop_cm for n, c in pipe.cameras.items()},
        seconds=seconds,
        belt_time_s=last_t + 1.0 / cfg.cameras.fps,
        speed_cm_s=pipe.belt.speed_cm_s,
        offset_cm=pipe.observer.offset_cm,
        learning=learned,
        jets=None if cfg.jets.mode == "observe" else pipe.jets.status(),
    )
