"""Test-session environment for ROS 2.

Runs at import, before any test module imports rclpy:
- ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (unless set): DDS stays on this machine;
- ROS_DOMAIN_ID unique to this test run (unless set): reserved through
  domain_coordinator.domain_id() (a port held open for the whole session), so concurrent test
  runs on one machine do not hear each other; falls back to a pid-derived id in 1..101;
- AMENT_PREFIX_PATH includes sys.prefix, where the ROS wheels put the ament index.
"""

from __future__ import annotations

import contextlib
import os
import sys

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

_prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
if sys.prefix not in _prefixes:
    os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join([sys.prefix, *_prefixes])

_domain_cm: contextlib.AbstractContextManager[int] | None = None
if "ROS_DOMAIN_ID" not in os.environ:
    try:
        from domain_coordinator import domain_id as _domain_id

        _domain_cm = _domain_id()
        os.environ["ROS_DOMAIN_ID"] = str(_domain_cm.__enter__())
    except Exception:  # not installed, or no port free: derive from the pid
        _domain_cm = None
        os.environ["ROS_DOMAIN_ID"] = str(os.getpid() % 101 + 1)


def pytest_unconfigure(config) -> None:
    """Release the reserved domain id at the end of the session."""
    global _domain_cm
    if _domain_cm is not None:
        with contextlib.suppress(Exception):
            _domain_cm.__exit__(None, None, None)
        _domain_cm = None


def pytest_report_header(config) -> str:
    return (
        f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID')} "
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}"
    )


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "slow: takes tens of seconds (colcon build, graphs)")
