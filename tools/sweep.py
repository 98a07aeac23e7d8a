#!/usr/bin/env python3
"""The buffer-size and stride sweeps of the paper's Figs 9 and 10, on one simulated clip.

For each buffer size iota ([learn] buffer_frames) and each stride xi ([learn] step_every_frames)
it writes a copy of the clip's scene.toml with that one key set (every other key as it was; the
camera sources made absolute, since the copy lives elsewhere), runs

    vegbot replay --config OUT/buffer_25/scene.toml --events OUT/buffer_25/events.jsonl --quiet

then draws one overlaid learning-curve PNG per sweep (OUT/buffer.png, OUT/stride.png), prints
Table II per value (objects entering from --after-minute on, against the worker) and writes the
same numbers to OUT/sweep.json.

    .venv/bin/python tools/sweep.py --clip DIR --out SWEEPDIR \\
        [--buffers 25,50,100,200,400] [--strides 1,2,5,10,20] [--after-minute 10] [--jobs 1]

An empty list (--strides '') skips that sweep. --reuse keeps the events of a run whose config is
unchanged; --vegbot names the command to run (default: the vegbot beside this Python)."""

from __future__ import annotations

import argparse
import copy
import datetime as dt
import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from daemon.errors import VegbotError  # noqa: E402
from daemon.evaluate.curves import write_curve  # noqa: E402
from daemon.evaluate.score import ObjectRecord, SelectionScore, object_records, score_selection  # noqa: E402
from daemon.evaluate.truth import load_truth  # noqa: E402
from daemon.events import read_events  # noqa: E402


@dataclass(frozen=True)
class Sweep:
    name: str  # file stem: buffer, stride
    key: str  # in [learn]
    title: str
    symbol: str  # the paper's


SWEEPS = {
    "buffer": Sweep("buffer", "buffer_frames", "Buffer size \u03b9", "\u03b9"),
    "stride": Sweep("stride", "step_every_frames", "Stride \u03be", "\u03be"),
}


@dataclass
class Run:
    sweep: Sweep
    value: int
    folder: Path
    error: str | None = None  # why it produced no events
    records: list[ObjectRecord] | None = None

    @property
    def config(self) -> Path:
        return self.folder / "scene.toml"

    @property
    def events(self) -> Path:
        return self.folder / "events.jsonl"


