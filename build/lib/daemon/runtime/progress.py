"""A progress bar for a terminal; silent when stderr is a file or a journal."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, enabled: bool) -> None:
        self.total = max(total, 1)
        self.enabled = enabled
        self.done = 0
        self._t0 = time.perf_counter()
        self._shown = 0.0

    def step(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._shown < 0.2 and self.done < self.total:
            return
        self._shown = now
        frac = min(1.0, self.done / self.total)
        rate = self.done / max(now - self._t0, 1e-9)
        bar = "#" * int(frac * 30)
        sys.stderr.write(f"\r[{bar:<30}] {frac * 100:5.1f}%  {rate:6.0f} frames/s")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()
