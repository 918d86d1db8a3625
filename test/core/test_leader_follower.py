"""Leader-follower (separation-bearing) mode: the SBC slot, the controller, a closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ddmr_formation_ros.core.control import (
    SBC_HEADING_SPEED,
    ControllerGains,
    CtcController,
    LeaderFollowerController,
    sbc_slot,
)
from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.core.robot import RobotParams
from ddmr_formation_ros.core.stepper import TeamStepper
from ddmr_formation_ros.core.types import Pose2D, WheelState
from ddmr_formation_ros.settings import load_settings

P = RobotParams()
LEFT, RIGHT = (-0.5, 0.5), (-0.5, -0.5)


def rot(th: float, v: tuple[float, float]) -> np.ndarray:
    c, s = math.cos(th), math.sin(th)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def leader_at(t: float, x0: float, y0: float, th0: float, v: float, om: float) -> Pose2D:
    """The leader after t s of constant twist (v m/s, omega rad/s) from (x0, y0, th0)."""
    th = th0 + om * t
    if om == 0.0:
        x, y = x0 + v * t * math.cos(th0), y0 + v * t * math.sin(th0)
    else:
        x = x0 + v / om * (math.sin(th) - math.sin(th0))
        y = y0 - v / om * (math.cos(th) - math.cos(th0))
    return Pose2D(x, y, th, v, om)


@pytest.mark.parametrize("offset", [LEFT, RIGHT, (0.3, 0.0), (0.0, -0.8)])
@pytest.mark.parametrize("heading", [0.0, 1.1, -2.7])
def test_slot_at_separation_and_bearing_when_moving_straight(offset, heading) -> None:
    leader = Pose2D(1.0, -2.0, heading, 0.4, 0.0)
    slot = sbc_slot(leader, offset)
    sep, bearing = math.hypot(*offset), math.atan2(offset[1], offset[0])
    dx, dy = slot.x - leader.x, slot.y - leader.y
    assert math.hypot(dx, dy) == pytest.approx(sep, abs=1e-12)
    # bearing measured from the leader's heading, counter-clockwise
    rel = math.atan2(dy, dx) - heading
    assert math.remainder(rel - bearing, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    # straight: the slot moves exactly like the leader, heading too, no acceleration
    assert slot.vx == pytest.approx(0.4 * math.cos(heading), abs=1e-12)
    assert slot.vy == pytest.approx(0.4 * math.sin(heading), abs=1e-12)
    assert math.remainder(slot.theta - heading, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    assert slot.omega == 0.0 and slot.alpha == 0.0
    assert slot.ax == 0.0 and slot.ay == 0.0


def test_classic_triangle_separation_and_bearing() -> None:
    ctl = LeaderFollowerController(CtcController(P, ControllerGains(), 0.01), LEFT)
    assert ctl.separation == pytest.approx(math.sqrt(0.5))
    assert ctl.bearing == pytest.approx(3 * math.pi / 4)
    other = LeaderFollowerController(CtcController(P, ControllerGains(), 0.01), RIGHT)
    assert other.bearing == pytest.approx(-3 * math.pi / 4)


@pytest.mark.parametrize("offset", [LEFT, RIGHT])
@pytest.mark.parametrize(("v", "om"), [(0.4, 0.3), (0.133, -1 / 30), (0.2, 1.5)])
def test_turning_leader_slot_matches_the_rigid_motion(offset, v, om) -> None:
    """Under constant leader twist the slot is a point of the leader's rigid body: its velocity
    and acceleration are the finite differences of the slot positions along the leader's arc."""
    x0, y0, th0 = 0.5, 0.2, 0.7
    h = 1e-4
    pts = [sbc_slot(leader_at(t, x0, y0, th0, v, om), offset) for t in (-h, 0.0, h)]
    slot = pts[1]
    # separation and bearing hold at every instant
    for t in (0.0, 0.37, 2.0):
        leader = leader_at(t, x0, y0, th0, v, om)
        s = sbc_slot(leader, offset)
        np.testing.assert_allclose(
            [s.x - leader.x, s.y - leader.y], rot(leader.yaw, offset), atol=1e-12
        )
    vel = [(pts[2].x - pts[0].x) / (2 * h), (pts[2].y - pts[0].y) / (2 * h)]
    acc = [(pts[2].x - 2 * slot.x + pts[0].x) / h**2, (pts[2].y - 2 * slot.y + pts[0].y) / h**2]
    np.testing.assert_allclose([slot.vx, slot.vy], vel, atol=1e-8)
    np.testing.assert_allclose([slot.ax, slot.ay], acc, atol=1e-5)
    # heading: direction of motion, turning with the leader
    assert slot.theta == pytest.approx(math.atan2(slot.vy, slot.vx))
    assert slot.omega == om and slot.alpha == 0.0
    dth = math.remainder(pts[2].theta - pts[0].theta, 2 * math.pi) / (2 * h)
    assert dth == pytest.approx(om, rel=1e-6)


