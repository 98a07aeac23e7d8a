"""Render the simulator's held-out looks and the belt-geometry matrix as short clips, for scoring.

    python tools/make_heldout.py --out /tmp/heldout                 # everything, 60 s clips
    python tools/make_heldout.py --out /tmp/heldout --set geometry --seconds 30
    python tools/make_heldout.py --list                             # names and options only

Each clip goes into OUT/<set>/<name>/ (anterior.mp4, posterior.mp4, scene.toml, truth.json, with
truth listing partly visible objects as docs/contracts.md says), and OUT/index.json lists every clip
with its set, options and the `vegbot simulate` command that makes it again.

Sets:
- heldout: the HELD-OUT styles and random style seeds of daemon/sim/style.py, in varied
  geometries. Never tune on them (nor look at their failures to pick a fix); report their
  numbers apart from everything tuned on.
- geometry: each direction; 15, 25, 30, 60 fps; 5-15 px/cm; 60-150 cm between cameras; other
  frame sizes and belt widths; the issue's "another belt" (-x, 7 px/cm, 120 cm, 25 fps, light
  belt). The default look, so a failure here is geometry, not appearance.
- real: the two real cases of issue 9 in the simulator (tuning styles: marked-light, and
  slow-large at 90 fps and 7 cm/s).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict, fields, replace
from pathlib import Path

from daemon.sim.scenario import SimOptions, simulate
from daemon.sim.style import HELD_OUT_SEEDS, HELD_OUT_STYLES, is_held_out

LIGHT_BELT = (182.0, 188.0, 192.0)

# name: options beyond the defaults (seed and minutes are set per run).
GEOMETRY: dict[str, dict[str, object]] = {
    "dir+x": {},
    "dir-x": {"direction": "-x"},
    "dir+y": {"direction": "+y"},
    "dir-y": {"direction": "-y"},
    "fps15": {"fps": 15.0},
    "fps25": {"fps": 25.0},
    "fps60": {"fps": 60.0},
    "ppc5-d150": {"px_per_cm": 5.0, "distance_cm": 150.0},
    "ppc7-d120": {"px_per_cm": 7.0, "distance_cm": 120.0},
    "ppc10": {"px_per_cm": 10.0},
    "ppc15-d60": {"px_per_cm": 15.0, "distance_cm": 60.0},
    "d120": {"distance_cm": 120.0},
    "d150-dir-y": {"distance_cm": 150.0, "direction": "-y"},
    "frame320x240-ppc6": {"width": 320, "height": 240, "px_per_cm": 6.0, "distance_cm": 70.0},
    "frame800x600-ppc10-d120": {"width": 800, "height": 600, "px_per_cm": 10.0,
                                "distance_cm": 120.0},
    "belt45-fills-view": {"belt_width_cm": 45.0},
    "another-belt": {"direction": "-x", "px_per_cm": 7.0, "distance_cm": 120.0, "fps": 25.0,
                     "belt_colour": LIGHT_BELT},
}

_HELD_OUT_GEOMETRY: list[dict[str, object]] = [
    {},
    {"direction": "-x", "fps": 25.0, "px_per_cm": 8.0, "distance_cm": 110.0},
    {"direction": "+y", "fps": 60.0, "px_per_cm": 10.0},
    {"direction": "-y", "px_per_cm": 6.0, "distance_cm": 130.0, "belt_width_cm": 40.0},
]


def held_out() -> dict[str, dict[str, object]]:
    out: dict[str, dict[str, object]] = {}
    for i, name in enumerate(HELD_OUT_STYLES):
        out[name] = {"style": name, **_HELD_OUT_GEOMETRY[i % len(_HELD_OUT_GEOMETRY)]}
    for i, seed in enumerate(range(HELD_OUT_SEEDS.start, HELD_OUT_SEEDS.start + 8)):
        geo = _HELD_OUT_GEOMETRY[i % len(_HELD_OUT_GEOMETRY)]
        out[f"random{seed}"] = {"style": "random", "style_seed": seed, "hands": 0.3, **geo}
    out["random1008-touching-light"] = {"style": "random", "style_seed": 1008, "touching": True,
                                        "lighting": True}
    return out


REAL: dict[str, dict[str, object]] = {
    "marked-light": {"style": "marked-light"},
    "slow-large-90fps": {"style": "slow-large", "fps": 90.0, "speed_cm_s": 7.0},
}

_FLAGS = {"fps": "--fps", "direction": "--direction", "px_per_cm": "--px-per-cm",
          "distance_cm": "--distance-cm", "belt_width_cm": "--belt-width-cm",
          "speed_cm_s": "--speed", "style": "--style", "style_seed": "--style-seed",
          "hands": "--hands", "task": "--task"}


def command(out: Path, opts: SimOptions) -> str:
    """The `vegbot simulate` line that renders the same clip."""
    d = SimOptions()
    parts = ["vegbot simulate", f"--out {out}", f"--minutes {opts.minutes:g}",
             f"--seed {opts.seed}"]
    for f in fields(SimOptions):
        v = getattr(opts, f.name)
        if v == getattr(d, f.name) or f.name in ("minutes", "seed"):
            continue
        if f.name in _FLAGS:
            parts.append(f"{_FLAGS[f.name]} {v:g}" if isinstance(v, float) else
                         f"{_FLAGS[f.name]} {v}")
        elif f.name in ("width", "height"):
            if f"--frame-size {opts.width}x{opts.height}" not in parts:
                parts.append(f"--frame-size {opts.width}x{opts.height}")
        elif f.name == "belt_colour" and v is not None:
            parts.append("--belt-colour " + ",".join(f"{c:g}" for c in v))
        elif v is True:
            parts.append("--" + f.name.replace("_", "-"))
    return " ".join(parts)


def clips(seconds: float, seed: int, which: str) -> list[tuple[str, str, SimOptions]]:
    sets = {"heldout": held_out(), "geometry": GEOMETRY, "real": REAL}
    base = SimOptions(minutes=seconds / 60.0, seed=seed, truth_edges=True)
    out = []
    for set_name, table in sets.items():
        if which not in ("all", set_name):
            continue
        for name, kw in table.items():
            opts = replace(base, **kw)  # type: ignore[arg-type]
            # A task the style's produce can show (random styles draw a few kinds only).
            out.append((set_name, name, replace(opts, task=opts.look().default_task())))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, help="folder for the clips and index.json")
    ap.add_argument("--set", choices=("all", "heldout", "geometry", "real"), default="all")
    ap.add_argument("--seconds", type=float, default=60.0, help="belt time per clip (default 60)")
    ap.add_argument("--seed", type=int, default=101, help="scene seed (default 101)")
    ap.add_argument("--only", nargs="*", default=None, metavar="NAME", help="just these clips")
    ap.add_argument("--list", action="store_true", help="print the clips and exit")
    args = ap.parse_args(argv)
    todo = [c for c in clips(args.seconds, args.seed, args.set)
            if args.only is None or c[1] in args.only]
    if args.list:
        for set_name, name, opts in todo:
            print(f"{set_name:9s} {name:26s} {command(Path('OUT') / set_name / name, opts)}")
        return 0
    if args.out is None:
        ap.error("--out is required (or --list)")
    index = []
    for set_name, name, opts in todo:
        folder = args.out / set_name / name
        started = time.perf_counter()
        try:
            s = simulate(folder, opts)
        except ValueError as e:
            print(f"make_heldout: {set_name}/{name}: {e}", file=sys.stderr)
            return 64
        held = is_held_out(opts.style, opts.style_seed)
        print(f"{set_name}/{name}: {s.objects} objects, {s.removed} removed, {s.nudged} nudged, "
              f"{time.perf_counter() - started:.0f} s" + ("  HELD-OUT" if held else ""),
              flush=True)
        index.append({"set": set_name, "name": name, "folder": str(folder), "held_out": held,
                      "options": asdict(opts), "command": command(folder, opts)})
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "index.json"
    # Runs of other sets into the same folder add to its index; a clip made again replaces its row.
    done = {(c["set"], c["name"]) for c in index}
    old = json.loads(path.read_text()) if path.exists() else []
    index = [c for c in old if (c["set"], c["name"]) not in done] + index
    path.write_text(json.dumps(index, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
