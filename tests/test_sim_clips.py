"""Rendered clips: the videos, the truth file, and whether they agree with each other.

Two short clips are rendered once for the module: a plain one and one with every hard case on.
"""

import json
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest

from daemon.sim.scenario import SimOptions, plan, simulate

SEED = 11
SECONDS = 9.0


def _task_with_a_removal(seed: int, **kw) -> int:
    # The kind of the first object that reaches the posterior view inside the clip, so the clip is
    # certain to show a removal (the tests below check that they are not vacuous).
    p = plan(SimOptions(minutes=SECONDS / 60, seed=seed, **kw))
    first = min(p.objects, key=lambda o: o.u_px)
    return first.look.kind


def _render(tmp_path_factory, name: str, **kw) -> tuple[Path, dict, SimOptions]:
    out = tmp_path_factory.mktemp(name)
    opts = SimOptions(minutes=SECONDS / 60, seed=SEED, task=_task_with_a_removal(SEED, **kw), **kw)
    summary = simulate(out, opts)
    truth = json.loads((out / "truth.json").read_text())
    truth["_summary"] = summary
    return out, truth, opts


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    return _render(tmp_path_factory, "plain", worker_error=0.0)


@pytest.fixture(scope="module")
def hard(tmp_path_factory):
    return _render(tmp_path_factory, "hard", lighting=True, speed_changes=True, touching=True,
                   dropped_frames=True, worker_error=0.0)


def _each_frame(path: Path):
    """Decode a clip frame by frame (holding a whole clip would take hundreds of MB)."""
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened(), path
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                return
            yield frame
    finally:
        cap.release()


def _frames(path: Path, wanted) -> dict[int, np.ndarray]:
    wanted = set(wanted)
    return {i: f for i, f in enumerate(_each_frame(path)) if i in wanted}


def test_videos_open_with_the_contract_size_rate_and_frame_count(plain, hard):
    for out, truth, opts in (plain, hard):
        for cam in ("anterior", "posterior"):
            cap = cv2.VideoCapture(str(out / f"{cam}.mp4"))
            assert cap.isOpened()
            assert int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) == 640
            assert int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == 480
            assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(30.0)
            cap.release()
            n = sum(1 for _ in _each_frame(out / f"{cam}.mp4"))
            assert n == len(truth["frame_ticks"][cam])
            if opts.dropped_frames:
                assert n < SECONDS * 30
            else:
                assert n == SECONDS * 30 == truth["ticks"]


def test_scene_toml_has_the_contract_keys(plain):
    out, _, _ = plain
    scene = tomllib.loads((out / "scene.toml").read_text())
    assert scene["belt"] == {"speed_cm_s": 50.0, "direction": "+x"}
    cams = scene["cameras"]
    assert (cams["fps"], cams["distance_cm"], cams["px_per_cm"]) == (30.0, 90.0, 12.0)
    for cam in ("anterior", "posterior"):
        assert cams[cam]["source"] == f"{cam}.mp4"
        x0, y0, x1, y1 = cams[cam]["roi"]
        assert 0 <= x0 < x1 <= 640 and 0 <= y0 < y1 <= 480 and y1 - y0 >= 300


def test_truth_frames_are_in_the_image_and_in_the_video(plain, hard):
    for _, truth, _ in (plain, hard):
        assert truth["fps"] == 30.0
        assert truth["objects"]
        for o in truth["objects"]:
            assert {"id", "kind", "target", "removed", "frames"} <= set(o)
            for cam, rows in o["frames"].items():
                n = len(truth["frame_ticks"][cam])
                idx = [r[0] for r in rows]
                assert idx == sorted(set(idx))
                for frame, cx, cy, radius in rows:
                    assert 0 <= frame < n
                    # Listed while any part is in view: the circle reaches into the image.
                    assert -radius < cx < 640 + radius and -radius < cy < 480 + radius
                    assert 22 <= radius <= 70