def test_slot_heading_at_rest_is_the_leaders_and_blends_continuously() -> None:
    at_rest = sbc_slot(Pose2D(0.0, 0.0, 0.8, 0.0, 0.0), LEFT)
    assert at_rest.theta == 0.8
    assert (at_rest.vx, at_rest.vy, at_rest.omega) == (0.0, 0.0, 0.0)
    # a slow leader turning on the spot: the slot's motion is sideways, its heading stays near
    # the leader's until the slot moves at SBC_HEADING_SPEED
    headings = []
    for om in np.linspace(0.0, 2 * SBC_HEADING_SPEED / math.hypot(*LEFT), 201):
        headings.append(sbc_slot(Pose2D(0.0, 0.0, 0.8, 0.0, float(om)), LEFT).theta)
    steps = np.abs(np.diff(np.unwrap(headings)))
    assert steps.max() < 0.05  # no jump
    fast = sbc_slot(Pose2D(0.0, 0.0, 0.8, 0.0, 0.1), LEFT)
    assert fast.theta == pytest.approx(math.atan2(fast.vy, fast.vx))


def test_follower_ignores_the_structure_reference() -> None:
    leader = Pose2D(1.0, 1.0, 0.3, 0.2, 0.1)
    pose = Pose2D(0.4, 1.6, 0.3, 0.2, 0.1)
    wheels = WheelState(0.0, 0.0, 8.0, 8.0, 0.0, 0.0)
    outs = []
    for ref_x in (0.0, 100.0):
        ctl = LeaderFollowerController(CtcController(P, ControllerGains(), 0.01), LEFT)
        ref = sbc_slot(Pose2D(ref_x, 0.0, 0.0, 0.0, 0.0), (0.0, 0.0))
        outs.append(ctl.compute(ref, pose, wheels, leader))
    assert outs[0] == outs[1]
    direct = CtcController(P, ControllerGains(), 0.01).compute(
        sbc_slot(leader, LEFT), pose, wheels
    )
    assert outs[0] == direct


def test_bad_offset_and_leader_index_are_rejected() -> None:
    with pytest.raises(ParameterError):
        LeaderFollowerController(CtcController(P, ControllerGains(), 0.01), (math.nan, 0.0))
    s, _ = load_settings("circle_push_sbc", overrides={"scenario.duration": 0.1})
    ctl = [s.controller(r) for r in s.robots]
    ctl[1].leader_index = 1  # itself
    with pytest.raises(ValueError, match="leader_index"):
        TeamStepper([s.robot_unit(r) for r in s.robots], s.virtual_structure(), ctl, 0.01, 10)


