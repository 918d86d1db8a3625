"""The parameter schema: every parameter of the scenario, the recorder and the player.

One :class:`ParamSpec` per parameter (ROS name, type, default, description with units, the
bounds and choices the loader enforces). The defaults live here only: the core's dataclasses
take theirs from :func:`default`, and :func:`check_value` is the one check of a single value
(type, finiteness, choices, minimum) with the one error wording (``parameter 'NAME': must be
...``). The scenario loader (:mod:`ddmr_formation_ros.settings`) adds the checks that relate
parameters to each other; nodes register the bounds as ``ros2 param describe`` ranges;
docs/parameters.md is generated from the tables (``python -m ddmr_formation_ros.params``).

Nothing here imports ROS or the core's numerics (the core imports this module).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import Any

from .core.errors import ParameterError

DOUBLE, INTEGER, STRING, BOOL, DOUBLES, STRINGS = (
    "double",
    "integer",
    "string",
    "bool",
    "double_array",
    "string_array",
)
TIME_MODES = ("lockstep", "realtime")
CONTROLLER_MODES = ("virtual_structure", "leader_follower")
ESTIMATORS = ("ekf", "none")
EXECUTORS = ("single_threaded", "events")
TRAJECTORY_TYPES = ("circle", "figure_eight", "line", "lemniscate")
SHAPES = ("custom", "triangle", "line", "wedge", "diamond", "polygon")
"""Formation shapes: custom (formation.offsets_x/y) and the named ones (core.formation)."""
COMPRESSIONS = ("none", "zstd")


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter: its ROS name, type, default and a description with units."""

    name: str
    type: str
    default: Any
    description: str
    minimum: float | None = None
    """The smallest value the loader accepts (None: no bound). :func:`check_type` enforces
    it, and the nodes register it as the parameter's range (``ros2 param describe``)."""
    strict: bool = False
    """True when ``minimum`` itself is refused (> minimum rather than >= minimum)."""
    choices: tuple[str, ...] = ()
    """The values a string parameter may take (empty: any)."""
    finite: bool = True
    """False when a double may be +inf (e.g. wait forever); NaN is never accepted."""


