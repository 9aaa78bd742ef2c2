"""Sweep progress: count, rate and ETA on a terminal, nothing otherwise (logs and pipes stay clean)."""
from __future__ import annotations

import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """One status line, rewritten in place; silent when ``stream`` is not a TTY."""

    def __init__(self, total: int, stream: TextIO, skipped: int = 0):
        self.total, self.stream, self.skipped = total, stream, skipped
        self.done = skipped
        self.failed = 0
        self.start = time.perf_counter()
        self.enabled = bool(getattr(stream, "isatty", lambda: False)())

    def update(self, n_done: int = 1, n_failed: int = 0) -> None:
        self.done += n_done
        self.failed += n_failed
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        ran = self.done - self.skipped
        rate = ran / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        failed = f", {self.failed} failed" if self.failed else ""
        self.stream.write(f"\r[{self.done}/{self.total}] {rate:.2f} cases/s, ETA {_clock(eta)}{failed}\033[K")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def _clock(seconds: float) -> str:
    if seconds != seconds:  # nan: no rate yet
        return "--:--"
    m, s = divmod(int(round(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"
