"""How much on-time a lane has used in the last window, and how much it has left.

A jet held open (a stuck schedule, a flood of rejects) empties the air receiver and cooks the
valve coil; the cap bounds the fraction of any window a lane may be on.
"""

from __future__ import annotations

from collections import deque


class DutyMeter:
    def __init__(self, max_duty: float, window_s: float) -> None:
        self.budget_s = max_duty * window_s
        self.window_s = window_s
        self._spans: deque[tuple[float, float]] = deque()  # closed on-spans, oldest first
        self._open: float | None = None  # start of the current on-span

    def used(self, now: float) -> float:
        """On-time within [now - window, now]."""
        start = now - self.window_s
        while self._spans and self._spans[0][1] <= start:
            self._spans.popleft()
        total = sum(min(e, now) - max(s, start) for s, e in self._spans if e > start)
        if self._open is not None:
            total += now - max(self._open, start)
        return max(total, 0.0)

    def remaining(self, now: float) -> float:
        """On-time this lane may still spend, starting now (conservative: spans that age out
        while it is on are not credited)."""
        return self.budget_s - self.used(now)

    def turned_on(self, t: float) -> None:
        if self._open is None:
            self._open = t

    def turned_off(self, t: float) -> None:
        if self._open is not None:
            self._spans.append((self._open, max(t, self._open)))
            self._open = None