_P = ParamSpec
PARAMETERS: tuple[ParamSpec, ...] = (  # the scenario's
    _P("scenario.name", STRING, "custom", "Scenario name, written into the bag's metadata"),
    _P("scenario.duration", DOUBLE, 188.5, "Simulated time of the run (s), > 0"),
    _P("scenario.control_period", DOUBLE, 0.01, "Control period D and lockstep step (s), > 0"),
    _P("scenario.integration_step", DOUBLE, 0.001, "RK4 substep of the plant (s), > 0"),
    _P("scenario.time_mode", STRING, "lockstep", "lockstep (sim time, deterministic) or realtime",
       choices=TIME_MODES),
    _P(
        "scenario.step_timeout",
        DOUBLE,
        10.0,
        "Lockstep: how long a node waits for an input before it gives up (s), > 0",
    ),
    _P(
        "scenario.pace",
        DOUBLE,
        0.0,
        "Lockstep: run at most this many times real time (0 = as fast as possible), >= 0; "
        "scenario.control_period / pace must stay below scenario.step_timeout",
    ),
    _P(
        "formation.marker_period",
        DOUBLE,
        0.1,
        "Publish /formation/markers every this many seconds of sim time (0 = every step)",
    ),
    _P(
        "formation.tf_period",
        DOUBLE,
        0.0,
        "Publish /tf every this many seconds of sim time (0 = every step), >= 0",
    ),
    _P(
        "graph.record",
        BOOL,
        False,
        "Lockstep: a recorder takes part, so every publisher waits for it before step 0",
    ),
    _P(
        "graph.start_timeout",
        DOUBLE,
        60.0,
        "Lockstep: how long a node waits for its peers to be matched before step 0 (s)",
    ),
    _P("graph.executor", STRING, "events",
       "rclpy executor: events (EventsExecutor, about 3x faster here) or single_threaded",
       choices=EXECUTORS),
    _P(
        "graph.input_timeout",
        DOUBLE,
        0.1,
        "Real time: a controller whose inputs are older than this commands zero torque (s)",
    ),
    _P("robot.wheel_radius", DOUBLE, 0.025, "Wheel radius r (m), > 0"),
    _P("robot.half_axle", DOUBLE, 0.1, "Half the axle length b, wheel centre to A (m), > 0"),
    _P("robot.com_offset", DOUBLE, 0.05, "Distance d from A forward to the centre of mass (m)"),
    _P("robot.body_mass", DOUBLE, 3.0, "Body mass m_c without wheels (kg), > 0"),
    _P("robot.wheel_mass", DOUBLE, 0.01, "Mass m_w of one wheel with its motor (kg), >= 0"),
    _P(
        "robot.body_inertia",
        DOUBLE,
        0.0327,
        "Body inertia I_c about the vertical through C (kg m^2)",
    ),
    _P("robot.wheel_inertia", DOUBLE, 3.125e-6, "Wheel inertia I_w about its axle (kg m^2), > 0"),
    _P(
        "robot.wheel_diameter_inertia",
        DOUBLE,
        1.575e-6,
        "Wheel inertia I_m about a diameter (kg m^2), >= 0",
    ),
    _P("robot.max_wheel_torque", DOUBLE, 0.0, "Motor torque limit (N m); 0 = no limit"),
    _P("disturbance.coulomb_friction", DOUBLE, 0.0, "Coulomb friction c_cu per wheel (N m)"),
    _P("disturbance.viscous_friction", DOUBLE, 0.0, "Viscous friction c_v per wheel (N m s/rad)"),
    _P("noise.position_stddev", DOUBLE, 0.0, "Measured position noise sigma on x and y (m)"),
    _P("noise.heading_stddev", DOUBLE, 0.0, "Measured heading noise sigma (rad)"),
    _P("noise.wheel_speed_stddev", DOUBLE, 0.0, "Measured wheel speed noise sigma (rad/s)"),
    _P("noise.seed", INTEGER, 1, "Base seed; robot i draws from the stream (seed, i)"),
    _P("push.robot", STRING, "", "Robot that gets pushed ('' = no push)"),
    _P("push.start", DOUBLE, 0.0, "Push start time (s)"),
    _P("push.duration", DOUBLE, 0.0, "Push duration (s); 0 = no push"),
    _P("push.torque", DOUBLES, [0.0, 0.0], "Push torque on [right, left] wheel (N m)"),
    _P("trajectory.type", STRING, "circle", "circle, figure_eight, line or lemniscate",
       choices=TRAJECTORY_TYPES),
    _P(
        "trajectory.amplitude",
        DOUBLES,
        [4.0, 4.0],
        "circle/figure_eight: [ax, ay] in x = ax sin(s/tx), y = ay cos(s/ty) (m); "
        "lemniscate: [a, unused]",
    ),
    _P(
        "trajectory.time_scale",
        DOUBLES,
        [30.0, 30.0],
        "circle/figure_eight: [tx, ty] (s); lemniscate: [T, unused], one lap 2 pi T",
    ),
    _P("trajectory.center", DOUBLES, [0.0, 0.0], "Centre (or the line's start) [x, y] (m)"),
    _P("trajectory.speed", DOUBLE, 0.5, "line: speed (m/s), > 0"),
    _P("trajectory.heading", DOUBLE, 0.0, "line: direction (rad)"),
    _P(
        "formation.robots",
        STRINGS,
        ["robot1", "robot2", "robot3"],
        "Robot names (= namespaces); the first is the leader",
    ),
    _P("formation.shape", STRING, "custom", "custom (offsets_x/y) or " + ", ".join(SHAPES[1:]),
       choices=SHAPES),
    _P("formation.size", DOUBLE, 0.5, "Size of a named shape (m), > 0"),
    _P(
        "formation.offsets_x",
        DOUBLES,
        [0.0, -0.5, -0.5],
        "custom shape: slot x offsets in the structure frame, forward (m)",
    ),
    _P(
        "formation.offsets_y",
        DOUBLES,
        [0.0, 0.5, -0.5],
        "custom shape: slot y offsets in the structure frame, left (m)",
    ),
    _P(
        "formation.feedback_gain",
        DOUBLE,
        0.0,
        "Formation feedback K_F in ds/dt = 1/(1 + K_F E) (1/m); 0 = off",
    ),
    _P("formation.morph_shape", STRING, "", "Shape to morph into ('' = no morph)"),
    _P("formation.morph_size", DOUBLE, 0.5, "Size of the shape morphed into (m)"),
    _P("formation.morph_start", DOUBLE, 0.0, "Structure time at which the morph starts (s)"),
    _P("formation.morph_duration", DOUBLE, 10.0, "Duration of the morph (s), > 0"),
    _P("controller.mode", STRING, "virtual_structure",
       "Controller mode: virtual_structure (every robot tracks its slot of the structure) or "
       "leader_follower (followers track a slot at their offset from the leader's measured "
       "odometry, separation-bearing; the leader tracks its structure slot)",
       choices=CONTROLLER_MODES),
    _P("controller.control_point", DOUBLE, 0.05, "Distance l of the control point ahead of A (m)"),
    _P("controller.outer_gain", DOUBLES, [30.0, 30.0],
       "Outer-loop gain K = diag(kx, ky) (1/s), lockstep"),
    _P("controller.kp", DOUBLE, 2500.0, "CTC wheel-angle gain K_p (1/s^2), lockstep"),
    _P("controller.kd", DOUBLE, 120.0, "CTC wheel-speed gain K_d (1/s), lockstep"),
    _P("controller.realtime.outer_gain", DOUBLES, [20.0, 20.0],
       "Outer-loop gain K (1/s) in real-time mode (delay-tolerant set)"),
    _P("controller.realtime.kp", DOUBLE, 900.0, "CTC K_p (1/s^2) in real-time mode"),
    _P("controller.realtime.kd", DOUBLE, 30.0, "CTC K_d (1/s) in real-time mode"),
    _P("controller.spring", DOUBLE, 0.0, "Virtual-structure spring k_S on the control point (N/m)"),
    _P("controller.damper", DOUBLE, 0.0, "Virtual-structure damper k_D (N s/m)"),
    _P("estimator.type", STRING, "ekf",
       "Pose the controller acts on: ekf (Kalman filter fusing the exact wheel encoders with "
       "the noisy odometry pose; off while the noise is zero) or none (the measured pose)",
       choices=ESTIMATORS),
    _P("estimator.position_process_stddev", DOUBLE, 1e-6,
       "EKF process noise q_p: dead-reckoning position error per control period (m), > 0"),
    _P("estimator.heading_process_stddev", DOUBLE, 1e-6,
       "EKF process noise q_theta: dead-reckoning heading error per control period (rad), > 0"),
)
# The bounds the loader enforces whatever the other parameters say (a bound that depends on
# another parameter, such as integration_step <= control_period, stays in the loader's code).
_POSITIVE = (
    "scenario.duration", "scenario.control_period", "scenario.integration_step",
    "scenario.step_timeout", "graph.start_timeout", "graph.input_timeout",
    "robot.wheel_radius", "robot.half_axle", "robot.body_mass", "robot.body_inertia",
    "robot.wheel_inertia", "controller.control_point",
    "estimator.position_process_stddev", "estimator.heading_process_stddev",
)
_NONNEGATIVE = (
    "scenario.pace", "formation.marker_period", "formation.tf_period", "robot.com_offset",
    "robot.wheel_mass",
    "robot.wheel_diameter_inertia", "robot.max_wheel_torque", "disturbance.coulomb_friction",
    "disturbance.viscous_friction", "noise.position_stddev", "noise.heading_stddev",
    "noise.wheel_speed_stddev", "noise.seed", "push.start", "push.duration",
    "formation.feedback_gain", "controller.kp", "controller.kd", "controller.realtime.kp",
    "controller.realtime.kd", "controller.spring", "controller.damper",
)
PARAMETERS = tuple(
    replace(p, minimum=0.0, strict=p.name in _POSITIVE)
    if p.name in _POSITIVE or p.name in _NONNEGATIVE else p
    for p in PARAMETERS
)
SPECS: dict[str, ParamSpec] = {p.name: p for p in PARAMETERS}
"""The scenario's parameters by name: what every node of the graph declares."""

