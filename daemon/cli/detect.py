"""`vegbot detect`: one camera's detection and tracking, written as an annotated video plus its
detection events — the commissioning view for aiming a camera."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2

from daemon.config import DetectConfig, Point, TrackConfig
from daemon.errors import VegbotError
from daemon.events import EventWriter
from daemon.runtime.pipeline import Camera, build_camera
from daemon.runtime.progress import Progress
from daemon.sources.source import VideoFileSource, open_source
from daemon.vision.annotate import draw
from daemon.vision.belt import BeltMotion


@dataclass
class SingleCamera:
    source: str
    fps: float
    px_per_cm: float
    direction: str
    speed_cm_s: float
    roi: tuple[Point, ...] | None
    detect: DetectConfig
    track: TrackConfig
    name: str = "anterior"


@dataclass
class DetectSummary:
    frames: int
    corrupt: int
    rejected: int
    tracks: int
    detections: int
    noise_tracks: int
    intrusions: int
    seconds: float
    speed_cm_s: float
    track_ids: list[int]
    marks: int = 0  # tracks that came round again with the belt loop: marks of the belt

    def lines(self) -> list[str]:
        return [
            f"frames      {self.frames} ({self.corrupt} undecodable, {self.rejected} no picture)",
            f"tracks      {self.tracks} objects ({self.detections} detections; "
            f"{self.noise_tracks} short-lived blobs and {self.intrusions} never "
            "seen whole (hands, arms) ignored)",
            f"belt marks  {self.marks} tracks came round again with the belt loop, ignored",
            f"belt        {self.speed_cm_s:.1f} cm/s estimated",
            f"speed       {self.frames / max(self.seconds, 1e-9):.0f} frames/s",
        ]


def run_detect(
    cam: SingleCamera,
    out_video: str | Path | None,
    events_path: str | Path | None,
    progress: bool = True,
) -> DetectSummary:
    source = open_source(cam.source, cam.fps)
    writer_events = EventWriter(events_path)
    belt = BeltMotion(cam.speed_cm_s)
    video = None
    view: Camera | None = None
    bar = Progress(
        source.frame_count if isinstance(source, VideoFileSource) else 0,
        enabled=progress and sys.stderr.isatty(),
    )
    frames = detections = 0
    ids: set[int] = set()
    t0 = time.perf_counter()
    try:
        for frame in source:
            h, w = frame.image.shape[:2]
            if view is None:
                view = build_camera(
                    cam.name,
                    (w, h),
                    detect=cam.detect,
                    track=cam.track,
                    direction=cam.direction,
                    px_per_cm=cam.px_per_cm,
                    roi=cam.roi,
                    belt=belt,
                )
                video = _open_video(out_video, w, h, cam.fps)
            frames += 1
            blobs = view.detector.detect(
                frame.image,
                learn=belt.speed_cm_s >= cam.detect.freeze_below_cm_s,
                travel_cm=belt.speed_cm_s / cam.fps,
            )
            drawn: list = []
            if blobs is not None:
                update = view.tracker.update(frame.index, frame.t, blobs)
                view.measure_belt(belt, frame.t, update)
                kept = view.marks.detections(update, blobs)
                for e in kept:
                    writer_events.write(e)
                    ids.add(e["track"])
                detections += len(kept)
                for tr in update.finished:
                    view.marks.finished(tr)
                drawn = list(zip(blobs, update.blob_tracks, strict=True))
            if video is not None:
                caption = f"frame {frame.index}  tracks {len(ids)}"
                video.write(draw(frame.image, cam.roi, drawn, caption))
            bar.step()
        if view is not None:
            update = view.tracker.flush()
            kept = view.marks.detections(update, [])
            writer_events.write_all(kept)
            detections += len(kept)
            ids.update(e["track"] for e in kept)
    finally:
        source.close()
        writer_events.close()
        bar.close()
        if video is not None:
            video.release()
    return DetectSummary(
        frames=frames,
        corrupt=source.stats.corrupt,
        rejected=source.stats.rejected,
        tracks=len(ids),
        detections=detections,
        noise_tracks=view.tracker.noise_tracks if view else 0,
        intrusions=view.tracker.intrusions if view else 0,
        seconds=time.perf_counter() - t0,
        speed_cm_s=belt.speed_cm_s,
        track_ids=sorted(ids),
        marks=view.marks.marks.stats.marks if view else 0,
    )


def _open_video(path: str | Path | None, w: int, h: int, fps: float) -> cv2.VideoWriter | None:
    if path is None:
        return None
    video = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
    if not video.isOpened():
        raise VegbotError(f"{path}: cannot write video here")
    return video