def _passes_posterior(o: dict, truth: dict) -> bool:
    """The object crossed the whole posterior view within the clip (if still on the belt)."""
    travel = np.array(truth["belt"]["travel_cm"])
    t_worker = o["t_worker"]
    if t_worker is None:
        return False
    tick = int(round(t_worker * truth["fps"]))
    # From the worker (45 cm) to beyond the posterior view's far edge (90 + 26.7 cm).
    return travel[-1] - travel[tick] > 90 + 320 / 12 - 45 + 1


def test_removed_objects_never_reach_the_posterior_view_and_kept_ones_do(plain, hard):
    for _, truth, _ in (plain, hard):
        removed = [o for o in truth["objects"] if o["removed"]]
        kept = [o for o in truth["objects"] if not o["removed"] and _passes_posterior(o, truth)]
        assert any(_passes_posterior(o, truth) for o in removed)  # not vacuous
        assert kept
        assert all(not o["frames"]["posterior"] for o in removed)
        assert all(o["frames"]["posterior"] for o in kept)
        # A perfect worker (worker_error=0) removes exactly the targets.
        assert all(o["removed"] == o["target"] for o in truth["objects"])


def test_objects_advance_with_the_belt_at_nominal_speed(plain):
    _, truth, _ = plain
    for o in truth["objects"]:
        rows = o["frames"]["anterior"]
        steps = {round(b[1] - a[1]) for a, b in zip(rows, rows[1:], strict=False)}
        assert steps <= {20}, steps  # 50 cm/s * 12 px/cm / 30 fps
        assert len({r[2] for r in rows}) == 1  # no lateral drift in view


def _saturated_near(frame: np.ndarray, cx: float, cy: float, r: float) -> float:
    """Fraction of strongly coloured pixels within half the radius: produce, not grey belt."""
    hsv = cv2.cvtColor(frame, cv2.COLOR_BGR2HSV)
    ys, xs = np.mgrid[0:480, 0:640]
    near = (xs - cx) ** 2 + (ys - cy) ** 2 <= (0.5 * r) ** 2
    return float((hsv[..., 1][near] > 90).mean())


