"""The jets in the live daemon: the outputs they pulse, the I/O clock, the audit columns and the
minute-by-minute trust line for the journal."""

from __future__ import annotations

import logging
import time
from typing import Any

from daemon.config import Config
from daemon.jets.schedule import Commit
from daemon.runtime.pipeline import Pipeline

log = logging.getLogger("vegbot.jets")

READY_S = 2.0  # how long start-up waits for the module's all-off confirmation


def open_jet_outputs(cfg: Config) -> Any:
    """The outputs for [jets] assist/active (an absent [io] table is the dry-run backend with
    its defaults), or None in observe mode: observe never touches a coil."""
    if cfg.jets.mode == "observe":
        return None
    from firmware_io.config import parse_io_config
    from firmware_io.outputs import open_outputs

    out = open_outputs(cfg.io if cfg.io is not None else parse_io_config({}))
    if not out.wait_ready(READY_S):
        log.warning("I/O module not confirmed ready in %g s; pulses wait for it", READY_S)
    return out


class LiveJets:
    def __init__(self, pipe: Pipeline, outputs: Any) -> None:
        self.cfg = pipe.cfg
        self.pipe = pipe
        self.outputs = outputs
        if outputs is not None:
            pipe.jets.attach(self._fire)

    def start(self, base: float) -> None:
        """base: the time.monotonic() reading that is run t = 0 (the cameras' common origin)."""
        self.pipe.clocks.io_base = base
        self.pipe.clocks.wall = time.monotonic  # commits are due by the real clock (schedule.py)

    def _fire(self, c: Commit) -> None:
        at = self.pipe.clocks.io_s(c.on_s)
        for lane in c.lanes:
            self.outputs.pulse(lane, c.ms, at=at)
        log.info("jet: object %d, lane %s, on at t=%.3f s for %.0f ms", c.track,
                 "+".join(map(str, c.lanes)), c.on_s, c.ms,
                 extra={"TRACK": c.track, "LANE": c.lanes[0], "JETS": "fire"})

    def audit_fields(self, track: int) -> dict[str, Any]:
        out = self.pipe.jets.outcomes.pop(track, None)
        if out is None or self.cfg.jets.mode == "observe":
            return {}
        return {"fired": out.fired, "audited": out.audited, "jet_miss": out.jet_miss,
                "jet_lane": out.lane, "planned_on_s": out.planned_on_s,
                "actual_on_s": self._actual_on(out.lane, out.planned_on_s)}

    def _actual_on(self, lane: int | None, planned: float | None) -> float | None:
        """The on-edge the simulated module logged for this pulse (a real module reports none)."""
        device = getattr(self.outputs, "device", None)
        if device is None or lane is None or planned is None:
            return None
        coil = self.outputs.config.lanes[lane]
        at = self.pipe.clocks.io_s(planned)
        ons = [t for t, c, v in device.edges() if v and c == coil and abs(t - at) < 0.05]
        return round(self.pipe.clocks.run_from_io(ons[0]), 4) if ons else None

    def log_trust(self) -> None:
        """Every minute, in every mode: in observe mode it says whether assist would fire."""
        j = self.pipe.jets
        b, s = j.gate.bounds(), j.stats
        log.info("%s", j.status(), extra={
            "JETS_MODE": self.cfg.jets.mode, "JETS_GATE": "open" if j.gate.open else "closed",
            "GATE_AGREEMENT": round(b.agreement, 4), "JETS_FIRED": s.fired,
            "JETS_AUDITED": s.audited, "JETS_MISSES": s.jet_misses,
            "WORKER_PICKS": s.worker_picks})
