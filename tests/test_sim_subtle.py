"""The subtle defect task (task 0 with subtle): defects of several looks and sizes, harmless marks,
defects on the hidden side, a worker who errs where the job is hard; task 0 itself unchanged."""

from dataclasses import replace

import numpy as np
import pytest

from daemon.sim import blemish
from daemon.sim.bruise import STYLES, Bruise
from daemon.sim.kinds import PAPER_KINDS, bruise_map, make_sprite, random_look
from daemon.sim.scenario import SimOptions, plan, simulate

PPC = 4.9


def _pixels(look):
    s = make_sprite(look, PPC)
    return s.premul


def test_defects_come_in_every_style_size_and_kind_some_hidden():
    p = plan(SimOptions(minutes=30.0, seed=3, task=0, subtle=True))
    looks = [o.look for o in p.objects]
    defective = [lk for lk in looks if lk.bruise is not None]
    share = len(defective) / len(looks)
    assert len(looks) > 1000 and abs(share - blemish.DEFECT_FRACTION) < 0.03
    assert {lk.bruise.style for lk in defective} == set(STYLES)
    assert {lk.kind for lk in defective} == set(PAPER_KINDS)  # the default style's produce
    areas = np.array([lk.bruise.area for lk in defective])
    assert areas.min() < 0.015 and areas.max() > 0.095
    hidden = sum(lk.bruise.hidden for lk in defective)
    assert 0 < hidden < 0.08 * len(defective)
    marked = [lk for lk in looks if lk.marks is not None]
    assert {m for lk in marked for m in lk.marks.names()} == set(blemish.MARK_RATES)
    # Marks are independent of defects: sound objects carry them too, and are not targets.
    sound_marked = [lk for lk in marked if lk.bruise is None]
    assert len(sound_marked) > 0.3 * (len(looks) - len(defective))
    assert all(p.outcomes[o.id].target == (o.look.bruise is not None) for o in p.objects)


def test_a_hidden_defect_is_drawn_nowhere_and_a_visible_one_in_its_style():
    look = random_look(2, np.random.default_rng(1))
    plain = _pixels(look)
    hidden = replace(look, bruise=Bruise(5, 0.06, "rot", hidden=True))
    assert np.array_equal(_pixels(hidden), plain)
    assert not bruise_map(hidden, PPC)[0].any()
    drawn = {s: _pixels(replace(look, bruise=Bruise(5, 0.06, s))) for s in STYLES}
    for s, img in drawn.items():
        assert not np.array_equal(img, plain), s
    # Different styles of the same patch differ in colour, not only in place.
    assert not np.allclose(drawn["tan"], drawn["rot"], atol=10)


@pytest.mark.parametrize("mark", list(blemish.MARK_RATES))
def test_each_harmless_mark_changes_the_skin_inside_the_body(mark):
    look = random_look(6, np.random.default_rng(2))
    plain = make_sprite(look, PPC)
    marked = make_sprite(replace(look, marks=blemish.Marks(9, **{mark: True})), PPC)
    assert plain.premul.shape == marked.premul.shape
    diff = np.abs(marked.premul - plain.premul).max(axis=2)
    assert diff.max() > 20
    assert not (diff[~plain.mask] > 1).any()  # never outside the object


def test_the_worker_misses_small_defects_and_takes_earthy_produce_more_often():
    small, large = Bruise(1, 0.015), Bruise(1, 0.08)
    earthy, clean = blemish.Marks(1, earth=True), blemish.Marks(1, sticker=True)
    assert blemish.worker_error(small, None, 0.01)[0] == pytest.approx(0.03)
    assert blemish.worker_error(large, None, 0.01)[0] == pytest.approx(0.01)
    assert blemish.worker_error(None, earthy, 0.01)[1] == pytest.approx(0.01)
    assert blemish.worker_error(None, clean, 0.01)[1] == pytest.approx(0.005)


def test_task_0_without_subtle_is_the_bruise_task_as_before():
    p = plan(SimOptions(minutes=5.0, seed=4, task=0))
    assert all(o.look.marks is None for o in p.objects)
    assert all(o.look.bruise is None or (o.look.bruise.style == "brown"
                                          and not o.look.bruise.hidden) for o in p.objects)
    with pytest.raises(ValueError, match="subtle"):
        plan(SimOptions(minutes=1.0, seed=4, task=3, subtle=True))


def test_truth_says_which_defects_are_hidden_and_what_marks_each_carries(tmp_path):
    simulate(tmp_path, SimOptions(minutes=0.3, seed=7, task=0, subtle=True))
    import json

    objects = json.loads((tmp_path / "truth.json").read_text())["objects"]
    assert objects and all({"defect_style", "hidden_defect", "marks"} <= set(o) for o in objects)
    for o in objects:
        assert o["target"] == o["bruised"]
        assert o["hidden_defect"] is False or o["target"]
        assert (o["defect_style"] is None) == (not o["bruised"])
