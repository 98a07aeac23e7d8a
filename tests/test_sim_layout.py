"""Simulator planning, without rendering: arrivals, touching groups, the worker, belt and light."""

import math

import cv2
import numpy as np
import pytest

from daemon.sim import lighting
from daemon.sim.geometry import Geometry
from daemon.sim.kinds import PAPER_KINDS, make_shape, make_sprite, random_look
from daemon.sim.layout import Placed, circle, lay_out, shape_for
from daemon.sim.scenario import SimOptions, plan
from daemon.sim.timeline import varying_belt
from daemon.sim.worker import decide

G = Geometry()
FIVE_MIN_PX = round(300 * 50.0 * 12.0)


def _belt_circle(o: Placed) -> tuple[float, float, float]:
    return circle(o.look, -o.u_px, o.y_px, G.px_per_cm)


@pytest.mark.parametrize("seed", [0, 1])
def test_about_1_2_objects_per_second_of_all_kinds(seed):
    objects = lay_out(G, FIVE_MIN_PX, np.random.default_rng(seed), touching=False)
    assert 1.05 <= len(objects) / 300 <= 1.4
    kinds = [o.look.kind for o in objects]
    assert set(kinds) == set(PAPER_KINDS)
    assert all(o.group is None for o in objects)


def test_separate_objects_never_overlap_and_lie_fully_on_the_belt():
    objects = lay_out(G, FIVE_MIN_PX, np.random.default_rng(2), touching=True)
    circles = {o.id: _belt_circle(o) for o in objects}
    for o in objects:
        cx, cy, r = circles[o.id]
        assert G.belt_y0 + r <= cy <= G.belt_y1 - r
    by_u = sorted(objects, key=lambda o: o.u_px)
    for a, b in zip(by_u, by_u[1:], strict=False):
        if a.group is not None and a.group == b.group:
            continue
        (ax, ay, ar), (bx, by, br) = circles[a.id], circles[b.id]
        assert math.hypot(ax - bx, ay - by) >= ar + br


def _group_blobs(members: list[Placed]) -> int:
    """How many blobs a foreground mask of the group would give (one = they touch)."""
    lo, hi = min(m.u_px for m in members), max(m.u_px for m in members)
    canvas = np.zeros((G.height, round(hi - lo) + 400), np.uint8)
    for m in members:
        s = shape_for(m.look, G.px_per_cm)
        # Image x grows as u falls; a group's members share the arrival's sub-pixel fraction.
        x0 = 200 + round(hi - m.u_px) - s.anchor[0]
        y0 = m.y_px - s.anchor[1]
        h, w = s.mask.shape
        canvas[y0 : y0 + h, x0 : x0 + w] |= s.mask.astype(np.uint8)
    n, _ = cv2.connectedComponents(canvas, connectivity=8)
    return n - 1


def test_touching_mode_makes_groups_of_2_or_3_in_contact():
    objects = lay_out(G, FIVE_MIN_PX, np.random.default_rng(3), touching=True)
    groups: dict[int, list[Placed]] = {}
    for o in objects:
        if o.group is not None:
            groups.setdefault(o.group, []).append(o)
    grouped = sum(len(g) for g in groups.values())
    assert 0.3 <= grouped / len(objects) <= 0.5
    assert {len(g) for g in groups.values()} == {2, 3}
    # Each group is one connected blob: in contact or overlapping by a few pixels.
    assert all(_group_blobs(g) == 1 for g in groups.values())
    assert 1.05 <= len(objects) / 300 <= 1.5


