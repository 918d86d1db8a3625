"""The shipped scenarios by role, without importing anything heavy (the CLI's help reads them).

:mod:`ddmr_formation_ros.jobs.reproduce` runs them: the paper's four always, the optional ones when
their file is shipped in ``config/``.
"""

from __future__ import annotations

MAIN_SCENARIOS: tuple[str, ...] = ("circle", "circle_disturbed", "eight", "eight_disturbed")
"""The paper's four runs (docs/model.md section 5), in the order of the table."""
PUSH_SCENARIOS: tuple[str, ...] = ("circle_push_vs", "circle_push_vs_open", "circle_push_sbc")
"""A follower pushed off the circle: virtual structure with and without formation feedback,
and leader-follower control (optional)."""
N_ROBOT_SCENARIOS: tuple[str, ...] = ("five_wedge", "ten_polygon")
"""Formations of more than three robots (optional)."""
OTHER_SCENARIOS: tuple[str, ...] = ("morph", "lemniscate")
"""A formation changing shape, and the lemniscate trajectory (optional)."""
OPTIONAL_SCENARIOS: tuple[str, ...] = PUSH_SCENARIOS + N_ROBOT_SCENARIOS + OTHER_SCENARIOS
"""Run and reported only when config/<name>.yaml exists."""


def paper_name(index: int) -> str:
    """The paper's name of the robot at formation position ``index`` (0: the leader): R_L,
    then R_F1, R_F2, ..."""
    return "R_L" if index == 0 else f"R_F{index}"
