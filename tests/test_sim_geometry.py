"""Belt geometry: every degree of freedom of the scene reaches the video, scene.toml and truth.

Short clips (1-2 s of belt); each test renders what it checks and reads back the real files.
"""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import cv2
import numpy as np
import pytest

from daemon.config import load_config
from daemon.sim.geometry import Geometry
from daemon.sim.scenario import SimOptions, plan, simulate

SECONDS = 1.5


def _clip(tmp_path: Path, name: str, **kw) -> tuple[Path, dict, dict]:
    out = tmp_path / name
    opts = SimOptions(minutes=kw.pop("seconds", SECONDS) / 60, seed=kw.pop("seed", 3), **kw)
    simulate(out, opts)
    truth = json.loads((out / "truth.json").read_text())
    scene = tomllib.loads((out / "scene.toml").read_text())
    return out, truth, scene


def _frames(path: Path) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        out.append(f)
    cap.release()
    return out


def test_every_option_is_written_into_scene_toml_truth_and_the_video(tmp_path):
    out, truth, scene = _clip(tmp_path, "other", direction="-x", fps=25.0, px_per_cm=7.0,
                              distance_cm=120.0, width=480, height=360, belt_width_cm=25.0,
                              speed_cm_s=40.0)
    assert scene["belt"] == {"speed_cm_s": 40.0, "direction": "-x"}
    cams = scene["cameras"]
    assert (cams["fps"], cams["distance_cm"], cams["px_per_cm"]) == (25.0, 120.0, 7.0)
    belt_px = round(25.0 * 7.0)
    assert cams["anterior"]["roi"] == [0, (360 - belt_px) // 2, 480, (360 - belt_px) // 2 + belt_px]
    # The project's own config reader takes it as it is.
    cfg = load_config(out / "scene.toml")
    assert cfg.belt.direction == "-x" and cfg.cameras.px_per_cm == 7.0
    assert truth["fps"] == 25.0 and truth["ticks"] == round(SECONDS * 25)
    assert truth["geometry"]["roi"] == cams["anterior"]["roi"]
    for cam in ("anterior", "posterior"):
        cap = cv2.VideoCapture(str(out / f"{cam}.mp4"))
        assert (cap.get(cv2.CAP_PROP_FRAME_WIDTH), cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) == (480, 360)
        assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(25.0)
        cap.release()
        assert len(_frames(out / f"{cam}.mp4")) == round(SECONDS * 25)


@pytest.mark.parametrize("direction, axis, sign", [("+x", 0, 1), ("-x", 0, -1), ("+y", 1, 1),
                                                   ("-y", 1, -1)])
def test_objects_travel_the_way_the_belt_runs(tmp_path, direction, axis, sign):
    _, truth, scene = _clip(tmp_path, direction, direction=direction, seconds=2.0)
    assert scene["belt"]["direction"] == direction
    step = 50.0 * 12.0 / 30.0  # px per frame
    tracks = [o["frames"]["anterior"] for o in truth["objects"]
              if len(o["frames"]["anterior"]) > 3 and not o["rolling"]]
    assert tracks
    for rows in tracks:
        a = np.array(rows)
        along, across = a[:, 1 + axis], a[:, 2 - axis]
        # Along the belt: exactly the belt's travel per frame, in the belt's direction.
        assert np.allclose(np.diff(along) * sign, step, atol=1.0), (direction, a[:5])
        assert np.ptp(across) == 0.0  # nothing moves across a belt by itself


def test_px_per_cm_scales_objects_and_their_speed(tmp_path):
    _, small, _ = _clip(tmp_path, "small", px_per_cm=6.0, distance_cm=140.0)
    _, large, _ = _clip(tmp_path, "large", px_per_cm=12.0, distance_cm=140.0)
    by_id = {o["id"]: o for o in large["objects"]}
    pairs = [(o, by_id[o["id"]]) for o in small["objects"] if o["id"] in by_id
             and o["frames"]["anterior"] and by_id[o["id"]]["frames"]["anterior"]]
    assert pairs
    for s, lg in pairs:
        assert s["kind"] == lg["kind"]
        # Same object at half the scale: half the radius (rounded to 0.1 px, +0.5 px pixel edge).
        rs, rl = s["frames"]["anterior"][0][3], lg["frames"]["anterior"][0][3]
        assert (rs - 0.5) / (rl - 0.5) == pytest.approx(0.5, abs=0.03)
    for truth, ppc in ((small, 6.0), (large, 12.0)):
        rows = np.array(max((o["frames"]["anterior"] for o in truth["objects"]), key=len))
        assert np.median(np.diff(rows[:, 1])) == pytest.approx(50.0 * ppc / 30.0, abs=1.0)


def test_fps_sets_the_frame_count_and_the_step_per_frame(tmp_path):
    for fps in (15.0, 60.0):
        out, truth, _ = _clip(tmp_path, f"fps{fps:g}", fps=fps, seconds=2.0)
        assert truth["ticks"] == round(2.0 * fps) == len(_frames(out / "anterior.mp4"))
        rows = np.array(max((o["frames"]["anterior"] for o in truth["objects"]), key=len))
        assert np.median(np.diff(rows[:, 1])) == pytest.approx(50.0 * 12.0 / fps, abs=1.0)


def test_slow_belt_at_90_fps(tmp_path):
    out, truth, scene = _clip(tmp_path, "slow", style="slow-large", fps=90.0, speed_cm_s=7.0,
                              seconds=4.0, truth_edges=True, task=11)
    assert scene["cameras"]["fps"] == 90.0 and scene["belt"]["speed_cm_s"] == 7.0
    assert truth["ticks"] == 360
    rows = np.array(max((o["frames"]["anterior"] for o in truth["objects"]), key=len))
    assert np.median(np.diff(rows[:, 1])) == pytest.approx(7.0 * 12.0 / 90.0, abs=0.1)
    assert {o["kind_name"] for o in truth["objects"]} <= {"part", "cucumber", "potato"}


def test_distance_sets_when_objects_reach_the_posterior_view(tmp_path):
    for distance in (90.0, 130.0):
        _, truth, _ = _clip(tmp_path, f"d{distance:g}", distance_cm=distance, seconds=4.0,
                            worker_error=0.0, task=1)
        o = next(o for o in truth["objects"] if o["frames"]["posterior"] and
                 o["frames"]["anterior"] and not o["nudged"])
        # The same image column is reached distance / speed seconds later in the posterior view.
        a = {round(r[1]): r[0] for r in o["frames"]["anterior"]}
        p = {round(r[1]): r[0] for r in o["frames"]["posterior"]}
        col = next(c for c in a if c in p)
        assert (p[col] - a[col]) / 30.0 == pytest.approx(distance / 50.0, abs=1 / 30)


def _empty_belt(opts: SimOptions, ticks: int) -> list[np.ndarray]:
    """The same clip's anterior frames with nothing on the belt: the same belt strip, light and
    noise streams as simulate() uses, and a scene without objects."""
    from daemon.sim import scenario
    from daemon.sim.render import CameraRenderer, Scene
    from daemon.sim.surface import BeltStrip

    p = plan(opts)
    style = opts.look()
    belt = BeltStrip(p.geometry, scenario._rng(opts.seed, scenario._BELT), style.belt)
    scene = Scene(p.geometry, [], {}, belt, style.shading, style.max_radius_cm())
    cam = CameraRenderer("anterior", scene,
                         scenario._rng(opts.seed, scenario._CAMERA["anterior"]), style)
    out = []
    for k in range(ticks):
        moved = float(p.travel_px[k] - p.travel_px[k - 1]) if k else 0.0
        out.append(cam.render(int(p.travel_px[k]), 1.0, moved)[0].copy())
    return out


ROUND = {"tomato", "orange", "plum", "potato", "pepper", "part"}


@pytest.mark.parametrize("kw", [
    dict(direction="-y"),
    dict(direction="+y", style="marked-light"),
    dict(direction="-x", style="slow-large", speed_cm_s=25.0, task=11),
    dict(style="random", style_seed=3, px_per_cm=9.0, distance_cm=110.0, task=1),
], ids=["-y", "+y marked-light", "-x slow-large", "random 3"])
def test_truth_centres_lie_on_the_rendered_objects(tmp_path, kw):
    out, truth, scene = _clip(tmp_path, "c", seconds=2.5, **kw)
    frames = _frames(out / "anterior.mp4")
    empty = _empty_belt(SimOptions(minutes=2.5 / 60, seed=3, **kw), len(frames))
    h, w = frames[0].shape[:2]
    checked = 0
    for o in truth["objects"]:
        if o["kind_name"] not in ROUND:  # a bent object's circle centre may lie off its body
            continue
        for frame, cx, cy, r in o["frames"]["anterior"][::5]:
            if not (r <= cx < w - r and r <= cy < h - r):
                continue  # wholly visible objects: their centre pixel is body for sure
            x, y = int(round(cx)), int(round(cy))
            seen = frames[frame][y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3).mean(axis=0)
            belt = empty[frame][y - 1 : y + 2, x - 1 : x + 2].reshape(-1, 3).mean(axis=0)
            # What the video shows at the truth centre is not the belt that lies there.
            assert np.abs(seen - belt).max() >= 15, (o["id"], o["kind_name"], frame, cx, cy,
                                                     seen, belt)
            checked += 1
    assert checked >= 3


def test_truth_edges_list_partly_visible_objects(tmp_path):
    _, centre, _ = _clip(tmp_path, "centre", seconds=2.0, truth_edges=False)
    _, edges, _ = _clip(tmp_path, "edges", seconds=2.0)
    def rows(t):
        return {(o["id"], r[0]): r for o in t["objects"] for r in o["frames"]["anterior"]}
    c, e = rows(centre), rows(edges)
    assert set(c) < set(e)  # the same centre-in-view rows, and more
    assert all(c[k] == e[k] for k in c)
    extra = [e[k] for k in set(e) - set(c)]
    # The extra rows are objects whose centre is outside but whose body reaches into the image.
    assert all((x < 0 or x >= 640) and (x + r > 0 and x - r < 640) for _, x, _, r in extra)


def test_impossible_geometries_are_refused_with_the_reason():
    with pytest.raises(ValueError, match="distance_cm 60 is too short.*need distance_cm >="):
        plan(SimOptions(minutes=0.05, distance_cm=60.0))
    with pytest.raises(ValueError, match="direction must be one of"):
        plan(SimOptions(minutes=0.05, direction="x"))
    with pytest.raises(ValueError, match="belt_width_cm"):
        plan(SimOptions(minutes=0.05, belt_width_cm=3.0))
    with pytest.raises(ValueError, match="frame size"):
        plan(SimOptions(minutes=0.05, width=8))
    with pytest.raises(ValueError, match="style must be one of"):
        plan(SimOptions(minutes=0.05, style="glossy"))
    with pytest.raises(ValueError, match="style seed"):
        plan(SimOptions(minutes=0.05, style="random"))


def test_canvas_to_image_maps_points_as_it_maps_pixels():
    canvas = np.zeros((5, 7, 3), np.uint8)  # 7 along, 5 across
    canvas[1, 2] = 255
    for d, size in (("+x", (7, 5)), ("-x", (7, 5)), ("+y", (5, 7)), ("-y", (5, 7))):
        g = Geometry(width=size[0], height=size[1], direction=d)
        img = g.to_image(canvas)
        assert img.shape[:2] == (size[1], size[0])
        x, y = g.point_to_image(2, 1)
        assert img[int(y), int(x)].max() == 255, d


def test_cli_writes_the_geometry_and_refuses_bad_values(tmp_path):
    def vegbot(*args):
        return subprocess.run([sys.executable, "-m", "daemon", "simulate", *args],
                              capture_output=True, text=True, timeout=300)
    ok = vegbot("--out", str(tmp_path / "cli"), "--minutes", "0.02", "--direction", "+y",
                "--fps", "25", "--px-per-cm", "8", "--distance-cm", "130", "--frame-size",
                "320x480", "--belt-width-cm", "35", "--belt-colour", "#c8b496")
    assert ok.returncode == 0, ok.stderr
    scene = tomllib.loads((tmp_path / "cli" / "scene.toml").read_text())
    assert scene["belt"]["direction"] == "+y" and scene["cameras"]["px_per_cm"] == 8.0
    assert "+y, 50 cm/s, 8 px/cm" in ok.stdout
    bad = vegbot("--out", str(tmp_path / "bad"), "--frame-size", "640by480")
    assert bad.returncode == 64 and "--frame-size: not WxH" in bad.stderr
    short = vegbot("--out", str(tmp_path / "short"), "--distance-cm", "50")
    assert short.returncode == 64
    lines = short.stderr.strip().splitlines()
    assert len(lines) == 1 and "distance_cm 50 is too short" in lines[0]
