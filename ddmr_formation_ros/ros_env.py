"""The environment defaults of every ROS process of the package, set in one place.

Discovery stays on this machine unless the user widens it: when
``ROS_AUTOMATIC_DISCOVERY_RANGE`` is unset (or empty, which ROS 2 would read as SUBNET), it is
set to ``LOCALHOST`` before rclpy starts. A value the user set (``SUBNET``, ``SYSTEM_DEFAULT``,
``OFF``, or ``LOCALHOST``) is kept as is. Every path that starts rclpy calls
:func:`apply_ros_defaults` first: the node executables (also when started alone, as ``ros2 run``
does), the ``ddmr-formation`` CLI (``play``, ``bench``...) and the launcher's children.
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping

DISCOVERY_RANGE = "ROS_AUTOMATIC_DISCOVERY_RANGE"
DEFAULT_DISCOVERY_RANGE = "LOCALHOST"


def apply_ros_defaults(env: MutableMapping[str, str] | None = None) -> MutableMapping[str, str]:
    """Set the defaults in ``env`` (default: this process's ``os.environ``) and return it.

    * ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set to a non-empty value;
    * ``AMENT_PREFIX_PATH`` includes ``sys.prefix``, where the ROS wheels put the ament index.
    """
    if env is None:
        env = os.environ
    if not env.get(DISCOVERY_RANGE):
        env[DISCOVERY_RANGE] = DEFAULT_DISCOVERY_RANGE
    prefixes = env.get("AMENT_PREFIX_PATH", "")
    if sys.prefix not in prefixes.split(os.pathsep):
        env["AMENT_PREFIX_PATH"] = os.pathsep.join(p for p in (sys.prefix, prefixes) if p)
    return env