RECORDER_PARAMETERS: tuple[ParamSpec, ...] = (
    _P("bag.path", STRING, "", "Bag directory to create (must not hold a bag); required"),
    _P("bag.exclude", STRING, "^/rosout$", "Regular expression of topics not to record"),
    SPECS["scenario.time_mode"],
    _P("bag.max_bag_size", INTEGER, 0,
       "Start a new bag file once the current one holds this many bytes (0 = no split)",
       minimum=0.0),
    _P("bag.max_bag_duration", DOUBLE, 0.0,
       "Start a new bag file for a message this many seconds after the file's first "
       "(log time; 0 = no split)", minimum=0.0),
    _P("bag.chunk_size", INTEGER, 768 * 1024,  # mcap's DefaultChunkSize, rosbag2's default
       "Close and write an MCAP chunk once it holds this many bytes (uncompressed); "
       "a crash loses at most the chunk being filled", minimum=0.0, strict=True),
    _P("bag.compression", STRING, "none", "MCAP chunk compression: none or zstd",
       choices=COMPRESSIONS),
    _P("bag.custom_data", STRING, "", "The bag's metadata custom_data: a JSON object of "
       "strings (scenario, parameters, seed, version, command); '' = none"),
)
"""The parameters of bag_recorder_node (scenario.time_mode is the scenario's)."""

