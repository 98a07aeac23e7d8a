"""Frames that are no picture are rejected and counted; a busy legitimate frame never is."""

import cv2
import numpy as np
import pytest

from daemon.sources.integrity import FrameCheck
from daemon.sources.source import ImageFolderSource, VideoFileSource
from tests.synth import belt, disc, write_video


def busy_frame(seed: int) -> np.ndarray:
    """A crowded belt as a camera sees it: dozens of objects of any colour (some clipped white
    or black), rails and seams that jump across the whole width, an even belt at the bottom,
    any exposure, and the lens's blur."""
    rng = np.random.default_rng(seed)
    level = int(rng.integers(20, 200))
    img = belt(seed, level).astype(np.float32)
    for _ in range(int(rng.integers(0, 6))):  # rails, seams, painted lines across the width
        y = int(rng.integers(0, 440))
        img[y : y + int(rng.integers(2, 30))] = rng.integers(0, 256, 3)
    if rng.random() < 0.5:  # an even stretch of belt below everything else
        img[int(rng.integers(300, 470)) :] = level
    frame = np.clip(img, 0, 255).astype(np.uint8)
    for _ in range(int(rng.integers(0, 40))):
        colour = tuple(int(c) for c in rng.choice([0, 255], 3) if rng.random() < 0.3) or tuple(
            int(c) for c in rng.integers(0, 256, 3)
        )
        if len(colour) != 3:
            colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        frame = disc(frame, rng.uniform(0, 640), rng.uniform(0, 480), rng.uniform(8, 90), colour)
    gain = float(rng.uniform(0.3, 3.0))
    frame = np.clip(frame.astype(np.float32) * gain, 0, 255).astype(np.uint8)
    return cv2.GaussianBlur(frame, (0, 0), float(rng.uniform(0.6, 1.5)))


def passing(seed: int, frames: int = 4) -> list[np.ndarray]:
    """One busy scene over a few frames, the belt moving it along."""
    scene = busy_frame(seed)
    return [np.roll(scene, 9 * k, axis=1) for k in range(frames)]


def test_busy_legitimate_frames_are_never_rejected():
    rejected = []
    for seed in range(150):
        check = FrameCheck()
        rejected += [(seed, k, d) for k, f in enumerate(passing(seed)) if (d := check.defect(f))]
    assert rejected == []


@pytest.mark.parametrize(
    ("defect", "make"),
    [
        ("uniform", lambda f: np.zeros_like(f)),
        ("uniform", lambda f: np.full_like(f, 140)),
        ("torn", lambda f: np.concatenate([f[:200], np.full_like(f[200:], 128)])),
        (
            "garbled",
            lambda f: np.random.default_rng(1).integers(0, 256, f.shape, dtype=np.uint8),
        ),
    ],
)
def test_frames_that_are_no_picture_are_named(defect, make):
    check = FrameCheck()
    before, after = passing(7, 2)
    assert check.defect(before) is None
    assert check.defect(make(after)) == defect


def test_a_video_source_skips_and_counts_what_is_no_picture(tmp_path):
    good = [busy_frame(s) for s in range(12)]
    frames = list(good)
    frames[3] = np.zeros_like(good[3])  # black
    frames[8] = np.concatenate([good[8][:150], np.full_like(good[8][150:], 128)])  # torn
    path = tmp_path / "a.mp4"
    write_video(path, frames)
    src = VideoFileSource(str(path), 30.0)
    got = list(src)
    # The index keeps counting through skipped frames: the clock does not move.
    assert [f.index for f in got] == [i for i in range(12) if i not in (3, 8)]
    assert src.stats.rejected_by == {"uniform": 1, "torn": 1}
    assert src.stats.rejected == 2 and src.stats.delivered == 10


def test_a_decode_failure_and_a_black_frame_are_rejected_and_counted(tmp_path):
    frames = [disc(belt(i), 100 + 40 * i, 240, 30) for i in range(5)]
    frames[1] = np.zeros_like(frames[1])
    for i, f in enumerate(frames):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), f)
    (tmp_path / "003.png").write_bytes(b"not a png")
    src = ImageFolderSource(str(tmp_path), 30.0)
    got = list(src)
    assert [f.index for f in got] == [0, 2, 4]
    assert src.stats.corrupt == 1  # could not be decoded
    assert src.stats.rejected_by == {"uniform": 1}  # decoded, but black
