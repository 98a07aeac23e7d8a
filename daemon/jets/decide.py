"""One decision per anterior object, from the model served when its track ended.

The audit draw is a hash of the track id (and a seed), not a random stream: whether an object is
left to the worker does not depend on what else happened in the run, so a replay writes the same
rejects byte for byte, and the fraction holds for any sequence of ids."""

from __future__ import annotations

from dataclasses import dataclass

from daemon.config import JetsConfig
from daemon.jets.gate import TrustGate

_MASK = (1 << 64) - 1


def audit_draw(track: int, seed: int) -> float:
    """A uniform number in [0, 1) fixed by (track, seed): splitmix64's finaliser."""
    x = (track * 0x9E3779B97F4A7C15 + seed * 0xBF58476D1CE4E5B9 + 0x94D049BB133111EB) & _MASK
    x = ((x ^ (x >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    x = ((x ^ (x >> 27)) * 0x94D049BB133111EB) & _MASK
    x ^= x >> 31
    return (x >> 11) / float(1 << 53)


@dataclass
class Decision:
    track: int
    p_remove: float
    model: int  # version that judged it; 0 = no model (never fires, never judged)
    remove: bool  # the model says remove (p_remove >= threshold)
    fire: bool  # the jets are to take it
    audited: bool  # would have fired; left to the worker on purpose
    gate_open: bool
    fired: bool = False  # a pulse was committed to the outputs (or, in replay, a reject written)


class Decider:
    def __init__(self, cfg: JetsConfig, threshold: float, gate: TrustGate) -> None:
        self.cfg = cfg
        self.threshold = threshold
        self.gate = gate

    def decide(self, track: int, p_remove: float, model: int) -> Decision:
        remove = model > 0 and p_remove >= self.threshold
        if model > 0:
            self.gate.decided(remove)
        allowed = self.cfg.mode == "active" or (self.cfg.mode == "assist" and self.gate.open)
        would_fire = remove and allowed
        audited = would_fire and audit_draw(track, self.cfg.audit_seed) < self.cfg.audit_fraction
        return Decision(track, p_remove, model, remove, would_fire and not audited, audited,
                        self.gate.open)
