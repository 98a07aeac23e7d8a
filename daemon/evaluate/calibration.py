"""Does the served p_remove mean what it says? Reliability bins and expected calibration error.

The jets' threshold and the trust gate read p_remove as a probability. Among the objects served
p_remove ~ 0.8, about 80 % should really be removed. Objects are binned by p_remove into equal
tenths; each bin compares its mean p_remove with its share removed; ECE is the bins' gaps
weighted by how many objects fell in them (Naeini et al. 2015; Guo et al. 2017).

ECE is a sample statistic: on a few hundred objects even a perfectly calibrated p_remove shows a
gap in each bin, the more so where p is near 0.5 and bins hold few objects. `floor` is the ECE
such a p would show on these same objects (labels drawn as Bernoulli(p), FLOOR_DRAWS times, a
fixed seed), so a measured ECE can be read against what its sample allows."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from daemon.evaluate.score import ObjectRecord

BINS = 10
FLOOR_DRAWS = 400


@dataclass(frozen=True)
class Reliability:
    count: np.ndarray  # objects per bin
    mean_p: np.ndarray  # mean p_remove per bin (nan where empty)
    share: np.ndarray  # share truly removed per bin (nan where empty)
    ece: float
    objects: int
    floor: float  # mean ECE of a perfectly calibrated p on the same objects
    floor_p90: float  # ... and its 90th percentile


def _ece(idx: np.ndarray, ps: np.ndarray, ys: np.ndarray, bins: int) -> float:
    count = np.bincount(idx, minlength=bins).astype(np.float64)
    gaps = np.abs(np.bincount(idx, ps, bins) - np.bincount(idx, ys, bins))  # count x gap
    return float(gaps.sum() / max(1.0, count.sum()))


def reliability(p: Iterable[float], truly: Iterable[bool], bins: int = BINS) -> Reliability:
    ps = np.asarray(list(p), np.float64)
    ys = np.asarray(list(truly), np.float64)
    idx = np.minimum((ps * bins).astype(int), bins - 1)  # p = 1.0 goes in the top bin
    count = np.bincount(idx, minlength=bins).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.bincount(idx, ps, bins) / count
        share = np.bincount(idx, ys, bins) / count
    ece = _ece(idx, ps, ys, bins)
    rng = np.random.default_rng(0)
    floors = np.array([_ece(idx, ps, (rng.random(len(ps)) < ps).astype(np.float64), bins)
                       for _ in range(FLOOR_DRAWS)]) if len(ps) else np.zeros(1)
    return Reliability(count.astype(int), mean_p, share, ece, len(ps), float(floors.mean()),
                       float(np.quantile(floors, 0.9)))


def of_records(records: Iterable[ObjectRecord], after_minute: float,
               against: str) -> Reliability:
    """Judged objects entering from after_minute on, with a served prediction (model > 0);
    against "task" (target) or "worker" (removed)."""
    rs = [r for r in records if r.judged and r.t_enter >= 60.0 * after_minute
          and r.p_remove is not None and r.model]
    truly = [r.target if against == "task" else r.removed for r in rs]
    return reliability([float(r.p_remove or 0.0) for r in rs], truly)


def write_reliability(curves: Mapping[str, Reliability], out_png: str | Path,
                      title: str = "") -> None:
    """Reliability diagram: share removed against mean p_remove per bin, one line per run."""
    fig = Figure(figsize=(5.0, 5.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="calibrated")
    for name, r in curves.items():
        ok = r.count > 0
        ax.plot(r.mean_p[ok], r.share[ok], marker="o", label=f"{name} (ECE {r.ece:.3f})")
    ax.set_xlabel("mean served p_remove in bin")
    ax.set_ylabel("share truly removed")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title(title or "reliability of p_remove")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(str(out_png))


def lines(r: Reliability, name: str) -> Sequence[str]:
    out = [f"  {name}: ECE {r.ece:.4f} over {r.objects} objects; a calibrated p would show "
           f"{r.floor:.4f} on them (90 % under {r.floor_p90:.4f})  (bin: n, mean p, share)"]
    cells = [
        f"{i / BINS:.1f}-{(i + 1) / BINS:.1f}: {n}, {mp:.2f}, {sh:.2f}"
        for i, (n, mp, sh) in enumerate(zip(r.count, r.mean_p, r.share, strict=True)) if n
    ]
    return out + ["    " + "; ".join(cells)]
