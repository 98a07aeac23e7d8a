"""Outage and refusal episodes: when to try again, and what to log.

A dead module is retried every few hundred milliseconds for as long as it is dead; logging
each attempt would bury everything else in the journal. So an outage is one line when it
starts and one when it ends (with its length and the attempts it took), and the same for a
run of exception replies.
"""

from __future__ import annotations

import logging

log = logging.getLogger("vegbot.io.link")


class LinkMonitor:
    def __init__(self, name: str, backoff_min_s: float, backoff_max_s: float) -> None:
        self.name = name
        self.backoff_min_s = backoff_min_s
        self.backoff_max_s = backoff_max_s
        self.outages = 0
        self.in_outage = False
        self._since = 0.0
        self._attempts = 0
        self._delay = 0.0
        self.refusing = False
        self._refusals = 0
        self._refusing_since = 0.0
        self._ref_delay = 0.0

    def link_failed(self, now: float, error: str) -> float:
        """Record a failed attempt; return when to try again."""
        if not self.in_outage:
            self.in_outage = True
            self.outages += 1
            self._since = now
            self._attempts = 1
            # A single dropped connection is usually back at once: retry immediately first.
            self._delay = 0.0
            log.warning(
                "I/O link down: %s; retrying every %g..%g s, coils forced off on reconnect",
                error, self.backoff_min_s, self.backoff_max_s,
                extra={"IO_TARGET": self.name, "IO_EVENT": "outage_start", "IO_ERROR": error},
            )
            return now
        self._attempts += 1
        self._delay = min(self.backoff_max_s, max(self.backoff_min_s, self._delay * 2))
        return now + self._delay

    def link_ok(self, now: float) -> None:
        if not self.in_outage:
            return
        self.in_outage = False
        took = now - self._since
        log.info(
            "I/O link restored after %.3f s (%d failed attempts); all coils written off",
            took, self._attempts,
            extra={"IO_TARGET": self.name, "IO_EVENT": "outage_end", "IO_OUTAGE_S": took,
                   "IO_ATTEMPTS": self._attempts},
        )

    def refused(self, now: float, error: str) -> float:
        """Record an exception reply; return when to retry the off-write it left unconfirmed."""
        self._refusals += 1
        if not self.refusing:
            self.refusing = True
            self._refusing_since = now
            self._refusals = 1
            self._ref_delay = 0.0
            log.warning(
                "I/O module refuses writes: %s", error,
                extra={"IO_TARGET": self.name, "IO_EVENT": "refusal_start", "IO_ERROR": error},
            )
        self._ref_delay = min(self.backoff_max_s, max(self.backoff_min_s, self._ref_delay * 2))
        return now + self._ref_delay

    def accepted(self, now: float) -> None:
        if not self.refusing:
            return
        self.refusing = False
        log.info(
            "I/O module accepts writes again after %d exception replies in %.3f s",
            self._refusals, now - self._refusing_since,
            extra={"IO_TARGET": self.name, "IO_EVENT": "refusal_end",
                   "IO_REFUSALS": self._refusals},
        )
