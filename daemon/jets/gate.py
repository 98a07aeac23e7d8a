"""The trust gate: assist mode fires only while the model has proven itself against the worker.

What is measured is the model's prequential agreement with the worker, and its recall and
precision of the removed class, each as a Wilson 95 % lower bound over recent judged objects.
While the jets fire, the objects the model would remove are judged only through the audit sample
(the rest never reach the worker), so a plain window over judged objects would hold almost only
would-keep objects and flatter the model. The window is therefore kept per stratum of the model's
decision, and the strata are recombined with the share of would-remove decisions among all
decided objects (counted without labels):

    precision   P(worker removed | model: remove)   Wilson lower bound over the last
                                                    `remove_window` judged would-remove objects
    omission    P(worker removed | model: keep)     Wilson upper bound over the last
                                                    `keep_window` judged would-keep objects
    agreement = share * precision + (1 - share) * (1 - omission)
    recall    = share * precision / (share * precision + (1 - share) * omission)

Each is computed from the two one-sided bounds, so each is itself a lower bound (both formulas
rise with precision and fall with omission). Before the jets fire every object is judged and the
strata are just a partition of the same objects.

The gate opens when all three bounds reach their bars and the model is fresh; it closes when any
falls `hysteresis` below its bar, when the judged would-keep objects hold `change_evidence`
nats of evidence that recall has fallen below its bar, or when the model goes stale (no
new model for `stale_model_s`, or the learner process is dead). Every open and close
is one log line with the bounds.

The change detector. A task change shows first in the would-keep stratum, as targets the model
keeps and the worker takes; the long windows forget the old task only after hundreds of objects,
and a window short enough to forget fast holds too few such picks to prove anything. Page's
CUSUM (the optimal detector of a change in a Bernoulli rate, Lorden 1971) uses every judged
would-keep object once: with share s of would-remove decisions and precision taken as 1,
recall sits exactly at its bar when the omission rate is

    p_bar = s * (1 / recall_bar - 1) / (1 - s)

and the detector weighs "omission p_bar / 2" (recall comfortably above the bar) against
"omission 2 p_bar" (well below it): a pick adds ln 4, a kept object ln((1 - 2 p_bar) /
(1 - p_bar / 2)), and the sum never goes below zero. The gate opens only while the sum is zero:
after the detector has closed it, the long windows still remember the old task, and only a run
of would-keep objects the worker also kept clears the evidence. Both hypotheses are set by the
bar alone, not by any one belt.
docs/jets.md gives the calculation behind the default bars and windows.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from dataclasses import dataclass

from daemon.config import JetsConfig

log = logging.getLogger("vegbot.jets")

Z95 = 1.959964  # two-sided 95 %: each one-sided bound holds with 97.5 %


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for k successes in n trials; (0, 1) when n is 0."""
    if n <= 0:
        return 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass(frozen=True)
class Bounds:
    agreement: float
    precision: float
    recall: float
    share: float  # of decided objects the model would remove
    judged_remove: int
    judged_keep: int

    def describe(self) -> str:
        return (f"agreement >= {100 * self.agreement:.1f} %, precision >= "
                f"{100 * self.precision:.1f} %, recall >= {100 * self.recall:.1f} % "
                f"({self.judged_remove}+{self.judged_keep} judged)")


class TrustGate:
    def __init__(self, cfg: JetsConfig) -> None:
        self.cfg = cfg
        self.open = False
        self.opened = 0  # times it opened
        self.closed = 0
        self.stale: str | None = None  # why the model is stale, None when fresh
        self.why: str | None = None  # why it last closed
        self._remove: deque[bool] = deque(maxlen=cfg.remove_window)  # worker removed it?
        self._keep: deque[bool] = deque(maxlen=cfg.keep_window)
        self._decided: deque[bool] = deque(maxlen=cfg.remove_window + cfg.keep_window)
        self.evidence = 0.0  # nats that recall fell below its bar (Page's CUSUM)
        self.judged = 0

    def decided(self, would_remove: bool) -> None:
        """Every object the model decided, judged later or not: the share of each stratum."""
        self._decided.append(would_remove)

    def judge(self, would_remove: bool, worker_removed: bool) -> None:
        """An object whose outcome the worker decided (never one the jets removed)."""
        (self._remove if would_remove else self._keep).append(worker_removed)
        if not would_remove:
            self.evidence = max(0.0, self.evidence + self._weight(worker_removed))
        self.judged += 1

    def _share(self) -> float:
        return sum(self._decided) / len(self._decided) if self._decided else 0.0

    def _weight(self, worker_removed: bool) -> float:
        """One judged would-keep object's log-likelihood ratio: recall below the bar (omission
        2 p_bar) against above it (p_bar / 2); see the module's docstring."""
        share = min(max(self._share(), 1e-3), 0.5)
        p_bar = share * (1 / max(self.cfg.recall_bar, 1e-3) - 1) / (1 - share)
        p0, p1 = min(p_bar / 2, 0.24), min(2 * p_bar, 0.96)
        if p1 <= p0:
            return 0.0
        return math.log(p1 / p0) if worker_removed else math.log((1 - p1) / (1 - p0))

    def bounds(self) -> Bounds:
        share = self._share()
        precision = wilson(sum(self._remove), len(self._remove))[0]
        omission = wilson(sum(self._keep), len(self._keep))[1]
        agreement = share * precision + (1 - share) * (1 - omission)
        hit = share * precision
        recall = hit / (hit + (1 - share) * omission) if hit > 0 else 0.0
        return Bounds(agreement, precision, recall, share, len(self._remove), len(self._keep))

    def recall_proven_low(self) -> bool:
        """The judged would-keep objects since the gate opened prove recall below its bar."""
        return self.evidence >= self.cfg.change_evidence

    def update(self, t: float, stale: str | None) -> bool | None:
        """Re-evaluate at run time t; stale: why the model cannot be trusted now (None: fresh).
        Returns True when it opened, False when it closed, None when unchanged."""
        if stale != self.stale and stale is not None:
            log.info("model stale at t=%.1f s: %s", t, stale, extra={"JETS": "stale"})
        self.stale = stale
        b = self.bounds()
        bars = (self.cfg.agreement_bar, self.cfg.precision_bar, self.cfg.recall_bar)
        have = (b.agreement, b.precision, b.recall)
        if not self.open:
            # Not while the change detector holds any evidence: once it has closed the gate,
            # the long windows still remember the old task and would reopen it at once.
            if stale is None and self.evidence == 0.0 and all(
                    h >= bar for h, bar in zip(have, bars, strict=True)):
                self.open = True
                self.opened += 1
                log.warning("trust gate OPEN at t=%.1f s: %s", t, b.describe(),
                            extra={"JETS_GATE": "open", "GATE_AGREEMENT": round(b.agreement, 4),
                               "GATE_PRECISION": round(b.precision, 4),
                               "GATE_RECALL": round(b.recall, 4)})
                return True
            return None
        low = [n for n, h, bar in zip(("agreement", "precision", "recall"), have, bars,
                                      strict=True) if h < bar - self.cfg.hysteresis]
        if not low and self.recall_proven_low():
            low = ["recent recall"]
        if stale is not None or low:
            self.open = False
            self.closed += 1
            why = stale if stale is not None else ", ".join(low) + " below the bar"
            self.why = why
            log.warning("trust gate CLOSED at t=%.1f s (%s): %s", t, why, b.describe(),
                        extra={"JETS_GATE": "closed", "GATE_AGREEMENT": round(b.agreement, 4),
                               "GATE_PRECISION": round(b.precision, 4),
                               "GATE_RECALL": round(b.recall, 4)})
            return False
        return None
