#!/usr/bin/env python3
"""How many of a clip's defects a crop can show at all (issue 13): the learnable share of the
subtle task, from the simulator's own drawing, before any learner is tried.

    .venv/bin/python tools/defect_visibility.py --clip DIR [--after-minute 10] [--levels 10] \\
        [--pixels 4] [--size 48 --size 96]

DIR is a `vegbot simulate --subtle` folder. Its truth.json holds the options the clip was made
with, so each defective object's look is planned again exactly, and its sprite is drawn twice:
with its defect and with the same defect turned to the hidden side. The difference is what the
defect changes in the camera's image, before sensor noise. The crop frames the object's long side
across the square (daemon/vision/crops.py), so the difference is scaled the same way to each
`--size`, area-averaged. The pipeline's crop is a bilinear warp straight to the net's size, which
samples rather than averages: a defect of a pixel or two there shows at full contrast or not at
all, so these shares estimate what a crop can show, not one crop. A defect counts as visible at a
size if at least `--pixels` pixels there change by at least `--levels` grey levels of luminance (the
default 10 is five times the default camera's sensor noise). A defect on the hidden side changes
nothing. Prints the share of visible defects among all of them, and among those entering from
`--after-minute` (the objects a score counts), by style and by kind."""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from dataclasses import fields, replace
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

_LUMA = np.array([0.114, 0.587, 0.299], np.float32)  # BGR


def changed_pixels(look: object, px_per_cm: float, sizes: list[int], levels: float) -> list[int]:
    """Pixels a look's defect changes by >= levels, in a crop of each size."""
    from daemon.sim.kinds import make_sprite

    bruise = look.bruise  # type: ignore[attr-defined]
    if bruise.hidden:
        return [0 for _ in sizes]
    drawn = make_sprite(look, px_per_cm)  # type: ignore[arg-type]
    bare = make_sprite(replace(look, bruise=replace(bruise, hidden=True)),  # type: ignore[type-var]
                       px_per_cm)
    diff = np.abs((drawn.premul - bare.premul) @ _LUMA)
    ys, xs = np.nonzero(drawn.mask)
    (_, _), (w, h), _ = cv2.minAreaRect(np.column_stack([xs, ys]).astype(np.float32))
    long_side = max(w, h, 1.0)
    return [int((cv2.resize(diff, None, fx=s / long_side, fy=s / long_side,
                            interpolation=cv2.INTER_AREA) >= levels).sum()) for s in sizes]


def main() -> int:
    from daemon.sim.scenario import SimOptions, plan

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--clip", type=Path, required=True, help="vegbot simulate --subtle folder")
    ap.add_argument("--after-minute", type=float, default=10.0)
    ap.add_argument("--levels", type=float, default=10.0)
    ap.add_argument("--pixels", type=int, default=4)
    ap.add_argument("--size", type=int, action="append", help="crop side, px (48 and 96)")
    a = ap.parse_args()
    sizes = a.size or [48, 96]
    try:
        truth = json.loads((a.clip / "truth.json").read_text())
    except (OSError, ValueError) as e:
        print(f"{a.clip / 'truth.json'}: cannot read the clip's truth: {e}", file=sys.stderr)
        return 66
    if not truth["options"].get("subtle"):
        print(f"{a.clip}: not a --subtle clip", file=sys.stderr)
        return 65
    known = {f.name for f in fields(SimOptions)}
    p = plan(SimOptions(**{k: v for k, v in truth["options"].items() if k in known}))
    by_id = {int(o["id"]): o for o in truth["objects"]}
    tally: dict[str, Counter[str]] = {}
    for placed in p.objects:
        if placed.look.bruise is None or placed.id not in by_id:
            continue
        o = by_id[placed.id]
        counts = changed_pixels(placed.look, p.geometry.px_per_cm, sizes, a.levels)
        groups = ["all", f"style {o['defect_style']}", f"kind {o['kind_name']}"]
        if o["t_anterior"] >= 60 * a.after_minute:
            groups.append(f"from minute {a.after_minute:g}")
        for g in groups:
            c = tally.setdefault(g, Counter())
            c["n"] += 1
            c["hidden"] += bool(o.get("hidden_defect"))
            for s, k in zip(sizes, counts, strict=True):
                c[f"visible {s}"] += k >= a.pixels
    print(f"defects whose crop changes >= {a.pixels} px by >= {a.levels:g} grey levels:")
    for g in sorted(tally, key=lambda g: (g != "all", not g.startswith("from"), g)):
        c = tally[g]
        shares = ", ".join(f"at {s} px {100 * c[f'visible {s}'] / c['n']:.1f} %" for s in sizes)
        print(f"  {g:<22} {c['n']:>4} defects, {c['hidden']:>2} on the hidden side; visible "
              f"{shares}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
