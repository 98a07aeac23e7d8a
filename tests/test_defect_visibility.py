"""tools/defect_visibility.py: what a defect changes in a crop, from the simulator's own drawing.
A defect on the hidden side changes nothing; a drawn one changes pixels at the net's input, more
for a larger one, and fewer at 48 px than at 96 px (area-averaged, as the learner's resize)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from daemon.sim.bruise import Bruise
from daemon.sim.kinds import Look

TOOL = Path(__file__).resolve().parents[1] / "tools" / "defect_visibility.py"


def _tool():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("defect_visibility", TOOL)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules["defect_visibility"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_hidden_defects_change_nothing_and_larger_ones_change_more() -> None:
    tool = _tool()
    def look(area: float, hidden: bool = False, style: str = "brown") -> Look:
        return Look(kind=2, scale=1.0, angle=0.3, tint=(1.0, 1.0, 1.0), seed=5,
                    bruise=Bruise(11, area, style, hidden))

    assert tool.changed_pixels(look(0.08, hidden=True), 12.0, [48, 96], 10.0) == [0, 0]
    small48, small96 = tool.changed_pixels(look(0.02), 12.0, [48, 96], 10.0)
    large48, large96 = tool.changed_pixels(look(0.08), 12.0, [48, 96], 10.0)
    assert 0 < small48 < large48 and small96 < large96
    assert small48 < small96 and large48 < large96
    # A pale tan bruise changes fewer pixels by 10 levels than a brown one of the same size.
    tan48, _ = tool.changed_pixels(look(0.08, style="tan"), 12.0, [48, 96], 10.0)
    assert tan48 < large48
