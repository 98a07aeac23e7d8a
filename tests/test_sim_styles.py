"""Looks: named and random styles, the held-out discipline, belt marks that travel with the belt,
new shapes, camera effects, and the worker's hands moving neighbours."""

import math
from dataclasses import replace

import numpy as np
import pytest

from daemon.sim.geometry import Geometry
from daemon.sim.kinds import KIND_NAMES, MAX_RADIUS_CM, PAPER_KINDS, make_shape, random_look
from daemon.sim.layout import lay_out
from daemon.sim.scenario import SimOptions, plan
from daemon.sim.style import (
    DEFAULT,
    HELD_OUT_SEEDS,
    HELD_OUT_STYLES,
    NAMED,
    TUNING_SEEDS,
    TUNING_STYLES,
    BeltLook,
    is_held_out,
    random_style,
    style_for,
)
from daemon.sim.surface import BeltStrip
from daemon.sim.worker import decide

G = Geometry()


def test_every_named_style_is_either_tuning_or_held_out():
    assert set(TUNING_STYLES) | set(HELD_OUT_STYLES) == set(NAMED)
    assert not set(TUNING_STYLES) & set(HELD_OUT_STYLES)
    assert not set(TUNING_SEEDS) & set(HELD_OUT_SEEDS)
    assert is_held_out("random", 1000) and not is_held_out("random", 999)
    assert all(is_held_out(n, None) for n in HELD_OUT_STYLES)
    assert style_for("default") == DEFAULT


def test_a_random_style_is_its_seed_alone():
    assert random_style(5) == random_style(5)
    looks = {random_style(s) for s in range(6)}
    assert len(looks) == 6
    # Randomised far beyond one look: belt brightness, texture, shading and camera all vary.
    styles = [random_style(s) for s in range(40)]
    assert np.ptp([sum(s.belt.colour) / 3 for s in styles]) > 100
    assert {s.belt.texture for s in styles} == {"rubber", "fabric", "cardboard", "pvc"}
    assert {s.shading.model for s in styles} == {"dome", "wrap", "flat"}
    assert any(s.camera.jpeg_quality for s in styles) and any(s.camera.motion_blur for s in styles)
    # ... and every one of them is a scene the default geometry can film.
    for s in styles:
        G.validate(s.max_radius_cm())


def test_the_style_does_not_change_when_or_where_produce_arrives():
    a = plan(SimOptions(minutes=0.5, seed=4))
    b = plan(SimOptions(minutes=0.5, seed=4, style="marked-light"))
    assert [(o.u_px, o.y_px, o.look) for o in a.objects] == [(o.u_px, o.y_px, o.look)
                                                             for o in b.objects]
    assert a.outcomes == b.outcomes


def test_slow_large_puts_large_white_parts_on_a_dark_belt():
    p = plan(SimOptions(minutes=3.0, seed=2, style="slow-large", fps=90.0, speed_cm_s=7.0,
                        task=11))
    kinds = [o.look.kind for o in p.objects]
    # White parts are the commonest kind (3 in 5 draws), among cucumbers and potatoes.
    assert set(kinds) == {11, 4, 6} and kinds.count(11) > max(kinds.count(4), kinds.count(6))
    radii = [make_shape(o.look, 12.0).radius / 12.0 for o in p.objects if o.look.kind == 11]
    assert min(radii) > 3.5  # large: 7 cm across and more
    belt = style_for("slow-large").belt
    assert sum(belt.colour) / 3 < 50  # dark


def test_marks_and_seams_are_part_of_the_belt_and_travel_with_it():
    look = style_for("marked-light").belt
    strip = BeltStrip(G, np.random.default_rng(1), look)
    plain = BeltStrip(G, np.random.default_rng(1), replace(look, marks=0))
    # The marks are real, strong paint: many pixels far from the plain belt.
    differs = np.abs(strip.window(0).astype(int) - plain.window(0).astype(int)).max(axis=2)
    whole = np.abs(strip._strip.astype(int) - plain._strip.astype(int)).max(axis=2)
    assert (whole > 40).sum() > 2000
    # Moving the belt by d columns moves every mark by d columns: a window is a slice of the loop.
    d = 37
    assert np.array_equal(strip.window(100 + d)[:, :-d], strip.window(100)[:, d:])
    assert differs.shape == (G.belt_y1 - G.belt_y0, G.width)


def test_the_loop_wraps_seamlessly():
    strip = BeltStrip(G, np.random.default_rng(3), style_for("marked-light").belt)
    assert np.array_equal(strip.window(strip.length), strip.window(0))


