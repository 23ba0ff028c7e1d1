"""Progress lines for long work: done / total, rate, ETA (to stderr)."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, label: str, total: int, stream=None, min_interval_s: float = 1.0):
        self.label, self.total = label, total
        self.stream = stream if stream is not None else sys.stderr
        self.done = 0
        self.t0 = time.monotonic()
        self._last = 0.0
        self.min_interval_s = min_interval_s
        self._tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def update(self, n: int = 1) -> None:
        self.done += n
        now = time.monotonic()
        if now - self._last >= self.min_interval_s or self.done >= self.total:
            self._last = now
            self._print(now)

    def _print(self, now: float) -> None:
        dt = max(now - self.t0, 1e-9)
        rate = self.done / dt
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        msg = f"{self.label}: {self.done}/{self.total}  {rate:.2f}/s  ETA {eta:.0f} s"
        end = "\r" if self._tty and self.done < self.total else "\n"
        self.stream.write(msg + end)
        self.stream.flush()
