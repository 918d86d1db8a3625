"""Rejected input messages: one warning line per topic and fault, not one per message.

A node that gets a message it cannot use (not decodable, not finite, wrong joint names or array
lengths, a stamp of another lockstep step) drops it and says so. A faulty publisher may send
hundreds of such messages a second, so the first of each kind (topic + fault, numbers aside)
is logged at once and the rest are counted: at most one more line per ``interval`` seconds
says how many were dropped since. ``summary`` names the latest one, for a timeout message.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass

REPEAT_INTERVAL = 5.0
"""Seconds between two warning lines about the same kind of rejected message."""

_NUMBER = re.compile(r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


@dataclass(slots=True)
class _Kind:
    last_line: float
    unreported: int = 0


class RejectLog:
    """Counts and logs rejected messages, rate-limited per (topic, fault).

    Args:
        warn: where a line goes (a node's ``get_logger().warning``).
        interval: minimum seconds between two lines of the same kind.
        clock: monotonic time source (s).
    """

    def __init__(self, warn: Callable[[str], object], interval: float = REPEAT_INTERVAL,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._warn = warn
        self._interval = interval
        self._clock = clock
        self._kinds: dict[tuple[str, str], _Kind] = {}
        self.count = 0
        self.latest: str | None = None

    def reject(self, topic: str, fault: str) -> None:
        """Drop one message of ``topic`` (full name) for ``fault`` (one line, no topic)."""
        self.count += 1
        self.latest = f"{topic}: {fault}"
        key = (topic, _NUMBER.sub("#", fault))
        now = self._clock()
        kind = self._kinds.get(key)
        if kind is None:
            self._kinds[key] = _Kind(now)
            self._warn(f"rejected a message on {topic}: {fault}")
            return
        kind.unreported += 1
        if now - kind.last_line >= self._interval:
            self._warn(f"rejected {kind.unreported} more messages on {topic} "
                       f"(latest: {fault})")
            kind.last_line, kind.unreported = now, 0

    def summary(self) -> str:
        """'' if nothing was rejected, else ' (N messages rejected, latest TOPIC: FAULT)'."""
        if not self.count:
            return ""
        return f" ({self.count} messages rejected, latest {self.latest})"
