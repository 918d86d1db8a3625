"""The lockstep pacer (nodes/pacing.py) on a fake wall clock, and the scenario.pace check."""

from __future__ import annotations

import pytest

from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.nodes.pacing import Pacer
from ddmr_formation_ros.settings import settings_from_values


class FakeClock:
    """A wall clock (s) the test moves by hand."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_step_k_is_due_at_t0_plus_tk_over_pace():
    clock = FakeClock()
    pacer = Pacer(2.0, clock)
    assert pacer.delay(0.0) == 0.0  # step 0 sets t0 = 100 s
    assert pacer.delay(0.01) == pytest.approx(0.005)
    clock.now = 100.5
    assert pacer.delay(1.0) == pytest.approx(0.0)
    assert pacer.delay(1.5) == pytest.approx(0.25)


def test_a_late_step_is_due_at_once_and_the_run_catches_up():
    clock = FakeClock()
    pacer = Pacer(1.0, clock)
    pacer.delay(0.0)
    clock.now = 103.0  # the graph stalled for 3 s
    assert pacer.delay(1.0) == 0.0
    assert pacer.delay(3.5) == pytest.approx(0.5)  # the schedule is t0's, not the stall's


def test_a_pacer_needs_a_positive_pace():
    with pytest.raises(ValueError, match="pace"):
        Pacer(0.0)


def test_scenario_pace_defaults_to_unpaced_and_is_read():
    assert settings_from_values({}).scenario.pace == 0.0
    assert settings_from_values({"scenario.pace": 0.5}).scenario.pace == 0.5


def test_a_pace_whose_step_outlasts_the_step_timeout_is_refused():
    # 10 ms of sim time at 0.001x = 10 s of wall time per step = scenario.step_timeout.
    with pytest.raises(ParameterError, match=r"scenario\.pace"):
        settings_from_values({"scenario.pace": 0.001})
    settings_from_values({"scenario.pace": 0.001, "scenario.step_timeout": 20.0})