def test_objects_are_drawn_where_truth_says(plain):
    out, truth, _ = plain
    checked = 0
    for cam in ("anterior", "posterior"):
        # Rows whose centre is in the image: the colour is sampled round the centre.
        rows = {o["id"]: [r for r in o["frames"][cam] if 0 <= r[1] < 640 and 0 <= r[2] < 480]
                for o in truth["objects"]}
        samples = [(oid, row) for oid, rs in rows.items() for row in rs[:: max(1, len(rs) // 3)]]
        frames = _frames(out / f"{cam}.mp4", [row[0] for _, row in samples] + [0])
        for oid, (frame, cx, cy, radius) in samples:
            assert _saturated_near(frames[frame], cx, cy, radius) > 0.2, (oid, cam, frame)
            checked += 1
    assert checked > 20
    # And where truth lists nothing, the belt is grey: the first frames show an empty belt.
    first = _frames(out / "anterior.mp4", [0])[0]
    assert (cv2.cvtColor(first, cv2.COLOR_BGR2HSV)[60:420, :, 1] > 90).mean() < 0.01


def test_lighting_changes_brightness_with_the_gain_in_truth(plain, hard):
    for (out, truth, opts) in (plain, hard):
        ticks = truth["frame_ticks"]["anterior"]
        bad = {c["frame"] for c in truth["corrupt_frames"]["anterior"]}
        belt_median = [float(np.median(f[60:420:4, ::4, 1]))
                       for f in _each_frame(out / "anterior.mp4")]
        keep = [i for i in range(len(belt_median)) if i not in bad]
        belt = np.array([belt_median[i] for i in keep])
        if opts.lighting:
            gain = np.array([truth["gain"]["anterior"][ticks[i]] for i in keep])
            assert belt.max() / belt.min() > 1.15
            assert np.corrcoef(belt, gain)[0, 1] > 0.9
        else:
            assert truth["gain"] is None
            assert belt.max() - belt.min() <= 3


def test_speed_changes_include_a_stop_where_nothing_moves(hard):
    out, truth, _ = hard
    assert truth["belt"]["stops"]
    travel = np.array(truth["belt"]["travel_cm"])
    still_ticks = np.nonzero(np.diff(travel) == 0)[0]
    assert len(still_ticks) >= 30
    # Objects in view during the stop keep their place, frame after frame.
    still = 0
    for o in truth["objects"]:
        rows = o["frames"]["anterior"]
        still += sum(1 for a, b in zip(rows, rows[1:], strict=False) if a[1:3] == b[1:3])
    assert still >= 10
    # ... and the video agrees: two consecutive frames in the stop differ only by sensor noise.
    ticks = truth["frame_ticks"]["anterior"]
    bad = {c["frame"] for c in truth["corrupt_frames"]["anterior"]}
    pairs = [i for i in range(len(ticks) - 1)
             if travel[ticks[i]] == travel[ticks[i + 1]] and not {i, i + 1} & bad]
    assert pairs
    i = pairs[len(pairs) // 2]
    frames = _frames(out / "anterior.mp4", [i, i + 1, 1, 2])
    diff = cv2.absdiff(frames[i], frames[i + 1]).astype(np.float32)
    moving = cv2.absdiff(frames[1], frames[2]).astype(np.float32)
    assert np.percentile(diff, 99) < 0.5 * np.percentile(moving, 99.9)


def test_dropped_frames_skip_ticks_and_corrupt_frames_look_corrupt(hard):
    out, truth, _ = hard
    for cam in ("anterior", "posterior"):
        ticks = truth["frame_ticks"][cam]
        assert len(ticks) < truth["ticks"]
        assert max(np.diff(ticks)) >= 2
        corrupt = truth["corrupt_frames"][cam]
        frames = _frames(out / f"{cam}.mp4", [c["frame"] for c in corrupt])
        assert corrupt
        listed = {c["frame"] for c in corrupt}
        for c in corrupt:
            img = frames[c["frame"]]
            if c["kind"] == "black":
                assert img.mean() < 5
            elif c["kind"] == "noise":
                assert img.std() > 50
            else:
                assert np.abs(img[c["valid_rows"] + 8 :].astype(int) - 128).mean() < 5
        for o in truth["objects"]:
            for frame, _, cy, _ in o["frames"][cam]:
                c = next((c for c in corrupt if c["frame"] == frame), None)
                assert frame not in listed or (c is not None and cy < c["valid_rows"])


def test_dropped_frames_are_knowable_from_the_timestamps_the_scene_names(plain, hard):
    from daemon.config import load_config
    from daemon.sources.source import open_source

    out, truth, opts = hard
    cfg = load_config(out / "scene.toml")
    for cam in ("anterior", "posterior"):
        src = open_source(cfg.resolve_source(f"{cam}.mp4"), opts.fps, cfg.timestamps_of(cam))
        stamps = {f.index: f.t for f in src}
        src.close()
        ticks = truth["frame_ticks"][cam]
        # Every frame in the file is stamped with its tick; corrupt ones the source skipped
        # (counted) are simply absent.
        assert len(stamps) + src.stats.rejected + src.stats.corrupt == len(ticks)
        assert all(t == pytest.approx(ticks[i] / opts.fps, abs=1e-6) for i, t in stamps.items())
    plain_out = plain[0]
    assert "timestamps" not in (plain_out / "scene.toml").read_text()
    assert not list(plain_out.glob("*.timestamps.txt"))


def test_touching_mode_writes_groups(hard):
    _, truth, _ = hard
    groups: dict[int, int] = {}
    for o in truth["objects"]:
        if o["touching_group"] is not None:
            groups[o["touching_group"]] = groups.get(o["touching_group"], 0) + 1
    assert groups and set(groups.values()) <= {2, 3}


def test_summary_counts_what_the_truth_says(plain):
    _, truth, _ = plain
    s = truth["_summary"]
    assert s.objects == sum(1 for o in truth["objects"] if o["frames"]["anterior"])
    assert s.frames == SECONDS * 30 and s.frames_written == {"anterior": 270, "posterior": 270}
    assert 1 <= s.removed <= s.objects
    assert s.seconds > 0 and s.realtime_factor > 0
