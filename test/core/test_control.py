"""The controller: equilibrium, feed-forward wheel speeds, the analytic eta_d_dot, gains."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ddmr_formation_ros.core.control import ControllerGains, CtcController
from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.core.formation import Formation, VirtualStructure
from ddmr_formation_ros.core.robot import RobotParams, coriolis_matrix, mass_matrix, wheel_speeds
from ddmr_formation_ros.core.trajectory import make_trajectory
from ddmr_formation_ros.core.types import Pose2D, SlotReference, WheelState

P = RobotParams()
D = 0.01


def wheels(wr: float, wl: float, qr: float = 0.0, ql: float = 0.0) -> WheelState:
    return WheelState(qr, ql, wr, wl, 0.0, 0.0)


def pose_with(x, y, th, wr, wl) -> Pose2D:
    r, b = P.wheel_radius, P.half_axle
    return Pose2D(x, y, th, r * (wr + wl) / 2, r * (wr - wl) / (2 * b))


def test_on_slot_at_rest_gives_zero_torque() -> None:
    ctl = CtcController(P, ControllerGains(spring=50.0, damper=5.0), D)
    ref = SlotReference(1.0, -2.0, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = ctl.compute(ref, Pose2D(1.0, -2.0, 0.4, 0.0, 0.0), wheels(0.0, 0.0, 3.0, -1.0))
    assert abs(out.tau_r) < 1e-15 and abs(out.tau_l) < 1e-15
    assert out.eta_d_r == 0.0 and out.eta_d_l == 0.0
    # and it stays at zero on the next step (q_d did not move)
    out = ctl.compute(ref, Pose2D(1.0, -2.0, 0.4, 0.0, 0.0), wheels(0.0, 0.0, 3.0, -1.0))
    assert abs(out.tau_r) < 1e-15 and abs(out.tau_l) < 1e-15


def test_straight_line_at_constant_speed() -> None:
    v, th = 0.4, 0.9
    ctl = CtcController(P, ControllerGains(), D)
    for k in range(5):
        t = k * D
        x, y = 1.0 + v * t * math.cos(th), 2.0 + v * t * math.sin(th)
        ref = SlotReference(x, y, th, v * math.cos(th), v * math.sin(th), 0.0, 0.0, 0.0, 0.0)
        w = v / P.wheel_radius
        out = ctl.compute(ref, pose_with(x, y, th, w, w), wheels(w, w, w * t, w * t))
        assert out.eta_d_r == pytest.approx(v / P.wheel_radius, rel=1e-12)
        assert out.eta_d_l == pytest.approx(v / P.wheel_radius, rel=1e-12)
        assert abs(out.tau_r) < 1e-12 and abs(out.tau_l) < 1e-12


def exact_robot_on(ref: SlotReference) -> tuple[Pose2D, float, float]:
    """A robot exactly on the slot, moving with it: v = |p'|, omega = theta'."""
    v = math.hypot(ref.vx, ref.vy)
    wr, wl = wheel_speeds(P, v, ref.omega)
    return Pose2D(ref.x, ref.y, ref.theta, v, ref.omega), wr, wl


def follower_refs(s: float) -> list[SlotReference]:
    traj = make_trajectory("figure_eight", (5.0, 10.0), (10.0, 20.0))
    vs = VirtualStructure(traj, Formation(("a", "b", "c"),
                                          ((0.0, 0.0), (-0.5, 0.5), (-0.5, -0.5))), D)
    vs.s = s
    return vs.step([(0.0, 0.0)] * 3)[1]


@pytest.mark.parametrize("s", [0.0, 4.2, 33.0])
@pytest.mark.parametrize("i", [0, 1, 2])
def test_outer_loop_reproduces_slot_wheel_speeds(s: float, i: int) -> None:
    ref = follower_refs(s)[i]
    pose, wr, wl = exact_robot_on(ref)
    out = CtcController(P, ControllerGains(), D).compute(ref, pose, wheels(wr, wl))
    assert out.eta_d_r == pytest.approx(wr, rel=1e-10, abs=1e-10)
    assert out.eta_d_l == pytest.approx(wl, rel=1e-10, abs=1e-10)


def eta_d_and_rate(ref, pose, wr, wl, gains=None) -> tuple[np.ndarray, np.ndarray]:
    """eta_d and, with kp = kd = 0 and a fresh q_d, eta_d_dot = Mbar^-1 (tau - Vbar eta)."""
    g = gains or ControllerGains(kp=0.0, kd=0.0)
    out = CtcController(P, g, D).compute(ref, pose, wheels(wr, wl, 1.0, 2.0))
    eta = np.array([wr, wl])
    tau = np.array([out.tau_r, out.tau_l])
    rate = np.linalg.solve(mass_matrix(P), tau - coriolis_matrix(P, pose.omega) @ eta)
    return np.array([out.eta_d_r, out.eta_d_l]), rate


@pytest.mark.parametrize("s", [1.0, 12.5, 40.0])
@pytest.mark.parametrize("i", [0, 2])
def test_eta_d_dot_along_an_exactly_followed_reference(s: float, i: int) -> None:
    h = 1e-4
    etas = []
    for sk in (s - h, s, s + h):
        ref = follower_refs(sk)[i]
        pose, wr, wl = exact_robot_on(ref)
        etas.append(eta_d_and_rate(ref, pose, wr, wl))
    fd = (etas[2][0] - etas[0][0]) / (2 * h)
    np.testing.assert_allclose(etas[1][1], fd, rtol=1e-6, atol=1e-6)


def test_eta_d_dot_for_a_robot_off_its_slot() -> None:
    """A robot 0.2 m off its slot, driving its own arc (v0, om0): eta_d_dot is the time
    derivative of eta_d along the robot's actual motion."""
    v0, om0, th0, x0, y0 = 0.3, 0.4, 0.2, 0.1, 3.9
    wr, wl = wheel_speeds(P, v0, om0)

    def at(t: float):
        th = th0 + om0 * t
        x = x0 + v0 / om0 * (math.sin(th) - math.sin(th0))
        y = y0 - v0 / om0 * (math.cos(th) - math.cos(th0))
        ref = follower_refs(2.0 + t)[1]
        return eta_d_and_rate(ref, Pose2D(x, y, th, v0, om0), wr, wl)

    h = 1e-4
    (em, _), (e0, rate), (ep, _) = at(-h), at(0.0), at(h)
    assert np.linalg.norm(e0 - np.array([wr, wl])) > 1.0  # really off the slot
    np.testing.assert_allclose(rate, (ep - em) / (2 * h), rtol=1e-6, atol=1e-6)


