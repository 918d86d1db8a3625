"""The graph's topics: names and message types (docs/interfaces.md, Topics).

The types of the per-step messages are their declarations' (:mod:`.schema`); the QoS of each
topic is chosen in :mod:`ddmr_formation_ros.protocol` (``offered_qos_spec``).
"""

from __future__ import annotations

import importlib.util

from . import schema

ODOMETRY = schema.ODOMETRY.type
JOINT_STATE = schema.JOINT_STATE.type
TRAJECTORY = schema.TRAJECTORY.type
CLOCK = schema.CLOCK.type
TIME_REFERENCE = schema.TIME_REFERENCE.type
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
TF_MESSAGE = schema.TF_MESSAGE.type
VECTOR3_STAMPED = schema.VECTOR3_STAMPED.type

# Per-robot topics (relative names, resolved in the robot's namespace) and their types.
GROUND_TRUTH, ODOM, JOINT_STATES, TORQUE_CMD, REFERENCE = (
    "ground_truth",
    "odom",
    "joint_states",
    "wheel_torque_cmd",
    "reference",
)
LEADER_ODOM = "leader_odom"
"""A leader-follower follower's extra lockstep input: the leader's odom (/robot1/odom) of t_k."""
ROBOT_TOPICS: dict[str, str] = {
    GROUND_TRUTH: ODOMETRY,
    ODOM: ODOMETRY,
    JOINT_STATES: JOINT_STATE,
    REFERENCE: TRAJECTORY,
    TORQUE_CMD: JOINT_STATE,
}
TRACKING_ERROR = "tracking_error"
PLANNER_ROBOT_TOPICS: dict[str, str] = {TRACKING_ERROR: VECTOR3_STAMPED}
"""Per-robot topics the planner publishes (it knows every robot's ground truth and slot):
tracking_error, for plots (``protocol.tracking_error_messages``)."""
CLOCK_TOPIC = "/clock"
FORMATION_STATE = "/formation/state"
FORMATION_PROGRESS = "/formation/progress"
FORMATION_MARKERS = "/formation/markers"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
TF_AVAILABLE = importlib.util.find_spec("tf2_msgs") is not None
"""Whether tf2_msgs (TFMessage) is installed: without it no node can publish /tf or /tf_static,
so neither the graph nor ``simulate`` does (they stay byte-identical)."""
GRAPH_TOPICS: dict[str, str] = {
    CLOCK_TOPIC: CLOCK,
    FORMATION_STATE: ODOMETRY,
    FORMATION_PROGRESS: TIME_REFERENCE,
    FORMATION_MARKERS: MARKER_ARRAY,
    **({TF_TOPIC: TF_MESSAGE, TF_STATIC_TOPIC: TF_MESSAGE} if TF_AVAILABLE else {}),
}
"""The planner's topics (lockstep; in real time it publishes no /clock)."""


def robot_topic(robot: str, name: str) -> str:
    """Absolute name of a per-robot topic, e.g. /robot2/odom."""
    return f"/{robot}/{name}"
