"""The buffer-size and stride sweeps of the paper's Figs 9 and 10, on one simulated clip: one
config per value (the clip's scene.toml with one [learn] key set), one replay each in a process
of its own, and Table II per value. `vegbot sweep` drives it; curves.py draws the results."""

from __future__ import annotations

import copy
import os
import subprocess
import tomllib
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from daemon.errors import ConfigError, VegbotError
from daemon.evaluate.score import ObjectRecord, SelectionScore, object_records, score_selection
from daemon.evaluate.toml_out import dump_toml
from daemon.evaluate.truth import load_truth
from daemon.events import read_events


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


# ----- configs ---------------------------------------------------------------------------------


def read_scene(clip: Path) -> dict[str, Any]:
    path = clip / "scene.toml"
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no scene config in the clip folder") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: cannot read: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None


def sweep_config(scene: dict[str, Any], clip: Path, key: str, value: int) -> dict[str, Any]:
    """The scene with [learn] <key> = value and its camera sources absolute (relative ones were
    relative to the clip's scene.toml, as the config reader resolves them)."""
    out = copy.deepcopy(scene)
    learn = out.setdefault("learn", {})
    if not isinstance(learn, dict):
        raise ConfigError(f"{clip / 'scene.toml'}: learn is not a table")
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
        f"Written by vegbot sweep from {(clip / 'scene.toml').resolve()}\n"
        f"with [learn] {run.sweep.key} = {run.value}.",
    )
    run.folder.mkdir(parents=True, exist_ok=True)
    if run.config.exists() and run.config.read_text(encoding="utf-8") == text:
        return False
    run.config.write_text(text, encoding="utf-8")
    return True


# ----- running ---------------------------------------------------------------------------------


def replay(run: Run, vegbot: Sequence[str]) -> None:
    """`vegbot replay` of the run's config; its events appear only if it succeeded."""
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


def run_all(
    runs: list[Run],
    scene: dict[str, Any],
    clip: Path,
    vegbot: Sequence[str],
    *,
    jobs: int = 1,
    reuse: bool = False,
    say: Callable[[str], None] = print,
) -> None:
    """Writes every run's config and replays it, `jobs` at a time; with `reuse`, a run whose
    config is unchanged and whose events exist is not replayed again."""
    todo = []
    for run in runs:
        changed = write_run_config(run, scene, clip)
        if reuse and not changed and run.events.exists():
            say(f"  {run.folder.name}: reusing {run.events}")
        else:
            todo.append(run)

    def one(run: Run) -> None:
        replay(run, vegbot)
        say(f"  {run.folder.name}: {run.error or 'done'}")

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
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