def test_each_new_shape_has_its_character():
    rng = np.random.default_rng(0)

    def elongation(kind):
        sh = make_shape(random_look(kind, rng), 12.0)
        ys, xs = np.nonzero(sh.mask)
        cov = np.cov(np.vstack([xs, ys]).astype(float))
        ev = np.linalg.eigvalsh(cov)
        return math.sqrt(ev[1] / ev[0]), sh

    for kind in (8, 12):  # carrot, courgette: long
        assert elongation(kind)[0] > 3.0, KIND_NAMES[kind]
    for kind in (11,):  # part: large and compact
        e, sh = elongation(kind)
        assert e < 2.0 and sh.radius > 4.0 * 12
    # Ginger and leaf are irregular: their outline is far from their convex hull.
    import cv2
    for kind in (9, 10):
        sh = make_shape(random_look(kind, rng), 12.0)
        cnt, _ = cv2.findContours(sh.mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                  cv2.CHAIN_APPROX_NONE)
        area, hull = cv2.contourArea(cnt[0]), cv2.contourArea(cv2.convexHull(cnt[0]))
        assert area / hull < 0.97, KIND_NAMES[kind]


def test_max_radius_table_holds():
    rng = np.random.default_rng(9)
    for kind in KIND_NAMES:
        for _ in range(20):
            look = replace(random_look(kind, rng), scale=1.0)
            assert make_shape(look, 12.0).radius / 12.0 <= MAX_RADIUS_CM[kind] + 0.05


def test_default_style_draws_only_the_paper_kinds():
    objects = lay_out(G, 300 * 50 * 12, np.random.default_rng(0), touching=False)
    assert {o.look.kind for o in objects} == set(PAPER_KINDS)
    other = lay_out(G, 300 * 50 * 12, np.random.default_rng(0), touching=False,
                    produce=style_for("white-fabric").produce)
    assert {o.look.kind for o in other} - set(PAPER_KINDS)


def test_a_task_the_style_cannot_show_is_refused():
    with pytest.raises(ValueError, match="task 1 .tomato.: style 'slow-large' puts no such"):
        plan(SimOptions(minutes=0.1, style="slow-large"))
    assert style_for("slow-large").default_task() == 4
    assert DEFAULT.default_task() == 1


def test_unknown_texture_is_refused():
    with pytest.raises(ValueError, match="belt texture"):
        BeltStrip(G, np.random.default_rng(0), BeltLook(texture="felt"))


def test_hands_move_and_turn_neighbours_of_picked_objects_only():
    objects = lay_out(G, 300 * 50 * 12, np.random.default_rng(4), touching=True)
    none = decide(objects, 1, 0.0, G, np.random.default_rng(5))
    again = decide(objects, 1, 0.0, G, np.random.default_rng(5), hands=0.0,
                   hands_rng=np.random.default_rng(6))
    assert none == again  # off by default: the original decisions, draw for draw
    out = decide(objects, 1, 0.0, G, np.random.default_rng(5), hands=1.0,
                 hands_rng=np.random.default_rng(6))
    picked = [o for o in objects if out[o.id].removed]
    moved = [o for o in objects if out[o.id].nudge is not None and out[o.id].nudge.cause == "hands"]
    assert len(moved) >= 10
    from daemon.sim.layout import circle
    for o in moved:
        n = out[o.id].nudge
        cx, cy, r = circle(o.look, -o.u_px, o.y_px, G.px_per_cm)
        # A neighbour of a picked object...
        assert any(math.hypot(cx - px, cy - py) < r + pr + 6.0 * G.px_per_cm
                   for px, py, pr in (circle(p.look, -p.u_px, p.y_px, G.px_per_cm)
                                      for p in picked))
        # ... shifted by at most 1.5 radii (and never into sight of a camera), and turned.
        assert math.hypot(n.dx, n.dy) <= min(1.5 * r, G.nudge_limit_px(r)) + 1.0
        turn = abs(n.look.angle - o.look.angle)
        assert math.radians(10) - 1e-9 <= turn <= math.radians(45) + 1e-9


def test_hands_are_recorded_in_truth_in_image_axes(tmp_path):
    import json

    from daemon.sim.scenario import simulate
    simulate(tmp_path, SimOptions(minutes=0.5, seed=2, hands=1.0, direction="-x", task=3,
                                  worker_error=0.0))
    truth = json.loads((tmp_path / "truth.json").read_text())
    hands = [o for o in truth["objects"] if o["nudge_cause"] == "hands"]
    assert hands
    seen = 0
    for o in hands:
        assert 10.0 <= abs(o["nudge_turn_deg"]) <= 45.0 and not o["removed"]
        a, p = o["frames"]["anterior"], o["frames"]["posterior"]
        if not (a and p):
            continue
        # On a -x belt the image y is across the belt: the posterior sees the object shifted
        # across by exactly what truth says.
        assert p[0][2] - a[0][2] == pytest.approx(o["nudge_dy_cm"] * 12.0, abs=0.2)
        seen += 1
    assert seen
