"""Scenario settings: one loader from a ROS 2 parameter file (or node parameters) to typed values.

Every entry point uses it: ``simulate``, the launcher and every node, so a parameter means the
same thing everywhere. Parameters are flat ROS names with dots (``robot.wheel_radius``); in a
parameter file they sit under ``/**: ros__parameters:`` (nested maps are flattened with dots).
``PARAMETERS`` (:mod:`ddmr_formation_ros.params`, re-exported here) is the schema: name,
type, default, bounds and description of each one; nodes declare exactly these, with the
descriptions, and hand the values back to :func:`settings_from_values`, which checks each
value against its spec and then the rules that relate parameters to each other.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .core.control import Controller, ControllerGains, CtcController, LeaderFollowerController
from .core.errors import ParameterError
from .core.estimator import EstimatorSettings, PoseEstimator
from .core.formation import SHAPES, Formation, VirtualStructure, shape_offsets
from .core.noise import MeasurementNoise, NoiseSettings
from .core.plant import Friction, Plant, PlantState, Push
from .core.robot import RobotParams
from .core.stepper import Link, RobotUnit, TeamStepper
from .core.trajectory import Trajectory, make_trajectory
from .params import (  # noqa: F401  (re-exported: the schema as the loader's users know it)
    BOOL,
    CONTROLLER_MODES,
    DOUBLE,
    DOUBLES,
    ESTIMATORS,
    EXECUTORS,
    INTEGER,
    PARAMETERS,
    SPECS,
    STRING,
    STRINGS,
    TIME_MODES,
    ParamSpec,
    check_type,
    check_value,
    did_you_mean,
)

LIVE_GAINS = ("outer_gain", "kp", "kd")
"""The gains of one set (``controller.`` + name in lockstep, ``controller.realtime.`` + name
in real time)."""
LIVE_CONTROLLER = ("controller.spring", "controller.damper",
                   "estimator.position_process_stddev", "estimator.heading_process_stddev")
"""Controller parameters that may change while it runs, besides its active gain set."""
LIVE_PLANNER = ("formation.feedback_gain",)
"""Planner parameters that may change while it runs."""


@dataclass(frozen=True, slots=True)
class ScenarioSettings:
    """Run-wide settings: name, duration (s), periods (s), time mode, lockstep timeout (s) and
    lockstep pace (times real time)."""

    name: str
    duration: float
    control_period: float
    integration_step: float
    time_mode: str
    step_timeout: float
    marker_period: float
    tf_period: float
    pace: float = 0.0
    """Lockstep: at most this many times real time (sim s per wall s); 0 = as fast as possible."""

    @property
    def period_ns(self) -> int:
        """The control period in integer nanoseconds (stamps are k * period_ns)."""
        return round(self.control_period * 1e9)

    @property
    def steps(self) -> int:
        """Number of control periods in the run: the last stamp is steps * period_ns."""
        return round(self.duration / self.control_period)


@dataclass(frozen=True, slots=True)
class GraphSettings:
    """How the nodes of the graph run: recorder taking part, timeouts (s), executor."""

    record: bool
    start_timeout: float
    executor: str
    input_timeout: float


@dataclass(frozen=True, slots=True)
class Settings:
    """Everything a scenario says, validated and typed."""

    scenario: ScenarioSettings
    graph: GraphSettings
    robot: RobotParams
    max_wheel_torque: float
    friction: Friction
    noise: NoiseSettings
    push_robot: str
    push: Push
    trajectory: Trajectory
    formation: Formation
    feedback_gain: float
    controller_mode: str
    gains: ControllerGains
    estimator: EstimatorSettings | None
    values: Mapping[str, Any]

    @property
    def robots(self) -> tuple[str, ...]:
        """Robot names, leader first."""
        return self.formation.robots

    def robot_index(self, robot: str) -> int:
        """Position of a robot in the formation (0 = leader)."""
        try:
            return self.formation.robots.index(robot)
        except ValueError:
            raise ParameterError(
                "formation.robots", f"robot {robot!r} is not in {list(self.formation.robots)}"
            ) from None

    def changed(self, updates: Mapping[str, Any]) -> Settings:
        """These settings with some values changed, validated as a whole by the same loader.

        Raises:
            ParameterError: one line naming the first parameter at fault.
        """
        return settings_from_values({**self.values, **updates})

    def push_for(self, robot: str) -> Push | None:
        """The push acting on this robot, if any."""
        return self.push if self.push_robot == robot else None

    def virtual_structure(self) -> VirtualStructure:
        """A fresh virtual structure at s = 0."""
        return VirtualStructure(
            self.trajectory, self.formation, self.scenario.control_period, self.feedback_gain
        )

    def initial_state(self, robot: str) -> PlantState:
        """Where a robot starts: at rest on its slot, with the structure's initial heading."""
        vs = self.virtual_structure()
        slot = vs.initial_slots()[self.robot_index(robot)]
        return PlantState(slot.x, slot.y, vs.initial_heading())

    def robot_unit(self, robot: str) -> RobotUnit:
        """The plant of one robot with its sensors, at its initial state."""
        plant = Plant(
            self.robot,
            self.initial_state(robot),
            self.friction,
            self.max_wheel_torque,
            self.scenario.integration_step,
            self.push_for(robot),
        )
        return RobotUnit(plant, MeasurementNoise(self.noise, self.robot_index(robot), self.robot))

    def controller(self, robot: str, model: RobotParams | None = None) -> Controller:
        """The controller of one robot (it knows the robot's model, never the friction).

        In leader_follower mode every robot but the leader (the first) gets a
        LeaderFollowerController with its offset from the leader, o_i - o_leader (m).
        ``model``: the robot parameters the controller believes in, when not the true ones
        (a model-error study).
        """
        i = self.robot_index(robot)
        estimator = None if self.estimator is None else PoseEstimator(self.robot, self.estimator)
        ctc = CtcController(
            model or self.robot, self.gains, self.scenario.control_period, self.max_wheel_torque,
            estimator,
        )
        if self.controller_mode != "leader_follower" or i == 0:
            return ctc
        (lx, ly), (ox, oy) = self.formation.offsets[0], self.formation.offsets[i]
        return LeaderFollowerController(ctc, (ox - lx, oy - ly), leader_index=0)

    def stepper(self, link: Link | None = None) -> TeamStepper:
        """The whole team in lockstep, at step 0 (``link``: see TeamStepper)."""
        return TeamStepper(
            [self.robot_unit(r) for r in self.robots],
            self.virtual_structure(),
            [self.controller(r) for r in self.robots],
            self.scenario.control_period,
            self.scenario.steps,
            link,
        )


