"""A progress line for long runs: sim time, percent, and speed against the wall clock."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Prints ``label: 45.2/188.5 s (24%), 18.3x real time`` at most once a second.

    On a terminal the line is redrawn in place; otherwise a line is printed every 10 %.
    """

    def __init__(
        self, label: str, total: float, stream: TextIO | None = None, enabled: bool = True
    ) -> None:
        self.label = label
        self.total = total
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = self.stream.isatty()
        self.start = time.perf_counter()
        self._last_print = 0.0
        self._last_decile = -1

    def update(self, t: float) -> None:
        """Report that the run has reached sim time t (s)."""
        if not self.enabled:
            return
        now = time.perf_counter()
        frac = min(1.0, t / self.total) if self.total > 0 else 1.0
        if self.tty:
            if now - self._last_print < 0.5 and frac < 1.0:
                return
        else:
            decile = int(frac * 10)
            if decile == self._last_decile:
                return
            self._last_decile = decile
        self._last_print = now
        wall = now - self.start
        speed = f", {t / wall:.1f}x real time" if wall > 0 and t > 0 else ""
        text = f"{self.label}: {t:.1f}/{self.total:.1f} s ({100 * frac:.0f}%){speed}"
        if self.tty:
            self.stream.write("\r" + text.ljust(70))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def done(self) -> None:
        """End the progress line."""
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()
