"""Scenario settings: the shipped files give docs/model.md section 5, bad input names itself."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.core.formation import shape_offsets
from ddmr_formation_ros.core.trajectory import Lissajous, sample
from ddmr_formation_ros.settings import (
    PARAMETERS,
    load_settings,
    read_parameter_file,
    scenario_names,
    settings_from_values,
)

SCENARIOS = ("circle", "circle_disturbed", "eight", "eight_disturbed")


@pytest.mark.parametrize("name", SCENARIOS)
def test_shipped_scenarios_give_model_values(name: str) -> None:
    s, path = load_settings(name)
    assert path.name == f"{name}.yaml" and path.is_file()
    assert s.scenario.name == name
    eight = name.startswith("eight")
    assert s.scenario.duration == (125.7 if eight else 188.5)
    assert s.scenario.control_period == 0.01
    assert s.scenario.integration_step == 0.001
    assert s.scenario.steps == (12570 if eight else 18850)
    assert s.scenario.period_ns == 10_000_000
    assert s.robots == ("robot1", "robot2", "robot3")
    assert s.formation.offsets == ((0.0, 0.0), (-0.5, 0.5), (-0.5, -0.5))
    assert isinstance(s.trajectory, Lissajous)
    if eight:
        assert (s.trajectory.amplitude_x, s.trajectory.amplitude_y) == (5.0, 10.0)
        assert (s.trajectory.time_scale_x, s.trajectory.time_scale_y) == (10.0, 20.0)
    else:
        assert (s.trajectory.amplitude_x, s.trajectory.amplitude_y) == (4.0, 4.0)
        assert (s.trajectory.time_scale_x, s.trajectory.time_scale_y) == (30.0, 30.0)
    disturbed = name.endswith("_disturbed")
    assert s.friction.coulomb == (0.1 if disturbed else 0.0)
    assert s.friction.viscous == (0.057 if disturbed else 0.0)
    assert s.noise.enabled == disturbed
    if disturbed:
        assert s.noise.position_stddev == 0.0005
        assert s.noise.heading_stddev == 0.001
        assert s.noise.wheel_speed_stddev == 0.01
    assert s.robot.wheel_radius == 0.025 and s.robot.half_axle == 0.1
    assert s.robot.wheel_inertia == 3.125e-6 and s.robot.wheel_diameter_inertia == 1.575e-6
    assert s.feedback_gain == 0.0
    assert s.max_wheel_torque == 0.0
    assert s.push_for("robot2") is None


def test_scenario_names_lists_the_shipped_files() -> None:
    assert set(SCENARIOS) <= set(scenario_names())


def test_initial_state_is_on_the_slot_with_structure_heading() -> None:
    s, _ = load_settings("circle")
    st = s.initial_state("robot2")
    (cx, cy), (vx, vy) = sample(s.trajectory, 0.0, 1)
    psi = math.atan2(vy, vx)
    assert (st.x, st.y) == pytest.approx((cx - 0.5 * math.cos(psi) - 0.5 * math.sin(psi),
                                         cy - 0.5 * math.sin(psi) + 0.5 * math.cos(psi)))
    assert st.theta == pytest.approx(psi)
    assert (st.speed_r, st.speed_l) == (0.0, 0.0)


def test_overrides_and_defaults() -> None:
    s, _ = load_settings("circle", overrides={"scenario.duration": 2.0, "noise.seed": 7})
    assert s.scenario.duration == 2.0 and s.scenario.steps == 200
    assert s.noise.seed == 7
    d = settings_from_values({})
    assert d.scenario.duration == 188.5
    assert d.gains.control_point == 0.05 and d.gains.outer_gain == (30.0, 30.0)
    assert settings_from_values({"scenario.duration": 3}).scenario.duration == 3.0  # int ok


def test_named_shape_and_morph() -> None:
    s = settings_from_values({"formation.robots": ["a", "b", "c", "d"],
                              "formation.shape": "diamond", "formation.size": 0.4,
                              "formation.morph_shape": "line", "formation.morph_size": 0.6})
    assert s.formation.offsets == tuple(shape_offsets("diamond", 4, 0.4))
    assert s.formation.target == tuple(shape_offsets("line", 4, 0.6))


def test_push_settings() -> None:
    s = settings_from_values({"push.robot": "robot2", "push.start": 1.0, "push.duration": 0.5,
                              "push.torque": [0.1, -0.1]})
    assert s.push_for("robot2").torque(1.2) == (0.1, -0.1)
    assert s.push_for("robot1") is None


def test_every_parameter_has_a_description_and_a_valid_default() -> None:
    names = [p.name for p in PARAMETERS]
    assert len(names) == len(set(names))
    assert all(p.description for p in PARAMETERS)
    settings_from_values({p.name: p.default for p in PARAMETERS})


# -- bad values ------------------------------------------------------------------------------
BAD_VALUES = [
    ({"scenario.duration": "10"}, "scenario.duration"),
    ({"scenario.duration": True}, "scenario.duration"),
    ({"robot.wheel_radius": False}, "robot.wheel_radius"),
    ({"scenario.duration": 0.0}, "scenario.duration"),
    ({"scenario.control_period": -0.01}, "scenario.control_period"),
    ({"scenario.integration_step": 0.02}, "scenario.integration_step"),
    ({"robot.body_mass": 0.0}, "robot.body_mass"),
    ({"robot.body_mass": -3.0}, "robot.body_mass"),
    ({"robot.wheel_radius": 0.0}, "robot.wheel_radius"),
    ({"robot.half_axle": -0.1}, "robot.half_axle"),
    ({"robot.body_inertia": 0.0}, "robot.body_inertia"),
    ({"robot.com_offset": -0.01}, "robot.com_offset"),
    ({"robot.max_wheel_torque": -1.0}, "robot.max_wheel_torque"),
    ({"controller.control_point": 0.0}, "controller.control_point"),
    ({"controller.control_point": -0.05}, "controller.control_point"),
    ({"controller.outer_gain": [10.0]}, "controller.outer_gain"),
    ({"controller.kp": math.nan}, "controller.kp"),
    ({"robot.wheel_radius": math.nan}, "robot.wheel_radius"),
    ({"robot.half_axle": math.inf}, "robot.half_axle"),
    ({"trajectory.amplitude": [4.0, math.inf]}, "trajectory.amplitude"),
    ({"trajectory.amplitude": [4.0]}, "trajectory.amplitude"),
    ({"trajectory.amplitude": [4.0, "x"]}, "trajectory.amplitude"),
    ({"trajectory.time_scale": 30.0}, "trajectory.time_scale"),
    ({"formation.offsets_x": [0.0, -0.5]}, "formation.offsets_x"),
    ({"formation.offsets_y": [0.0, 0.5, -0.5, 1.0]}, "formation.offsets_y"),
    ({"formation.robots": ["robot1", "robot2"]}, "formation.offsets_x"),
    ({"formation.robots": ["robot1", "robot1", "robot3"]}, "formation.robots"),
    ({"formation.robots": "robot1"}, "formation.robots"),
    ({"formation.size": 0.0, "formation.shape": "line"}, "formation.size"),
    ({"formation.feedback_gain": -1.0}, "formation.feedback_gain"),
    ({"noise.position_stddev": -1e-3}, "noise.position_stddev"),
    ({"noise.seed": 1.5}, "noise.seed"),
    ({"noise.seed": -1}, "noise.seed"),
    ({"disturbance.coulomb_friction": -0.1}, "disturbance.coulomb_friction"),
    ({"push.robot": "robot9"}, "push.robot"),
    ({"push.torque": [0.1]}, "push.torque"),
    ({"robot.wheel_radiuss": 0.025}, "robot.wheel_radiuss"),
    ({"trajectory.type": "spiral"}, "trajectory.type"),
    ({"formation.shape": "blob"}, "formation.shape"),
    ({"formation.morph_shape": "custom"}, "formation.morph_shape"),
    ({"scenario.time_mode": "fast"}, "scenario.time_mode"),
    ({"controller.mode": "sbc2"}, "controller.mode"),
]


@pytest.mark.parametrize(("values", "name"), BAD_VALUES, ids=[n for _, n in BAD_VALUES])
def test_bad_values_name_the_parameter(values: dict, name: str) -> None:
    with pytest.raises(ParameterError) as info:
        settings_from_values(values)
    assert info.value.name == name
    assert f"'{name}'" in str(info.value)
    assert "\n" not in str(info.value)


def test_huge_integer_for_a_double() -> None:
    with pytest.raises(ParameterError, match=r"scenario\.duration"):
        settings_from_values({"scenario.duration": 10**400})


# -- parameter files -------------------------------------------------------------------------
def write(tmp_path: Path, text: str, name: str = "params.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def ros_file(body: str) -> str:
    return "/**:\n  ros__parameters:\n" + "".join(f"    {line}\n" for line in body.splitlines())


def test_custom_file_is_read_and_flattened(tmp_path: Path) -> None:
    path = write(tmp_path, ros_file("scenario:\n  duration: 3.0\nrobot.body_mass: 4.0"))
    s, got = load_settings(config=path)
    assert got == path
    assert s.scenario.duration == 3.0 and s.robot.body_mass == 4.0
    assert read_parameter_file(path) == {"scenario.duration": 3.0, "robot.body_mass": 4.0}


def test_two_sections_must_agree(tmp_path: Path) -> None:
    good = write(tmp_path, ros_file("a.b: 1") + "node:\n  ros__parameters:\n    a.b: 1\n")
    assert read_parameter_file(good) == {"a.b": 1}
    bad = write(tmp_path, ros_file("a.b: 1") + "node:\n  ros__parameters:\n    a.b: 2\n",
                "bad.yaml")
    with pytest.raises(ParameterError, match=r"a\.b"):
        read_parameter_file(bad)


def test_unknown_scenario() -> None:
    with pytest.raises(ParameterError) as info:
        load_settings("no_such_scenario")
    assert info.value.name == "--scenario"
    assert "no_such_scenario" in str(info.value) and "circle" in str(info.value)
    for bad in ("", "../config/circle"):
        with pytest.raises(ParameterError, match="--scenario"):
            load_settings(bad)


def test_exactly_one_source() -> None:
    with pytest.raises(ParameterError, match="--scenario"):
        load_settings()
    with pytest.raises(ParameterError, match="--scenario"):
        load_settings("circle", config="x.yaml")


def test_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ParameterError) as info:
        load_settings(config=missing)
    assert info.value.name == "--config" and str(missing) in str(info.value)


@pytest.mark.parametrize(
    "text",
    ["/**:\n  ros__parameters:\n    a: [1, 2\n",  # malformed YAML
     "key: : value\n  bad indent\n",  # malformed YAML
     "",  # empty
     "/**:\n  parameters:\n    a: 1\n",  # no ros__parameters
     "/**:\n  ros__parameters: 3\n",  # not a map
     "- 1\n- 2\n",  # a list, not node sections
     "just a string\n"],
    ids=["unclosed", "bad-indent", "empty", "no-ros-parameters", "not-a-map", "list", "scalar"],
)
def test_bad_files_name_the_file(tmp_path: Path, text: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ParameterError) as info:
        load_settings(config=path)
    assert info.value.name == "--config"
    assert str(path) in str(info.value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("body", "name"),
    [("scenario.duration: .nan", "scenario.duration"),
     ("scenario.duration: .inf", "scenario.duration"),
     ("robot.body_mass: -.inf", "robot.body_mass"),
     ("scenario.duration: ten", "scenario.duration"),
     ("scenario.duration: true", "scenario.duration"),
     ("robot.wheel_radius: '0.025'", "robot.wheel_radius"),
     ("robot.body_mass: 0.0", "robot.body_mass"),
     ("robot.half_axle: -0.1", "robot.half_axle"),
     ("controller.control_point: 0.0", "controller.control_point"),
     ("formation.offsets_x: [0.0, -0.5]", "formation.offsets_x"),
     ("trajectory.center: [0.0, .nan]", "trajectory.center"),
     ("robot.wheel_radiuss: 0.025", "robot.wheel_radiuss"),
     ("trajectory.type: spiral", "trajectory.type"),
     ("formation.shape: blob", "formation.shape"),
     ("scenario.time_mode: fast", "scenario.time_mode"),
     ("noise.seed: 1.0", "noise.seed")],
)
def test_bad_values_in_files(tmp_path: Path, body: str, name: str) -> None:
    path = write(tmp_path, ros_file(body))
    with pytest.raises(ParameterError) as info:
        load_settings(config=path)
    assert info.value.name == name
