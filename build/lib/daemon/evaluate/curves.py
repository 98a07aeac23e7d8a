"""Learning curves like the paper's Figs 9-11: moving error of the predictions against the
worker's action (or the task's target) over belt time, and the moving recall of the removed class.

Objects are taken in the order they entered the anterior view; each point is the trailing window
of the last W seconds of belt time (or the last N objects) ending at one object. Only judged
objects count (those whose verdict fits in the footage), each scored as Table II scores it: by
its last prediction before its label, an object with none counting as wrong.

Drawn with matplotlib's Agg canvas on a Figure of its own (no pyplot state), so a daemon thread
can call write_curve."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from daemon.evaluate.score import DEFAULT_THRESHOLD, ObjectRecord

AGAINST = ("removed", "target")


@dataclass(frozen=True)
class Curve:
    minutes: np.ndarray  # entry time of the object that ends each window
    error: np.ndarray  # fraction wrong in the window
    recall: np.ndarray  # of the removed class in the window; NaN where none was removed
    never_remove: np.ndarray  # error of always predicting "kept": the removed fraction
    size: np.ndarray  # objects in the window

    @property
    def accuracy(self) -> np.ndarray:
        return 1.0 - self.error


def moving_curve(
    records: Sequence[ObjectRecord],
    window_s: float = 60.0,
    window_objects: int | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    against: str = "removed",
) -> Curve:
    """The trailing-window curve of one run; window_objects, when given, overrides window_s."""
    if against not in AGAINST:
        raise ValueError(f"against must be one of {AGAINST}, not {against!r}")
    rs = sorted((r for r in records if r.judged), key=lambda r: (r.t_enter, r.id))
    t = np.array([r.t_enter for r in rs], dtype=float)
    truly = np.array([getattr(r, against) for r in rs], dtype=bool)
    said = np.array([r.p_remove is not None and r.p_remove >= threshold for r in rs], dtype=bool)
    unpredicted = np.array([r.p_remove is None for r in rs], dtype=bool)
    wrong = unpredicted | (said != truly)
    hit = ~unpredicted & said & truly
    idx = np.arange(len(rs))
    if window_objects is not None:
        lo = np.maximum(0, idx - int(window_objects) + 1)
    else:
        lo = np.searchsorted(t, t - window_s, side="right")
    size = idx + 1 - lo

    def in_window(x: np.ndarray) -> np.ndarray:
        c = np.concatenate([[0], np.cumsum(x, dtype=np.int64)])
        return (c[idx + 1] - c[lo]).astype(float)

    removed = in_window(truly)
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = np.where(removed > 0, in_window(hit) / removed, np.nan)
    n = np.maximum(size, 1).astype(float)
    return Curve(t / 60.0, in_window(wrong) / n, recall, removed / n, size)


def write_curve(
    records_by_run: Mapping[str, Sequence[ObjectRecord]],
    out_png: str | Path,
    title: str = "",
    *,
    window_s: float = 60.0,
    window_objects: int | None = None,
    threshold: float = DEFAULT_THRESHOLD,
    against: str = "removed",
    metric: str = "error",
    mark_minute: float | None = None,
) -> Path:
    """One PNG, runs overlaid: moving error (or accuracy, metric="accuracy") on top, the removed
    class's recall below. The never-remove baseline of the first run is drawn dashed."""
    if metric not in ("error", "accuracy"):
        raise ValueError(f"metric must be 'error' or 'accuracy', not {metric!r}")
    fig = Figure(figsize=(9.0, 6.5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True)
    who = "the worker" if against == "removed" else "the task"
    window = f"{window_objects} objects" if window_objects else f"{window_s:g} s"
    first: Curve | None = None
    for name, records in records_by_run.items():
        c = moving_curve(records, window_s, window_objects, threshold, against)
        first = first or c
        y = c.error if metric == "error" else c.accuracy
        (line,) = top.plot(c.minutes, 100 * y, lw=1.4, label=f"{name} ({len(c.size)} objects)")
        bottom.plot(c.minutes, 100 * c.recall, lw=1.4, color=line.get_color(), label=name)
    if first is not None and len(first.size):
        base = first.never_remove if metric == "error" else 1.0 - first.never_remove
        top.plot(first.minutes, 100 * base, "--", lw=1.0, color="0.5", label="never remove")
    top.set_ylabel(f"{metric} vs {who} (%)")
    bottom.set_ylabel("removed-class recall (%)")
    bottom.set_xlabel("belt time (min)")
    top.set_ylim(0, 100)
    bottom.set_ylim(0, 105)
    for ax in (top, bottom):
        ax.grid(True, alpha=0.3)
        if mark_minute is not None and math.isfinite(mark_minute):
            ax.axvline(mark_minute, color="0.3", ls=":", lw=1.0)
    if records_by_run:
        top.legend(loc="upper right", fontsize="small")
    else:
        top.text(0.5, 0.5, "no runs", ha="center", va="center", transform=top.transAxes)
    fig.suptitle(
        f"{title}{' - ' if title else ''}moving window {window}, p_remove >= {threshold:g}"
    )
    out = Path(out_png)
    tmp = out.with_name(out.name + ".tmp")
    fig.savefig(tmp, format="png")
    os.replace(tmp, out)
    return out
