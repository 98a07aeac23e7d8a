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


def test_a_timestamps_file_gives_each_frame_its_stamp_gaps_included(tmp_path):
    p = tmp_path / "a.mp4"
    write_video(p, frames(6))
    stamps = tmp_path / "a.timestamps.txt"
    # mkvmerge's v2 format: the camera lost the frames of 66.7 and 133.3 ms.
    stamps.write_text("# timestamp format v2\n0\n33.333\n100\n166.667\n200\n233.333\n")
    got = [f.t for f in open_source(str(p), 30.0, str(stamps))]
    assert got == pytest.approx([0.0, 1 / 30, 3 / 30, 5 / 30, 6 / 30, 7 / 30], abs=1e-6)
    folder = tmp_path / "imgs"
    folder.mkdir()
    for i, f in enumerate(frames(6)):
        cv2.imwrite(str(folder / f"{i:03d}.png"), f)
    assert [f.t for f in ImageFolderSource(str(folder), 30.0, str(stamps))] == pytest.approx(got)


@pytest.mark.parametrize(
    "text, message",
    [
        ("0\n33\n", "holds 2 timestamps, but .*a.mp4 has more frames"),
        ("0\n33\n33\n", ":3: '33' does not come after the stamp before it"),
        ("0\nabc\n", ":2: 'abc' is not a time in milliseconds"),
        ("# nothing\n", "holds no timestamps"),
    ],
)
def test_bad_timestamps_files_are_named(tmp_path, text, message):
    p = tmp_path / "a.mp4"
    write_video(p, frames(4))
    stamps = tmp_path / "a.timestamps.txt"
    stamps.write_text(text)
    with pytest.raises(SourceError, match=message):
        list(open_source(str(p), 30.0, str(stamps)))
    with pytest.raises(SourceError, match="nope.txt: timestamps file not found"):
        open_source(str(p), 30.0, str(tmp_path / "nope.txt"))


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
