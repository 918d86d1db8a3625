"""Which parameters each node takes while it runs, and when a change takes effect.

Real rclpy nodes in a context of the test's own, set through ``Node.set_parameters`` (what the
~/set_parameters service calls); the running graphs are test/graph/test_live_parameters.py.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from ddmr_formation_ros.nodes.ctc_controller_node import CtcControllerNode
from ddmr_formation_ros.nodes.formation_planner_node import FormationPlannerNode
from ddmr_formation_ros.nodes.plant_node import PlantNode
from ddmr_formation_ros.settings import PARAMETERS, SPECS, settings_from_values


def _node(cls, ctx: Context, **overrides: Any):
    """A node of ``cls`` for robot1 with these parameter overrides."""
    return cls(context=ctx, namespace="/robot1", use_global_arguments=False, enable_rosout=False,
               parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


def _set(node, name: str, value: Any) -> tuple[bool, str]:
    """(successful, reason) of setting one parameter."""
    result = node.set_parameters([Parameter(name, value=value)])[0]
    return result.successful, result.reason


def test_controller_gain_takes_effect_at_the_next_step_and_keeps_the_state(context):
    node = _node(CtcControllerNode, context)
    try:
        before = node.controller.gains
        assert _set(node, "controller.kd", 60) == (True, "")  # an integer is a number
        assert node.get_parameter("controller.kd").value == 60
        assert node.controller.gains == before  # not within the step in flight
        node.step_boundary()
        assert node.controller.gains.kd == 60.0 and node.settings.gains.kd == 60.0
        assert node.controller.gains.kp == before.kp
    finally:
        node.destroy_node()


def test_refusals_are_the_loaders_lines(context):
    node = _node(CtcControllerNode, context)
    try:
        for name, value in (("controller.kd", -1.0), ("controller.kp", "x"),
                            ("controller.outer_gain", [30.0]), ("controller.spring", math.nan),
                            ("estimator.position_process_stddev", 0.0)):
            with pytest.raises(ValueError) as loader:
                settings_from_values({name: value})
            assert _set(node, name, value) == (False, str(loader.value))
        ok, reason = _set(node, "controller.realtime.kp", 100.0)  # lockstep runs controller.kp
        assert not ok and reason.startswith("parameter 'controller.realtime.kp': is read-only")
        assert "controller.kp" in reason
        assert node.get_parameter("controller.kd").value == SPECS["controller.kd"].default
    finally:
        node.destroy_node()


def test_plant_takes_no_change_and_the_planner_its_feedback_gain(context):
    plant = _node(PlantNode, context)
    planner = _node(FormationPlannerNode, context, **{"scenario.time_mode": "realtime"})
    try:
        for spec in PARAMETERS:
            ok, reason = _set(plant, spec.name, spec.default)
            assert not ok and "read-only" in reason, spec.name
        assert _set(planner, "controller.kp", 100.0)[0] is False
        assert _set(planner, "formation.feedback_gain", 2.0) == (True, "")
        planner.step_boundary()
        assert planner.structure.feedback_gain == 2.0
    finally:
        plant.destroy_node()
        planner.destroy_node()


def test_descriptors_show_the_loaders_ranges(context):
    node = _node(CtcControllerNode, context, **{"scenario.time_mode": "realtime"})
    try:
        described = {d.name: d for d in node.describe_parameters([p.name for p in PARAMETERS])}
        for spec in PARAMETERS:
            d = described[spec.name]
            ranges = [*d.floating_point_range, *d.integer_range]
            assert bool(ranges) == (spec.minimum is not None), spec.name
            if ranges:
                assert ranges[0].from_value == spec.minimum, spec.name
        assert not described["controller.realtime.kd"].read_only
        assert described["controller.kd"].read_only
        assert "controller.realtime.kd" in described["controller.kd"].description
        assert described["robot.body_mass"].read_only
    finally:
        node.destroy_node()


def test_a_bad_start_value_is_still_the_loaders_line(context):
    from ddmr_formation_ros.nodes.base import NodeStartError

    with pytest.raises(NodeStartError) as caught:
        _node(CtcControllerNode, context, **{"controller.kd": -1.0})
    assert str(caught.value) == "parameter 'controller.kd': must be >= 0, got -1.0"
