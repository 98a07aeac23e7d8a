import cv2
import numpy as np
import pytest

from daemon.errors import SourceError
from daemon.sources.source import (
    ImageFolderSource,
    Prefetcher,
    V4L2Source,
    VideoFileSource,
    open_source,
)
from tests.synth import belt, disc, write_video


def frames(n):
    return [disc(belt(), 100 + 10 * i, 240, 30) for i in range(n)]


def test_video_frames_are_stamped_by_index_and_fps(tmp_path):
    p = tmp_path / "a.mp4"
    write_video(p, frames(20))
    src = open_source(str(p), 25.0)
    got = list(src)
    assert [f.index for f in got] == list(range(20))
    assert got[10].t == pytest.approx(0.4)
    assert src.stats.delivered == 20 and src.stats.corrupt == 0


def test_truncated_video_ends_cleanly(tmp_path):
    p = tmp_path / "a.mp4"
    write_video(p, frames(60))
    data = p.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])
    try:
        src = VideoFileSource(str(cut), 30.0)
    except SourceError as e:  # some containers keep their index at the end: unreadable at all
        assert "cut.mp4" in str(e)
        return
    got = list(src)
    assert 0 < len(got) < 60


def test_missing_unreadable_and_non_video_inputs(tmp_path):
    with pytest.raises(SourceError, match="nope.mp4: video file not found"):
        open_source(str(tmp_path / "nope.mp4"), 30.0)
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"not a video at all" * 100)
    with pytest.raises(SourceError, match="junk.mp4"):
        open_source(str(junk), 30.0)
    with pytest.raises(SourceError, match="/dev/video97: camera device not found"):
        V4L2Source("/dev/video97", 30.0)


def test_image_folder_skips_a_corrupt_image(tmp_path):
    for i, f in enumerate(frames(5)):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), f)
    (tmp_path / "002.png").write_bytes(b"broken")
    src = ImageFolderSource(str(tmp_path), 30.0)
    got = list(src)
    assert [f.index for f in got] == [0, 1, 3, 4]
    assert src.stats.corrupt == 1
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SourceError, match="holds no images"):
        ImageFolderSource(str(empty), 30.0)


def test_prefetcher_preserves_order_and_ends(tmp_path):
    p = tmp_path / "a.mp4"
    write_video(p, frames(30))
    feed = Prefetcher(open_source(str(p), 30.0), depth=2)
    idx = []
    while (f := feed.next()) is not None:
        idx.append(f.index)
        assert isinstance(f.image, np.ndarray)
    feed.close()
    assert idx == list(range(30))