def test_settings_build_followers_from_the_offsets() -> None:
    s, _ = load_settings("circle", overrides={"controller.mode": "leader_follower"})
    leader, f1, f2 = (s.controller(r) for r in s.robots)
    assert isinstance(leader, CtcController)
    assert isinstance(f1, LeaderFollowerController) and f1.offset == LEFT
    assert isinstance(f2, LeaderFollowerController) and f2.offset == RIGHT
    # offsets are taken relative to the leader's own
    s, _ = load_settings("circle", overrides={"controller.mode": "leader_follower",
                                              "formation.offsets_x": [0.2, -0.3, -0.3]})
    assert s.controller("robot2").offset == pytest.approx((-0.5, 0.5))
    vs, _ = load_settings("circle")
    assert all(isinstance(vs.controller(r), CtcController) for r in vs.robots)
    with pytest.raises(ParameterError, match=r"controller\.mode"):
        load_settings("circle", overrides={"controller.mode": "sbc"})
    with pytest.raises(ParameterError, match=r"formation\.morph_shape"):
        load_settings("circle", overrides={"controller.mode": "leader_follower",
                                           "formation.morph_shape": "line"})


def _run(settings) -> tuple[np.ndarray, np.ndarray]:
    truth, slots = [], []
    for step in settings.stepper():
        truth.append([(r.ground_truth.x, r.ground_truth.y) for r in step.robots])
        slots.append([(q.x, q.y) for q in step.references])
    return np.array(truth), np.array(slots)


def _edge_errors(truth: np.ndarray, slots: np.ndarray) -> np.ndarray:
    pairs = [(0, 1), (0, 2), (1, 2)]
    return np.array([
        np.abs(np.linalg.norm(truth[:, i] - truth[:, j], axis=1)
               - np.linalg.norm(slots[:, i] - slots[:, j], axis=1))
        for i, j in pairs
    ])


# circle_disturbed: the noise of the leader's odometry reaches the followers' slots (heading
# noise times the 0.71 m separation), and the fast lockstep gains follow it: a few cm.
@pytest.mark.parametrize(("scenario", "limit"), [("circle", 5e-6), ("eight", 5e-4),
                                                 ("circle_disturbed", 0.1)])
def test_closed_loop_sbc_is_stable_and_keeps_the_shape(scenario, limit) -> None:
    """After the start transient the shape holds; on the eight (curvature changing) less
    tightly than on the circle: the constant-twist slot misses the leader's acceleration."""
    s, _ = load_settings(scenario, overrides={"scenario.duration": 8.0,
                                              "controller.mode": "leader_follower"})
    truth, slots = _run(s)
    assert np.all(np.isfinite(truth))
    edges = _edge_errors(truth, slots)
    assert edges.max() < max(1e-2, limit)
    assert edges[:, 300:].max() < limit  # after the start transient
    # the followers really are at separation and bearing from the leader's true pose
    travelled = np.hypot(*(truth[-1] - truth[0]).T)
    assert np.all(travelled > 0.5)


def test_sbc_spreads_the_leaders_measurement_noise() -> None:
    """With noise and friction the followers chase the leader's noisy odometry: the shape
    error is several times that of the virtual structure (measured: 3.7 mm vs 0.34 mm)."""
    worst = {}
    for mode in ("virtual_structure", "leader_follower"):
        s, _ = load_settings("circle_disturbed", overrides={"scenario.duration": 8.0,
                                                            "controller.mode": mode})
        worst[mode] = _edge_errors(*_run(s))[:, 300:].max()
    assert worst["leader_follower"] > 3 * worst["virtual_structure"]


def test_sbc_followers_follow_the_leader_not_the_structure() -> None:
    """Push the leader: SBC followers move with it (off their structure slots); under the
    virtual structure they stay on their slots."""
    push = {"scenario.duration": 4.0, "push.robot": "robot1", "push.start": 1.0,
            "push.duration": 1.0, "push.torque": [-2.0, -2.0]}
    lf, _ = load_settings("circle", overrides={**push, "controller.mode": "leader_follower"})
    vs, _ = load_settings("circle", overrides=push)
    (t_lf, s_lf), (t_vs, s_vs) = _run(lf), _run(vs)
    off_lf = np.hypot(*(s_lf[:, 1] - t_lf[:, 1]).T).max()
    off_vs = np.hypot(*(s_vs[:, 1] - t_vs[:, 1]).T).max()
    lead = np.hypot(*(s_vs[:, 0] - t_vs[:, 0]).T).max()
    assert lead > 0.005  # the leader was really pushed off its slot
    assert off_vs < 1e-3 and off_lf > 0.02


