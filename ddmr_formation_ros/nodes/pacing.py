"""Lockstep pacing: hold a lockstep run to at most ``pace`` times real time.

The planner keeps the sim time: it publishes step k (sim time t_k) once every robot's ground
truth of t_k is in. With a pace X > 0 it also waits until the wall clock reaches
t0 + t_k / X, t0 being the wall time at which step 0 went out, so a run of T s of sim time takes
at least T / X s. Pacing only delays publishing: what is published, and in which order, is the
same as unpaced (the bags are byte-identical). :class:`Pacer` is the schedule (pure Python,
no ROS); :class:`PacedSteps` is what the planner composes: it calls the step's publishing
then, on a one-shot steady-clock timer.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .base import FormationNode


class Pacer:
    """When each lockstep step is due on the wall clock.

    Args:
        pace: at most this many sim seconds per wall second, > 0.
        clock: the wall clock (s), monotonic; ``time.monotonic`` by default.
    """

    def __init__(self, pace: float, clock: Callable[[], float] = time.monotonic) -> None:
        if not pace > 0:
            raise ValueError(f"pace must be > 0, got {pace!r}")
        self.pace = pace
        self.clock = clock
        self.t0: float | None = None

    def delay(self, t: float) -> float:
        """Wall seconds to wait before publishing the step of sim time ``t`` (s); 0 when it is
        due already. The first call sets t0 so that this step is due now."""
        now = self.clock()
        if self.t0 is None:
            self.t0 = now - t / self.pace
        return max(0.0, self.t0 + t / self.pace - now)


class PacedSteps:
    """Lockstep with scenario.pace > 0: step k (sim time t_k) goes out now, or once the wall
    clock reaches t0 + t_k / pace. The wait is not counted against scenario.step_timeout:
    every input of the step is in.

    Args:
        node: the node that publishes (its timers, ``wait`` and ``exit_code``).
        pace: scenario.pace, > 0.
        publish: publishes a step: called with (stamp ns, *args).
    """

    def __init__(self, node: FormationNode, pace: float,
                 publish: Callable[..., None]) -> None:
        from rclpy.clock import Clock, ClockType

        self.node = node
        self.pacer = Pacer(pace)
        self.publish = publish
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)

    def __call__(self, stamp: int, *args: Any) -> None:
        """Publish the step stamped ``stamp`` (int ns) now or when it is due."""
        delay = self.pacer.delay(stamp * 1e-9)
        if delay <= 0.0:
            self.publish(stamp, *args)
            return
        self.node.wait.pause()
        timer = None

        def due() -> None:
            self.node.destroy_timer(timer)
            if self.node.exit_code is None:
                self.publish(stamp, *args)

        timer = self.node.create_timer(delay, due, clock=self.steady)
