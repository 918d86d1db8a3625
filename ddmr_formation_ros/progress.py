"""The progress lines of the package, on stderr: for a run, sim time, percent and speed against
the wall clock (:class:`Progress`); for a batch of runs, runs done, rate and the expected time
left (:class:`RunProgress`); for a job of stages, the stage under way (:class:`StageProgress`).

On a terminal the line is redrawn in place; otherwise each line is printed on its own.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO


def _emit(stream: TextIO, tty: bool, text: str) -> None:
    """Write one progress line: redrawn in place on a terminal, else a line of its own."""
    stream.write("\r" + text.ljust(72) if tty else text + "\n")
    stream.flush()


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
        _emit(self.stream, self.tty, self.text(t, frac, now - self.start))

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


class StageProgress:
    """``label: stage`` on stderr, shown only once the job has taken longer than ``delay`` (s).

    A timer thread shows the current stage when the delay passes during a long stage.
    """

    def __init__(self, label: str, enabled: bool, stream: TextIO | None = None,
                 delay: float = 1.0) -> None:
        self.label = label
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = self.stream.isatty()
        self.delay = delay
        self.start = time.perf_counter()
        self.current = ""
        self.shown = False
        self.lock = threading.Lock()
        self.timer = threading.Timer(delay, self._late) if enabled else None
        if self.timer is not None:
            self.timer.daemon = True
            self.timer.start()

    def _emit(self, text: str) -> None:
        _emit(self.stream, self.tty, text)
        self.shown = True

    def _late(self) -> None:
        with self.lock:
            if self.current and not self.shown:
                self._emit(self.current)

    def stage(self, text: str) -> None:
        """Report the step under way."""
        with self.lock:
            self.current = f"{self.label}: {text}"
            if self.enabled and (self.shown or time.perf_counter() - self.start > self.delay):
                self._emit(self.current)

    def done(self) -> None:
        """Stop the timer; end the line on a terminal."""
        with self.lock:
            if self.timer is not None:
                self.timer.cancel()
            if self.shown and self.tty:
                self.stream.write("\n")
                self.stream.flush()
            self.enabled = False


def _duration(seconds: float) -> str:
    """A duration for people: ``42 s``, ``5 min 29 s``, ``2 h 03 min``."""
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"