def test_plain_layout_has_no_groups_that_merge():
    objects = lay_out(G, FIVE_MIN_PX // 5, np.random.default_rng(3), touching=False)
    by_u = sorted(objects, key=lambda o: o.u_px)
    assert all(_group_blobs([a, b]) == 2 for a, b in zip(by_u, by_u[1:], strict=False))


def test_worker_removes_targets_and_errs_at_the_given_rates():
    objects = lay_out(G, FIVE_MIN_PX * 4, np.random.default_rng(4), touching=False)
    out = decide(objects, task=3, worker_error=0.2, geometry=G, rng=np.random.default_rng(5))
    targets = [o for o in objects if o.look.kind == 3]
    others = [o for o in objects if o.look.kind != 3]
    assert all(out[o.id].target for o in targets) and not any(out[o.id].target for o in others)
    missed = sum(not out[o.id].removed for o in targets) / len(targets)
    wrong = sum(out[o.id].removed for o in others) / len(others)
    assert 0.12 <= missed <= 0.28  # about 0.2 over ~200 targets
    assert 0.06 <= wrong <= 0.14  # about 0.1 over ~1200 others
    perfect = decide(objects, task=3, worker_error=0.0, geometry=G, rng=np.random.default_rng(5))
    assert all(perfect[o.id].removed == perfect[o.id].target for o in objects)


def test_worker_nudges_a_few_kept_objects_without_pushing_them_off_or_into_others():
    objects = lay_out(G, FIVE_MIN_PX * 2, np.random.default_rng(6), touching=True)
    out = decide(objects, task=1, worker_error=0.01, geometry=G, rng=np.random.default_rng(7))
    kept = [o for o in objects if not out[o.id].removed]
    nudged = [o for o in kept if out[o.id].nudge is not None]
    assert 0.015 <= sum(out[o.id].nudge.cause == "nudge" for o in nudged) / len(kept) <= 0.06
    assert any(out[o.id].nudge.cause == "jostle" for o in nudged)
    assert not any(out[o.id].nudge is not None for o in objects if out[o.id].removed)
    for o in nudged:
        n = out[o.id].nudge
        cx, cy, r = circle(n.look, -o.u_px + n.dx, o.y_px + n.dy, G.px_per_cm)
        assert G.belt_y0 + r <= cy <= G.belt_y1 - r
        assert n.dx**2 + n.dy**2 > 0


def test_sprite_geometry_matches_its_body():
    rng = np.random.default_rng(8)
    for kind in PAPER_KINDS:
        look = random_look(kind, rng)
        sprite, shape = make_sprite(look, 12.0), make_shape(look, 12.0)
        # Size per the brief: about 4-10 cm long, i.e. 50-130 px across.
        assert 22 <= sprite.radius <= 70, (kind, sprite.radius)
        assert sprite.radius == pytest.approx(shape.radius)
        assert sprite.alpha.min() >= 0.0 and sprite.alpha.max() <= 1.0
        # Every body pixel lies inside the circumscribing circle.
        ys, xs = np.nonzero(shape.mask)
        d = np.hypot(xs - shape.centre[0], ys - shape.centre[1])
        assert d.max() <= shape.radius + 0.01


def test_varying_belt_speed_stays_within_range_and_stops_two_to_four_times():
    for seed in range(3):
        belt = varying_belt(300 * 30, 30.0, np.random.default_rng(seed))
        t = np.arange(belt.ticks) / 30.0
        near_stop = np.zeros(belt.ticks, bool)
        for s in belt.stops:  # the ramps into and out of a stop pass below 30 cm/s
            near_stop |= (t > s.start_s - 1.0) & (t < s.start_s + s.duration_s + 1.1)
        moving = belt.speed_cm_s[~near_stop]
        assert moving.min() >= 30.0 - 1e-9 and moving.max() <= 70.0 + 1e-9
        assert moving.max() - moving.min() > 15.0
        assert 2 <= len(belt.stops) <= 4
        assert all(2.0 <= s.duration_s <= 8.0 for s in belt.stops)
        still = belt.speed_cm_s == 0.0
        assert still.sum() >= sum(s.duration_s for s in belt.stops) * 30 - len(belt.stops) * 2
        assert np.all(np.diff(belt.travel_cm) >= 0)


def test_lighting_drifts_flickers_and_jumps_independently_per_camera():
    a = lighting.varying(120 * 30, 30.0, np.random.default_rng(1))
    b = lighting.varying(120 * 30, 30.0, np.random.default_rng(2))
    assert a.max() / a.min() > 1.3  # drift plus at least one exposure jump
    assert a.min() > 0.5 and a.max() < 1.8
    assert np.abs(np.diff(a)).mean() > 0.01  # a few percent of flicker frame to frame
    assert np.abs(np.diff(a)).max() > 0.15  # a jump is a step, not a ramp
    assert not np.allclose(a, b)
    assert np.all(lighting.steady(10) == 1.0)


def test_options_are_validated():
    plan(SimOptions(task=0, minutes=0.1))  # the bruise task
    with pytest.raises(ValueError, match="bruised objects.*1..12"):
        plan(SimOptions(task=13))
    with pytest.raises(ValueError, match="1..12"):
        plan(SimOptions(task=-1))
    with pytest.raises(ValueError, match="minutes"):
        plan(SimOptions(minutes=0))
    with pytest.raises(ValueError, match="worker_error"):
        plan(SimOptions(worker_error=1.5))


def test_hard_cases_do_not_change_which_produce_arrives():
    plain = plan(SimOptions(minutes=1, seed=9))
    hard = plan(SimOptions(minutes=1, seed=9, lighting=True, dropped_frames=True))
    assert [o.look for o in plain.objects] == [o.look for o in hard.objects]
    assert plain.outcomes == hard.outcomes


def test_a_few_round_objects_roll_and_turn_with_belt_travel_only():
    from daemon.sim.render import Scene

    p = plan(SimOptions(minutes=5, seed=1))
    rolling = [o for o in p.objects if o.spin != 0.0]
    assert 0.005 <= len(rolling) / len(p.objects) <= 0.05
    assert all(o.look.kind in (1, 2, 5, 7) and o.group is None for o in rolling)
    scene = Scene(G, p.objects, p.outcomes, belt=None)  # type: ignore[arg-type]
    o = rolling[0]
    at = [scene.placement(o, o.u_px + x) for x in (-300, -300, 0, 300)]
    angles = [w[0].angle for w in at if w is not None]
    assert angles[0] == angles[1]  # a stopped belt does not turn it
    assert len(set(angles[1:])) == 3
    still = next(q for q in p.objects if q.spin == 0.0)
    assert scene.placement(still, still.u_px - 300)[0] == scene.placement(still, still.u_px)[0]