PLAYER_PARAMETERS: tuple[ParamSpec, ...] = (
    _P("bag.path", STRING, "", "Bag to play: a rosbag2 directory or a single .mcap file; "
       "required"),
    _P("play.rate", DOUBLE, 1.0,
       "Playback speed factor (log-time differences are divided by it), > 0",
       minimum=0.0, strict=True),
    _P("play.loop", BOOL, False, "Start again from the start offset at the end of the bag"),
    _P("play.clock", DOUBLE, 0.0,
       "Publish /clock from the bag's log time at this rate (Hz); 0 = no clock", minimum=0.0),
    _P("play.topics", STRINGS, [], "Exact names of the topics to play ('' or [] = all)"),
    _P("play.regex", STRING, "", "Also play topics matching this regular expression ('' = none)"),
    _P("play.exclude_topics", STRINGS, [], "Exact names of topics not to play"),
    _P("play.exclude_regex", STRING, "",
       "Do not play topics matching this regular expression ('' = none)"),
    _P("play.start_offset", DOUBLE, 0.0,
       "Start this long after the bag's first message (s), >= 0", minimum=0.0),
    _P("play.remap", STRINGS, [], "Topic renames OLD:=NEW (a string or a string array)"),
    _P("play.start_paused", BOOL, False,
       "Start paused; resume with the ~/resume service or the space key"),
    _P("play.wait_for_subscribers", DOUBLE, 0.0,
       "Wait up to this long for every publisher to have a subscriber (s); 0 = do not wait, "
       ".inf = forever", minimum=0.0, finite=False),
)
"""The parameters of bag_player_node (the string arrays also take one string, '' = none)."""

TABLES: dict[str, tuple[ParamSpec, ...]] = {
    "scenario": PARAMETERS, "bag_recorder_node": RECORDER_PARAMETERS,
    "bag_player_node": PLAYER_PARAMETERS,
}
"""Every parameter table by whom it belongs to (docs/parameters.md shows each)."""
def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _as_float(v: int | float) -> float:
    """float(v), or inf for an integer too large for a double (float() raises OverflowError)."""
    try:
        return float(v)
    except OverflowError:
        return math.inf if v > 0 else -math.inf