def _choice(name: str, value: str, choices: tuple[str, ...]) -> str:
    """value, or ParameterError when it is not one of choices (a rule the schema cannot
    say alone, e.g. the shapes a morph may go to)."""
    if value not in choices:
        raise ParameterError(name, f"must be one of {', '.join(choices)}, got {value!r}")
    return value


def _positive(name: str, value: float) -> float:
    if not value > 0:
        raise ParameterError(name, f"must be > 0, got {value!r}")
    return value


NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
"""What a scenario or robot name may be: a ROS name token (letters, digits, underscores, a
letter first). Names become namespaces, topics and file names (``runs/<scenario>-<time>``,
log files), so no ``/``, ``..`` or other character can lead a path out of its directory."""


def _name(name: str, value: str) -> str:
    if not NAME_PATTERN.fullmatch(value):
        raise ParameterError(
            name, f"must be a name of letters, digits and underscores, a letter first "
            f"(as a ROS name), got {value!r}"
        )
    return value


def _pair(name: str, values: list[float]) -> tuple[float, float]:
    if len(values) != 2:
        raise ParameterError(name, f"must hold 2 numbers, got {len(values)}")
    return values[0], values[1]


# -- building settings ----------------------------------------------------------------------
def settings_from_values(values: Mapping[str, Any]) -> Settings:
    """Validate flat parameter values (missing ones take their defaults) into Settings.

    Raises:
        ParameterError: one line naming the first parameter at fault.
    """
    for name in values:
        if name not in SPECS:
            raise ParameterError(name, "unknown parameter" + did_you_mean(name, SPECS))
    v = {p.name: check_value(p, values.get(p.name, p.default)) for p in PARAMETERS}
    # Each value is checked against its spec (type, choices, bounds); what follows are the
    # rules that relate parameters to each other or hold for one choice only.
    period, duration = v["scenario.control_period"], v["scenario.duration"]
    if round(duration / period) < 1:
        raise ParameterError(
            "scenario.duration",
            f"must be at least one scenario.control_period ({period}), got {duration}",
        )
    substep = v["scenario.integration_step"]
    if substep > period:
        raise ParameterError(
            "scenario.integration_step",
            f"must be <= scenario.control_period ({period}), got {substep}",
        )
    step_timeout, pace = v["scenario.step_timeout"], v["scenario.pace"]
    if pace > 0 and period / pace >= step_timeout:
        raise ParameterError(
            "scenario.pace",
            f"must be > scenario.control_period / scenario.step_timeout ({period / step_timeout:g}"
            f"): a step of {period / pace:g} s wall time would time the nodes out, got {pace!r}",
        )
    scenario = ScenarioSettings(
        name=_name("scenario.name", v["scenario.name"]),
        duration=duration,
        control_period=period,
        integration_step=substep,
        time_mode=v["scenario.time_mode"],
        step_timeout=step_timeout,
        marker_period=v["formation.marker_period"],
        tf_period=v["formation.tf_period"],
        pace=pace,
    )
    robot = RobotParams(
        **{
            k.split(".", 1)[1]: v[k]
            for k in SPECS
            if k.startswith("robot.") and k != "robot.max_wheel_torque"
        }
    )
    max_torque = v["robot.max_wheel_torque"]
    friction = Friction(v["disturbance.coulomb_friction"], v["disturbance.viscous_friction"])
    noise = NoiseSettings(
        v["noise.position_stddev"],
        v["noise.heading_stddev"],
        v["noise.wheel_speed_stddev"],
        v["noise.seed"],
    )
    robots = tuple(_name("formation.robots", r) for r in v["formation.robots"])
    if not robots:
        raise ParameterError("formation.robots", "must name at least one robot, got []")
    offsets = _offsets(v, "formation.shape", "formation.size", robots, custom=True)
    target = None
    if v["formation.morph_shape"]:
        target = _offsets(v, "formation.morph_shape", "formation.morph_size", robots, custom=False)
    formation = Formation(
        robots, offsets, target, v["formation.morph_start"], v["formation.morph_duration"]
    )
    push_robot = v["push.robot"]
    if push_robot and push_robot not in robots:
        raise ParameterError("push.robot", f"{push_robot!r} is not one of {list(robots)}")
    push = Push(v["push.start"], v["push.duration"], *_pair("push.torque", v["push.torque"]))
    trajectory = make_trajectory(
        v["trajectory.type"],
        _pair("trajectory.amplitude", v["trajectory.amplitude"]),
        _pair("trajectory.time_scale", v["trajectory.time_scale"]),
        _pair("trajectory.center", v["trajectory.center"]),
        v["trajectory.speed"],
        v["trajectory.heading"],
    )
    # Lockstep has no delay; in real time a command may act up to a period late, which the
    # lockstep gains do not tolerate (docs/tuning.md): each mode has its own set.
    # Both sets are checked whatever the mode, each value under its own name.
    gain_sets = {prefix: _gain_set(v, prefix) for prefix in ("controller.", "controller.realtime.")}
    gains = ControllerGains(
        v["controller.control_point"],
        *gain_sets[gain_prefix(scenario.time_mode)],
        v["controller.spring"],
        v["controller.damper"],
    )
    feedback_gain = v["formation.feedback_gain"]
    graph = GraphSettings(
        record=v["graph.record"],
        start_timeout=v["graph.start_timeout"],
        executor=v["graph.executor"],
        input_timeout=v["graph.input_timeout"],
    )
    return Settings(
        scenario=scenario,
        graph=graph,
        robot=robot,
        max_wheel_torque=max_torque,
        friction=friction,
        noise=noise,
        push_robot=push_robot,
        push=push,
        trajectory=trajectory,
        formation=formation,
        feedback_gain=feedback_gain,
        controller_mode=_controller_mode(v),
        gains=gains,
        estimator=_estimator(v, noise),
        values=v,
    )


