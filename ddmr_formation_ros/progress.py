"""A progress line for long runs: sim time, percent, and speed against the wall clock; or, for
a batch of runs (:class:`RunProgress`), runs done, rate and the expected time left."""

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
        text = self.text(t, frac, now - self.start)
        if self.tty:
            self.stream.write("\r" + text.ljust(70))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def text(self, t: float, frac: float, wall: float) -> str:
        """The line for progress t of total (fraction frac) after wall seconds."""
        speed = f", {t / wall:.1f}x real time" if wall > 0 and t > 0 else ""
        return f"{self.label}: {t:.1f}/{self.total:.1f} s ({100 * frac:.0f}%){speed}"

    def done(self) -> None:
        """End the progress line."""
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


class RunProgress(Progress):
    """Prints ``label: 12/40 runs (30%), 5.1 runs/min, about 5 min 29 s left`` for a batch of
    runs; :meth:`update` takes the number of runs done so far (in this session)."""

    def text(self, t: float, frac: float, wall: float) -> str:
        """The line for t of total runs done after wall seconds, with the time left."""
        line = f"{self.label}: {t:.0f}/{self.total:.0f} runs ({100 * frac:.0f}%)"
        if wall > 0 and t > 0:
            left = wall / t * (self.total - t)
            line += f", {60.0 * t / wall:.1f} runs/min, about {_duration(left)} left"
        return line


def _duration(seconds: float) -> str:
    """A duration for people: ``42 s``, ``5 min 29 s``, ``2 h 03 min``."""
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"