def _show(v: Any) -> str:
    """repr(v) for messages, shortened (a huge integer has a huge, or even no, repr)."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 10**30:
        return f"an integer of about 1e{abs(v).bit_length() * math.log10(2):.0f}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_show(a) for a in v) + "]"
    return repr(v)


def check_type(spec: ParamSpec, value: Any) -> Any:
    """Return value converted to the spec's type, or raise ParameterError naming it."""
    t = spec.type
    bad = ParameterError(spec.name, f"must be {_article(t)}, got {_show(value)}")
    if t == DOUBLE:
        if not _is_number(value):
            raise bad
        number = _as_float(value)
        if math.isnan(number) or (spec.finite and not math.isfinite(number)):
            raise ParameterError(spec.name, f"must be finite, got {_show(value)}")
        return number
    if t == INTEGER:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad
        return value
    if t == STRING:
        if not isinstance(value, str):
            raise bad
        return value
    if t == BOOL:
        if not isinstance(value, bool):
            raise bad
        return value
    if t in (DOUBLES, STRINGS):
        if not isinstance(value, (list, tuple)):
            raise bad
        ok = _is_number if t == DOUBLES else (lambda v: isinstance(v, str))
        if not all(ok(v) for v in value):
            raise bad
        if t == DOUBLES:
            numbers = [_as_float(v) for v in value]
            if not all(math.isfinite(v) for v in numbers):
                raise ParameterError(spec.name, f"must hold finite numbers, got {_show(value)}")
            return numbers
        return list(value)
    raise AssertionError(t)


def check_value(spec: ParamSpec, value: Any) -> Any:
    """value converted to the spec's type and checked against its choices and minimum, or
    ParameterError naming the spec: the one check of a single parameter, used by the settings
    loader, the recorder, the player and the core's dataclasses."""
    value = check_type(spec, value)
    if spec.choices and value not in spec.choices:
        raise ParameterError(
            spec.name, f"must be one of {', '.join(spec.choices)}, got {value!r}")
    return _check_minimum(spec, value)


def check(name: str, value: Any) -> Any:
    """:func:`check_value` of the parameter called ``name`` (any table)."""
    return check_value(_BY_NAME[name], value)


def default(name: str) -> Any:
    """The schema's default of the parameter called ``name`` (a list as a tuple), for the
    dataclasses that offer one."""
    value = _BY_NAME[name].default
    return tuple(value) if isinstance(value, list) else value


def did_you_mean(word: str, known: Iterable[str]) -> str:
    """``' (did you mean X?)'`` for the closest of ``known`` to a misspelt ``word``
    (difflib), or '' when none is close."""
    close = difflib.get_close_matches(word, list(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def markdown_table(specs: Iterable[ParamSpec]) -> str:
    """A Markdown table of parameters (name, type, default, description), as
    docs/parameters.md shows them."""
    rows = ["| parameter | type | default | meaning (units) |", "|---|---|---|---|"]
    rows += [table_row(p) for p in specs]
    return "\n".join(rows)


def table_row(spec: ParamSpec) -> str:
    """One parameter's row of :func:`markdown_table`."""
    return f"| `{spec.name}` | {spec.type} | `{spec.default}` | {spec.description} |"


def _check_minimum(spec: ParamSpec, value: Any) -> Any:
    """value, or ParameterError naming the spec when it is below the spec's minimum."""
    if spec.minimum is None:
        return value
    if spec.strict and not value > spec.minimum:
        raise ParameterError(spec.name, f"must be > {spec.minimum:g}, got {_show(value)}")
    if not value >= spec.minimum:
        raise ParameterError(spec.name, f"must be >= {spec.minimum:g}, got {_show(value)}")
    return value


def _article(t: str) -> str:
    return {
        DOUBLE: "a number",
        INTEGER: "an integer",
        STRING: "a string",
        BOOL: "true or false",
        DOUBLES: "a list of numbers",
        STRINGS: "a list of strings",
    }[t]


_BY_NAME: dict[str, ParamSpec] = {
    p.name: p for table in (PLAYER_PARAMETERS, RECORDER_PARAMETERS, PARAMETERS) for p in table
}


def main() -> None:
    """Print docs/parameters.md's tables (the scenario's, the recorder's, the player's)."""
    for owner, specs in TABLES.items():
        print(f"<!-- {owner} -->")
        print(markdown_table(specs))
        print()


if __name__ == "__main__":
    main()