def gain_prefix(time_mode: str) -> str:
    """The gain set a controller runs in this time mode: ``controller.`` (lockstep) or
    ``controller.realtime.``."""
    return "controller." if time_mode == "lockstep" else "controller.realtime."


def live_parameters(role: str, time_mode: str) -> tuple[str, ...]:
    """The parameters a node may change while it runs (``ros2 param set``); every other one
    is read-only once the node has started.

    ``role`` is ``controller`` (its active gain set, the virtual-structure spring and damper
    and the estimator's process noise), ``planner`` (the formation feedback gain) or anything
    else (a plant: none, the robot's physics is the world, not a tuning knob).
    """
    if role == "controller":
        prefix = gain_prefix(time_mode)
        return (*(prefix + g for g in LIVE_GAINS), *LIVE_CONTROLLER)
    if role == "planner":
        return LIVE_PLANNER
    return ()


def unused_gain_note(name: str, time_mode: str) -> str:
    """'' or, for a gain of the set this time mode does not run, a sentence saying which
    parameter the controller uses instead (for the parameter's description)."""
    for prefix in ("controller.", "controller.realtime."):
        gain = name.removeprefix(prefix)
        if gain in LIVE_GAINS and prefix != gain_prefix(time_mode):
            mode = "real time" if time_mode == "realtime" else "lockstep"
            return (f"Not used in {mode}: the controller runs {gain_prefix(time_mode)}{gain} "
                    "(read-only here)")
    return ""