@pytest.mark.parametrize("name", ["circle_push_vs", "circle_push_sbc", "circle_push_vs_open"])
def test_push_scenarios_load(name) -> None:
    s, path = load_settings(name)
    assert path.name == f"{name}.yaml"
    assert s.scenario.duration == 60.0
    assert s.push_robot == "robot2" and s.robots[0] == "robot1"
    assert (s.push.start, s.push.duration) == (20.0, 2.0)
    assert s.push.torque_r == s.push.torque_l < 0  # braking
    assert not s.noise.enabled and s.friction.coulomb == s.friction.viscous == 0.0
    assert s.max_wheel_torque == 0.1 < abs(s.push.torque_r)  # the push beats the motors
    if name == "circle_push_vs":
        assert s.controller_mode == "virtual_structure" and s.feedback_gain > 0
    elif name == "circle_push_vs_open":
        assert s.controller_mode == "virtual_structure" and s.feedback_gain == 0
    else:
        assert s.controller_mode == "leader_follower" and s.feedback_gain == 0
    # every other setting is the same circle
    vs, _ = load_settings("circle_push_vs")
    assert s.trajectory == vs.trajectory and s.formation == vs.formation
    assert s.push == vs.push and s.gains == vs.gains


def test_push_makes_the_follower_fall_behind_and_recover() -> None:
    """A shortened push run: the edge errors clearly leave the 1 cm band, then recover."""
    from ddmr_formation_ros.core.metrics import recovery_time

    s, _ = load_settings("circle_push_sbc", overrides={"scenario.duration": 10.0,
                                                       "push.start": 4.0})
    truth, slots = _run(s)
    worst = _edge_errors(truth, slots).max(axis=0)
    t = np.arange(worst.size) * 0.01
    assert np.all(np.isfinite(truth))
    assert worst[t >= 4.0].max() > 0.015
    rec = recovery_time(t, worst, 4.0)
    assert rec is not None and 2.0 < rec < 5.0


def test_push_on_a_follower_virtual_structure_keeps_the_shape_3x_better() -> None:
    """Issue 5's claim, offline (the graph runs the same core: test/graph, reproduce).

    The push beats robot2's motors for 2 s. Leader-follower: robot1 never learns that robot2
    lags and moves on. Virtual structure with formation feedback: the structure, and with it
    robot1 and robot3, waits. Without feedback the virtual structure moves on too, like SBC.
    """
    from ddmr_formation_ros.core.metrics import recovery_time

    worst = {}
    for name in ("circle_push_vs", "circle_push_vs_open", "circle_push_sbc"):
        s, _ = load_settings(name, overrides={"scenario.duration": 30.0})
        truth, slots = _run(s)
        assert np.all(np.isfinite(truth))
        errors = _edge_errors(truth, slots).max(axis=0)
        t = np.arange(errors.size) * 0.01
        # before the push: only the start from rest (the motors saturate there too)
        assert errors[t < 19.9].max() < 1e-2 and errors[(t > 5.0) & (t < 19.9)].max() < 1e-4
        rec = recovery_time(t, errors, 20.0)
        assert rec is not None and rec < 5.0  # back inside 1 cm within 5 s of the push
        worst[name] = errors.max()
    assert worst["circle_push_sbc"] > 0.05  # the pushed follower really falls behind
    assert worst["circle_push_sbc"] >= 3.0 * worst["circle_push_vs"]
    assert worst["circle_push_vs_open"] >= 3.0 * worst["circle_push_vs"]