# ----- TOML out (tomllib only reads) -----------------------------------------------------------

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k, ensure_ascii=False)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)  # JSON's escapes are TOML basic-string escapes
    if isinstance(v, dt.date | dt.time):  # datetime is a date
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def dump_toml(data: dict[str, Any], header: str = "") -> str:
    """TOML for what tomllib.loads returns: tables as [headers], arrays of tables as [[...]]."""
    lines = [f"# {line}" for line in header.splitlines()]
    _table(data, [], lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _table(t: dict[str, Any], path: list[str], lines: list[str]) -> None:
    nested = {k: v for k, v in t.items() if isinstance(v, dict) or _is_table_array(v)}
    lines += [f"{_key(k)} = {_value(v)}" for k, v in t.items() if k not in nested]
    for k, v in nested.items():
        name = ".".join(_key(p) for p in [*path, k])
        if isinstance(v, dict):
            if any(not isinstance(x, dict) and not _is_table_array(x) for x in v.values()) or not v:
                lines += ["", f"[{name}]"]
            _table(v, [*path, k], lines)
        else:
            for item in v:
                lines += ["", f"[[{name}]]"]
                _table(item, [*path, k], lines)


# ----- configs ---------------------------------------------------------------------------------


def read_scene(clip: Path) -> dict[str, Any]:
    path = clip / "scene.toml"
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise VegbotError(f"{path}: no scene config in the clip folder") from None
    except (OSError, UnicodeDecodeError) as e:
        raise VegbotError(f"{path}: cannot read: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise VegbotError(f"{path}: not valid TOML: {e}") from None


def sweep_config(scene: dict[str, Any], clip: Path, key: str, value: int) -> dict[str, Any]:
    """The scene with [learn] <key> = value and its camera sources absolute (relative ones were
    relative to the clip's scene.toml, as the config reader resolves them)."""
    out = copy.deepcopy(scene)
    learn = out.setdefault("learn", {})
    if not isinstance(learn, dict):
        raise VegbotError(f"{clip / 'scene.toml'}: learn is not a table")
    learn[key] = value
    cameras = out.get("cameras", {})
    for cam in ("anterior", "posterior"):
        c = cameras.get(cam) if isinstance(cameras, dict) else None
        if isinstance(c, dict) and isinstance(c.get("source"), str):
            c["source"] = absolute_source(c["source"], clip)
    return out


def absolute_source(source: str, clip: Path) -> str:
    if source.startswith("/dev/") or source.isdigit() or Path(source).is_absolute():
        return source
    return str((clip / source).resolve())


def plan(out: Path, values: dict[str, list[int]]) -> list[Run]:
    return [Run(SWEEPS[name], v, out / f"{name}_{v}") for name, vs in values.items() for v in vs]


def write_run_config(run: Run, scene: dict[str, Any], clip: Path) -> bool:
    """Writes the run's config; False when an identical one is already there."""
    text = dump_toml(
        sweep_config(scene, clip, run.sweep.key, run.value),
        f"Written by tools/sweep.py from {(clip / 'scene.toml').resolve()}\n"
        f"with [learn] {run.sweep.key} = {run.value}.",
    )
    run.folder.mkdir(parents=True, exist_ok=True)
    if run.config.exists() and run.config.read_text(encoding="utf-8") == text:
        return False
    run.config.write_text(text, encoding="utf-8")
    return True


# ----- running ---------------------------------------------------------------------------------


def default_vegbot() -> list[str]:
    beside = Path(sys.executable).parent / "vegbot"
    if beside.exists():
        return [str(beside)]
    found = shutil.which("vegbot")
    return [found] if found else [sys.executable, "-m", "daemon"]


def replay(run: Run, vegbot: Sequence[str]) -> None:
    tmp = run.events.with_name("events.jsonl.tmp")
    cmd = [*vegbot, "replay", "--config", str(run.config), "--events", str(tmp), "--quiet"]
    log = run.folder / "replay.log"
    with open(log, "w", encoding="utf-8") as fh:
        try:
            rc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, check=False).returncode
        except OSError as e:
            run.error = f"cannot run {cmd[0]}: {e.strerror}"
            return
    if rc != 0 or not tmp.exists():
        tail = log.read_text(encoding="utf-8", errors="replace").strip().splitlines()[-1:]
        run.error = f"replay exited {rc}: {tail[0] if tail else 'no output'} (see {log})"
        return
    os.replace(tmp, run.events)


def run_all(runs: list[Run], scene: dict[str, Any], clip: Path, args: argparse.Namespace) -> None:
    todo = []
    for run in runs:
        changed = write_run_config(run, scene, clip)
        if args.reuse and not changed and run.events.exists():
            print(f"  {run.folder.name}: reusing {run.events}")
        else:
            todo.append(run)
    vegbot = shlex.split(args.vegbot) if args.vegbot else default_vegbot()

    def one(run: Run) -> None:
        replay(run, vegbot)
        print(f"  {run.folder.name}: {run.error or 'done'}", flush=True)

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        list(pool.map(one, todo))


# ----- results ---------------------------------------------------------------------------------


def score_runs(runs: list[Run], truth_path: Path) -> None:
    truth = load_truth(truth_path)
    for run in runs:
        if run.error is None:
            try:
                run.records = object_records(truth, read_events(run.events))
            except VegbotError as e:
                run.error = str(e)


def table(runs: list[Run], after: float, until: float | None, threshold: float) -> list[str]:
    sweep = runs[0].sweep
    sel0 = SelectionScore(after, until, threshold)
    out = [
        f"{sweep.title} = [learn] {sweep.key} (frames): Table II against the worker, "
        f"objects entering {sel0.window()}",
        f"  {'value':>6} {'objects':>8} {'accuracy':>9} {'recall':>8} {'precision':>10}"
        f" {'never-remove':>13} {'unpredicted':>12}",
    ]
    for run in runs:
        if run.records is None:
            out.append(f"  {run.value:>6}  failed: {run.error}")
            continue
        s = score_selection(run.records, after, until, threshold)
        w = s.worker
        out.append(
            f"  {run.value:>6} {s.judged:>8} {100 * w.accuracy:>8.2f}% {100 * w.recall:>7.2f}%"
            f" {100 * w.precision:>9.2f}% {100 * w.never_remove:>12.2f}% {s.unpredicted:>12}"
        )
    return out


def summary(runs: list[Run], after: float, until: float | None, threshold: float) -> dict[str, Any]:
    d: dict[str, Any] = {"after_minute": after, "until_minute": until, "threshold": threshold}
    for run in runs:
        entry: dict[str, Any] = {"value": run.value, "events": str(run.events)}
        if run.records is None:
            entry["error"] = run.error
        else:
            entry.update(score_selection(run.records, after, until, threshold).as_dict())
        d.setdefault(run.sweep.name, {"key": run.sweep.key, "runs": []})["runs"].append(entry)
    return d


def int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a list like 25,50,100") from None
    if any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: every value must be at least 1")
    return values


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--clip", required=True, type=Path, help="folder with scene.toml, truth.json")
    p.add_argument("--out", required=True, type=Path, help="folder for configs, events, plots")
    p.add_argument(
        "--buffers",
        type=int_list,
        default=[25, 50, 100, 200, 400],
        help="buffer sizes to try (25,50,100,200,400)",
    )
    p.add_argument(
        "--strides", type=int_list, default=[1, 2, 5, 10, 20], help="strides to try (1,2,5,10,20)"
    )
    p.add_argument("--after-minute", type=float, default=10.0, help="Table II window start (10)")
    p.add_argument("--until-minute", type=float, help="Table II window end (the footage's)")
    p.add_argument("--threshold", type=float, default=0.5, help="removed when p_remove >= this")
    p.add_argument("--window", type=float, default=60.0, help="curve window, seconds (60)")
    p.add_argument("--jobs", type=int, default=1, help="replays at once (1)")
    p.add_argument("--reuse", action="store_true", help="keep events of unchanged runs")
    p.add_argument("--vegbot", help="command that runs vegbot (default: the one beside Python)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        scene = read_scene(args.clip)
        truth = args.clip / "truth.json"
        if not truth.exists():
            raise VegbotError(f"{truth}: no ground truth in the clip folder")
        runs = plan(args.out, {"buffer": args.buffers, "stride": args.strides})
        print(f"{len(runs)} replays of {args.clip} into {args.out}, {args.jobs} at a time")
        run_all(runs, scene, args.clip, args)
        score_runs(runs, truth)
    except VegbotError as e:
        print(f"sweep: {e}", file=sys.stderr)
        return e.exit_code
    window = (args.after_minute, args.until_minute, args.threshold)
    for sweep in SWEEPS.values():
        mine = [r for r in runs if r.sweep is sweep]
        if not mine:
            continue
        print("\n".join(table(mine, *window)))
        done = {f"{sweep.symbol} = {r.value}": r.records for r in mine if r.records is not None}
        if done:
            png = write_curve(
                done,
                args.out / f"{sweep.name}.png",
                sweep.title,
                window_s=args.window,
                threshold=args.threshold,
                mark_minute=args.after_minute,
            )
            print(f"  curves: {png}")
    (args.out / "sweep.json").write_text(json.dumps(summary(runs, *window), indent=2) + "\n")
    failed = [r for r in runs if r.records is None]
    if failed:
        print(f"{len(failed)} of {len(runs)} runs failed", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