def _gain_set(v: Mapping[str, Any], prefix: str) -> tuple[tuple[float, float], float, float]:
    """One gain set (``controller.`` or ``controller.realtime.``): outer_gain [kx, ky] (1/s,
    each > 0: a bound no ROS range can say of an array), kp (1/s^2) and kd (1/s), whose
    bounds the schema checks; ParameterError names the exact parameter."""
    name = f"{prefix}outer_gain"
    kx, ky = _pair(name, v[name])
    return (_positive(name, kx), _positive(name, ky)), v[f"{prefix}kp"], v[f"{prefix}kd"]


def _estimator(v: Mapping[str, Any], noise: NoiseSettings) -> EstimatorSettings | None:
    """estimator.*, checked: the EKF's settings (it assumes the scenario's measurement noise,
    as the controller assumes the robot's mass: the sensors' data sheet), None for 'none'."""
    if v["estimator.type"] == "none":
        return None
    return EstimatorSettings(
        noise.position_stddev, noise.heading_stddev,
        v["estimator.position_process_stddev"], v["estimator.heading_process_stddev"],
    )


def _controller_mode(v: Mapping[str, Any]) -> str:
    """controller.mode, checked; leader_follower keeps fixed offsets (no morph)."""
    mode = v["controller.mode"]
    if mode == "leader_follower" and v["formation.morph_shape"]:
        raise ParameterError(
            "formation.morph_shape", "must be '' with controller.mode leader_follower"
        )
    return mode


def _offsets(
    v: Mapping[str, Any], shape_key: str, size_key: str, robots: tuple[str, ...], custom: bool
) -> tuple[tuple[float, float], ...]:
    shape = v[shape_key]
    if custom and shape == "custom":
        xs, ys = v["formation.offsets_x"], v["formation.offsets_y"]
        for key, arr in (("formation.offsets_x", xs), ("formation.offsets_y", ys)):
            if len(arr) != len(robots):
                raise ParameterError(
                    key,
                    f"needs {len(robots)} values (one per robot in formation.robots), "
                    f"got {len(arr)}",
                )
        return tuple(zip(xs, ys, strict=True))
    _choice(shape_key, shape, SHAPES[1:])
    return tuple(shape_offsets(shape, len(robots), _positive(size_key, v[size_key])))


# -- parameter files --------------------------------------------------------------------------
class _ParamLoader(yaml.SafeLoader):
    """PyYAML's safe loader, but numbers in exponent form without a dot (``1e-3``, ``2E5``)
    are floats, as ROS 2's parameter parser reads them (PyYAML's YAML 1.1 rules make them
    strings, so ``integration_step: 1e-3`` would be rejected as "not a number")."""


_ParamLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)
# ROS 2 (rcl's parser, strtod) also reads nan, inf and infinity, in any case, as doubles:
# ``-p robot.body_mass:=nan`` is a NaN for a node, so it is one here too ("must be finite").
_ParamLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[nN][aA][nN]|[iI][nN][fF](?:[iI][nN][iI][tT][yY])?)$"),
    list("-+nNiI"),
)


def parse_yaml(text: str) -> Any:
    """Parse YAML text (a parameter file or a ``-p`` value) as ROS 2 reads parameter values.

    Raises:
        yaml.YAMLError: the text is not YAML.
    """
    return yaml.load(text, Loader=_ParamLoader)  # a SafeLoader subclass: safe


def _flatten(prefix: str, tree: Mapping[str, Any], out: dict[str, Any], source: str) -> None:
    for key, value in tree.items():
        if not isinstance(key, str):
            raise ParameterError(f"{prefix}{key}", f"parameter names must be strings in {source}")
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            _flatten(name + ".", value, out, source)
        else:
            out[name] = value


def read_parameter_file(path: str | Path) -> dict[str, Any]:
    """Flat parameter values from a ROS 2 parameter file (safe YAML loader).

    Every node section's ``ros__parameters`` is read (``/**`` and any node name); a name set in
    two sections must agree. Raises ParameterError naming the file on any problem.
    """
    path = Path(path)
    label = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError("--config", f"parameter file {label} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError("--config", f"cannot read parameter file {label}: {exc}") from None
    try:
        doc = parse_yaml(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        line = f" at line {where.line + 1}" if where is not None else ""
        problem = getattr(exc, "problem", None)  # e.g. a !!python/object tag: refused
        why = f": {problem}" if problem else ""
        raise ParameterError("--config", f"{label} is not valid YAML{line}{why}") from None
    if not isinstance(doc, Mapping) or not doc:
        raise ParameterError(
            "--config", f"{label} is not a ROS 2 parameter file (no node sections)"
        )
    out: dict[str, Any] = {}
    for node, section in doc.items():
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ParameterError(
                "--config", f"{label}: section {node!r} has no 'ros__parameters' map"
            )
        params = section["ros__parameters"]
        if not isinstance(params, Mapping):
            raise ParameterError("--config", f"{label}: {node}.ros__parameters is not a map")
        flat: dict[str, Any] = {}
        _flatten("", params, flat, label)
        for name, value in flat.items():
            if name in out and out[name] != value:
                raise ParameterError(name, f"set twice with different values in {label}")
            out[name] = value
    return out


def config_dir() -> Path:
    """The folder that holds the scenario files (installed share/ or the source tree's config/)."""
    here = Path(__file__).resolve().parent
    candidates = [here.parent / "config"]
    try:
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("ddmr_formation_ros")) / "config")
    except (ImportError, LookupError, OSError, ValueError):  # no ament (index), not installed
        pass
    import sys

    candidates.append(Path(sys.prefix) / "share" / "ddmr_formation_ros" / "config")
    for c in candidates:
        if c.is_dir():
            return c
    return candidates[0]


def scenario_names() -> list[str]:
    """The scenarios shipped in config/ (file stems)."""
    return sorted(p.stem for p in config_dir().glob("*.yaml"))


def scenario_file(name: str) -> Path:
    """Path of a shipped scenario, or ParameterError listing the known ones."""
    path = config_dir() / f"{name}.yaml"
    if not name or "/" in name or not path.is_file():
        raise ParameterError(
            "--scenario", f"unknown scenario {name!r}{did_you_mean(name, scenario_names())}; "
            f"known: {', '.join(scenario_names())}"
        )
    return path


def load_settings(
    scenario: str | None = None,
    config: str | Path | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> tuple[Settings, Path]:
    """Settings from a shipped scenario name or a parameter file, plus overrides.

    Returns the settings and the parameter file they came from.
    """
    if (scenario is None) == (config is None):
        raise ParameterError("--scenario", "give exactly one of --scenario NAME or --config FILE")
    path = scenario_file(scenario) if scenario is not None else Path(config)
    values = read_parameter_file(path)
    if overrides:
        values.update(overrides)
    return settings_from_values(values), path