def test_feedback_pulls_toward_the_slot() -> None:
    """Robot at rest 1 cm behind its resting slot: the controller pushes it forward."""
    ctl = CtcController(P, ControllerGains(), D)
    ref = SlotReference(0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = ctl.compute(ref, Pose2D(0.0, 0.0, 0.0, 0.0, 0.0), wheels(0.0, 0.0))
    assert out.eta_d_r > 0 and out.eta_d_l > 0
    assert out.eta_d_r == pytest.approx(out.eta_d_l)
    assert out.tau_r > 0 and out.tau_l > 0
    # the virtual-structure spring adds a push in the same direction
    spring = CtcController(P, ControllerGains(spring=100.0), D).compute(
        ref, Pose2D(0.0, 0.0, 0.0, 0.0, 0.0), wheels(0.0, 0.0))
    assert spring.tau_r > out.tau_r and spring.tau_l > out.tau_l
    assert spring.tau_r == pytest.approx(out.tau_r + 0.5 * P.wheel_radius * 100.0 * 0.01)


def test_reset_restarts_wheel_angle_reference() -> None:
    ctl = CtcController(P, ControllerGains(), D)
    ref = SlotReference(0.0, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0)
    w = 0.4 / P.wheel_radius
    ctl.compute(ref, pose_with(0, 0, 0, w, w), wheels(w, w))
    lagging = ctl.compute(ref, pose_with(0, 0, 0, w, w), wheels(w, w))  # angles did not move
    assert lagging.tau_r > 1e-3  # K_p (q_d - q) > 0
    ctl.reset()
    fresh = ctl.compute(ref, pose_with(0, 0, 0, w, w), wheels(w, w))
    assert abs(fresh.tau_r) < 1e-12


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"control_point": 0.0}, "controller.control_point"),
     ({"control_point": -0.05}, "controller.control_point"),
     ({"control_point": math.nan}, "controller.control_point"),
     ({"outer_gain": (0.0, 10.0)}, "controller.outer_gain"),
     ({"outer_gain": (10.0, -1.0)}, "controller.outer_gain"),
     ({"outer_gain": (10.0, math.inf)}, "controller.outer_gain"),
     ({"kp": -1.0}, "controller.kp"),
     ({"kd": math.nan}, "controller.kd"),
     ({"spring": -0.1}, "controller.spring"),
     ({"damper": math.inf}, "controller.damper")],
)
def test_gains_reject_bad_values(kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError) as info:
        ControllerGains(**kwargs)
    assert info.value.name == name
    assert f"'{name}'" in str(info.value)


def test_gains_reject_non_numbers() -> None:
    with pytest.raises(ParameterError, match=r"controller\.kp"):
        ControllerGains(kp="900")


def test_gains_allow_zero_where_documented() -> None:
    g = ControllerGains(kp=0.0, kd=0.0, spring=0.0, damper=0.0)
    assert (g.kp, g.kd, g.spring, g.damper) == (0.0, 0.0, 0.0, 0.0)


def test_saturated_torque_and_no_windup() -> None:
    """With a motor limit the command is clipped to it, and while it is clipped q_d moves with
    the wheels (conditional integration), so the wheel-angle error does not wind up."""
    lim = 0.1
    ctl = CtcController(P, ControllerGains(), D, max_torque=lim)
    free = CtcController(P, ControllerGains(), D)
    ref = SlotReference(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # slot at 1 m/s
    at_rest = (Pose2D(0.0, 0.0, 0.0, 0.0, 0.0), wheels(0.0, 0.0))
    for _ in range(20):  # the robot is held at rest: the slot runs away
        out, big = ctl.compute(ref, *at_rest), free.compute(ref, *at_rest)
        assert abs(out.tau_r) <= lim and abs(out.tau_l) <= lim
    assert abs(big.tau_r) > 10 * lim  # unlimited, the same situation asks for much more
    # the wheel-angle reference stayed with the (still) wheels: no wound-up error
    assert ctl._qd == (0.0, 0.0)
    assert free._qd[0] > 0.5


def test_motor_limit_must_be_nonnegative() -> None:
    with pytest.raises(ParameterError, match=r"robot\.max_wheel_torque"):
        CtcController(P, ControllerGains(), D, max_torque=-1.0)
