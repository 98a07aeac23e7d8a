"""The bruise task (task 0): which objects are bruised, what a bruise looks like, and that the
detector still sees a bruised object as one object."""

import json
import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

import daemon.sim.bruise as bruise_mod
from daemon.cli.simulate import report
from daemon.config import load_config
from daemon.evaluate.score import score
from daemon.evaluate.truth import Truth, TruthObject, load_truth
from daemon.sim.bruise import AREA_RANGE, Bruise
from daemon.sim.kinds import KIND_NAMES, PAPER_KINDS, bruise_map, make_sprite, random_look, rotated
from daemon.sim.scenario import SimOptions, SimSummary, plan, simulate
from daemon.vision.detect import Detector

PPC = 12.0
GREY = np.array([0.114, 0.587, 0.299], np.float32)


def _looks(n_per_kind: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for kind in KIND_NAMES:
        for _ in range(n_per_kind):
            look = random_look(kind, rng)
            area = float(rng.uniform(*AREA_RANGE))
            yield look, replace(look, bruise=Bruise(int(rng.integers(0, 2**31 - 1)), area))


def _first_seed_with_an_early_bruise(seconds: float) -> int:
    for seed in range(100):
        p = plan(SimOptions(minutes=seconds / 60, seed=seed, task=0))
        first = sorted(p.objects, key=lambda o: o.u_px)[:3]
        if any(o.look.bruise is not None for o in first):
            return seed
    raise AssertionError("no seed with an early bruise")


def test_task_0_renders_and_the_worker_takes_the_bruised(tmp_path):
    seconds = 6.0
    seed = _first_seed_with_an_early_bruise(seconds)
    opts = SimOptions(minutes=seconds / 60, seed=seed, task=0, worker_error=0.0)
    summary = simulate(tmp_path, opts)
    truth = json.loads((tmp_path / "truth.json").read_text())
    objects = truth["objects"]
    assert any(o["bruised"] for o in objects) and not all(o["bruised"] for o in objects)
    for o in objects:
        assert o["target"] == o["bruised"] == o["removed"]  # a perfect worker
        assert (o["bruise_area"] is not None) == o["bruised"]
        if o["bruised"]:
            assert AREA_RANGE[0] <= o["bruise_area"] <= AREA_RANGE[1]
            assert not o["frames"]["posterior"]
    assert summary.targets == sum(1 for o in objects if o["bruised"])
    # The contract's reader takes the file as it is: target is the bruise.
    parsed = load_truth(tmp_path / "truth.json")
    assert [o.target for o in parsed.objects] == [o["bruised"] for o in objects]
    text = report(tmp_path, opts, summary)
    assert "task:      remove bruised objects" in text and "bruised)" in text


def test_about_one_in_seven_objects_is_bruised_with_areas_spread_over_3_to_10_percent():
    p = plan(SimOptions(minutes=30, seed=3, task=0))
    bruises = [o.look.bruise for o in p.objects]
    areas = np.array([b.area for b in bruises if b is not None])
    assert len(bruises) > 2000
    assert 0.12 <= len(areas) / len(bruises) <= 0.165
    assert AREA_RANGE[0] <= areas.min() and areas.max() <= AREA_RANGE[1]
    assert abs(areas.mean() - 0.065) < 0.006  # uniform over the range
    assert (areas < 0.045).any() and (areas > 0.085).any()
    # Every kind gets bruised; the worker's targets are exactly the bruised objects.
    assert {o.look.kind for o in p.objects if o.look.bruise is not None} == set(PAPER_KINDS)
    assert all(p.outcomes[o.id].target == (o.look.bruise is not None) for o in p.objects)


def test_other_tasks_have_no_bruises_and_the_same_belt():
    bruised = plan(SimOptions(minutes=2, seed=8, task=0))
    kind_task = plan(SimOptions(minutes=2, seed=8, task=3))
    assert all(o.look.bruise is None for o in kind_task.objects)
    # The bruises come from their own stream: the same produce arrives in the same places.
    assert [replace(o, look=replace(o.look, bruise=None)) for o in bruised.objects] == \
        kind_task.objects
    with pytest.raises(ValueError, match="0 .bruised objects. or a kind 1..12"):
        plan(SimOptions(task=13))


def _on_sprite(canvas: np.ndarray, sprite) -> np.ndarray:
    """A drawing-canvas image cut to the sprite's crop (its anchor is the canvas centre)."""
    c = canvas.shape[0] // 2
    x0, y0 = c - sprite.anchor[0], c - sprite.anchor[1]
    h, w = sprite.mask.shape
    return canvas[y0 : y0 + h, x0 : x0 + w]


def test_bruise_covers_its_drawn_area_of_the_body_and_darkens_that_much_of_the_sprite():
    for clean, look in _looks(3):
        assert look.bruise is not None
        name = KIND_NAMES[look.kind]
        cover, mask = bruise_map(look, PPC)
        covered = float((cover * mask).sum() / mask.sum())
        assert covered == pytest.approx(look.bruise.area, abs=0.002)
        assert cover[mask < 0.5].max() == 0.0  # only on the body, never past its outline
        # Measured on the rendered sprites: the pixels the bruise made clearly darker.
        a, b = make_sprite(clean, PPC), make_sprite(look, PPC)
        assert np.array_equal(a.mask, b.mask) and np.array_equal(a.alpha, b.alpha)
        lum_a, lum_b = a.premul @ GREY, b.premul @ GREY
        darker = (lum_b < 0.85 * lum_a) & a.mask
        frac = darker.sum() / a.mask.sum()
        assert 0.6 * look.bruise.area <= frac <= 1.3 * look.bruise.area, (name, frac)
        assert (lum_b <= lum_a + 1.0).all()  # a bruise only darkens
        # Plainly visible on every kind: the bruise's core is at most 4/5 as bright as the skin
        # was there, and well away from the belt's grey (so it stays foreground).
        core = (_on_sprite(cover, b) > 0.9) & b.mask
        assert core.any(), name
        assert lum_b[core].mean() < 0.8 * lum_a[core].mean(), name
        belt = np.array([64, 68, 66], np.float32)
        assert np.linalg.norm(b.premul[core].mean(axis=0) - belt) > 25, name


def test_clean_objects_are_drawn_as_before():
    for clean, bruised in _looks(1, seed=4):
        a = make_sprite(clean, PPC)
        b = make_sprite(replace(bruised, bruise=None), PPC)
        assert np.array_equal(a.premul, b.premul) and np.array_equal(a.alpha, b.alpha)


def _object_frame_moments(look) -> tuple[float, float, float]:
    """Bruise area and centroid in the object's own (u, v) frame."""
    cover, _ = bruise_map(look, PPC)
    size = cover.shape[0]
    xs = np.arange(size) - size // 2
    gx, gy = np.meshgrid(xs, xs)
    ca, sa = math.cos(look.angle), math.sin(look.angle)
    u, v = ca * gx + sa * gy, -sa * gx + ca * gy
    total = float(cover.sum())
    return total, float((cover * u).sum() / total), float((cover * v).sum() / total)


def test_bruise_turns_with_the_object():
    for _, look in _looks(1, seed=5):
        a = _object_frame_moments(look)
        b = _object_frame_moments(rotated(look, 1.1))
        assert b[0] == pytest.approx(a[0], rel=0.03)
        assert math.hypot(a[1] - b[1], a[2] - b[2]) < 1.0  # same place on the object


def test_same_seed_same_bruises(tmp_path):
    opts = SimOptions(minutes=3 / 60, seed=2, task=0, lighting=True)
    simulate(tmp_path / "a", opts)
    simulate(tmp_path / "b", opts)
    first, second = (tmp_path / name / "truth.json" for name in ("a", "b"))
    assert first.read_bytes() == second.read_bytes()
    assert plan(opts).objects == plan(opts).objects


def test_task_1_truth_has_no_bruises(tmp_path):
    summary: SimSummary = simulate(tmp_path, SimOptions(minutes=3 / 60, seed=4, task=1))
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["objects"] and summary.objects
    assert all(o["bruised"] is False and o["bruise_area"] is None for o in truth["objects"])


def _in_view(rows, width: int = 640):
    return [r for r in rows if r[3] + 4 <= r[1] <= width - r[3] - 4]


def _on(circles: list[tuple[float, float, float]], e: dict) -> bool:
    return any(math.hypot(e["cx"] - x, e["cy"] - y) <= r for x, y, r in circles)


def _detect(folder: Path) -> list[dict]:
    cfg = load_config(folder / "scene.toml")
    events = []
    for cam in ("anterior", "posterior"):
        c = getattr(cfg.cameras, cam)
        det = Detector(cfg.detect, (640, 480), c.roi, cfg.cameras.px_per_cm)
        cap = cv2.VideoCapture(str(folder / f"{cam}.mp4"))
        frame = 0
        while True:
            ok, image = cap.read()
            if not ok:
                break
            for b in det.detect(image) or []:
                if not b.clipped:  # half out of view: not what this test is about
                    events.append({"type": "detection", "camera": cam, "frame": frame,
                                   "cx": b.cx, "cy": b.cy, "track": -1})
            frame += 1
        cap.release()
    return events


def test_bruised_objects_are_detected_as_one_object_each(tmp_path, monkeypatch):
    # Every object bruised, and a worker who misses them all so both views see them.
    monkeypatch.setattr(bruise_mod, "BRUISE_FRACTION", 1.0)
    simulate(tmp_path, SimOptions(minutes=9 / 60, seed=12, task=0, worker_error=1.0))
    events = _detect(tmp_path)
    truth = load_truth(tmp_path / "truth.json")
    assert len(truth.objects) >= 8
    raw = json.loads((tmp_path / "truth.json").read_text())
    assert all(o["bruised"] for o in raw["objects"])
    # Scored where whole objects are in view: rows of objects partly out of the image are left
    # out, and so are detections on them.
    whole = Truth(truth.fps, [TruthObject(o.id, o.kind, o.target, o.removed,
                                          {c: _in_view(r) for c, r in o.frames.items()})
                              for o in truth.objects])
    partial: dict[tuple[str, int], list[tuple[float, float, float]]] = {}
    for o in truth.objects:
        for cam, rows in o.frames.items():
            kept = set(_in_view(rows))
            for f, cx, cy, r in rows:
                if (f, cx, cy, r) not in kept:
                    partial.setdefault((cam, f), []).append((cx, cy, r))
    events = [e for e in events if not _on(partial.get((e["camera"], e["frame"]), []), e)]
    result = score(whole, events)
    for cam in ("anterior", "posterior"):
        assert result.detection[cam].objects > 100
        assert result.detection[cam].accuracy >= 0.98, (cam, result.detection[cam])
    # And none of them is cut in two: one detection within its circle in each frame.
    by_frame: dict[tuple[str, int], list[tuple[float, float]]] = {}
    for e in events:
        by_frame.setdefault((e["camera"], e["frame"]), []).append((e["cx"], e["cy"]))
    counts = [sum(1 for x, y in by_frame.get((cam, f), []) if math.hypot(x - cx, y - cy) <= r)
              for o in whole.objects for cam, rows in o.frames.items() for f, cx, cy, r in rows]
    assert sum(n == 1 for n in counts) / len(counts) >= 0.99
