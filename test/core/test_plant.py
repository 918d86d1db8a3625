"""The plant: RK4 dynamics, friction without chatter, saturation, push, and an independent
reference solution of docs/model.md section 1 by scipy's DOP853."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.core.plant import Friction, Plant, PlantState, Push
from ddmr_formation_ros.core.robot import RobotParams

FRICTION = Friction(coulomb=0.1, viscous=0.057)
DT = 0.01


# -- an independent implementation of docs/model.md section 1 -----------------------------
def model_matrices(p: RobotParams) -> tuple[np.ndarray, float]:
    """Mbar and the Coriolis factor c (Vbar = [[0, c thd], [-c thd, 0]]), from docs/model.md."""
    r, b, d = p.wheel_radius, p.half_axle, p.com_offset
    m = p.body_mass + 2 * p.wheel_mass
    inertia = (p.body_inertia + p.body_mass * d**2 + 2 * p.wheel_mass * b**2
               + 2 * p.wheel_diameter_inertia)
    k = r**2 / (4 * b**2)
    mbar = np.array(
        [[p.wheel_inertia + k * (m * b**2 + inertia), k * (m * b**2 - inertia)],
         [k * (m * b**2 - inertia), p.wheel_inertia + k * (m * b**2 + inertia)]]
    )
    return mbar, r**2 / (2 * b) * p.body_mass * d


def model_rhs(p: RobotParams, tau: np.ndarray, coulomb: float = 0.0, viscous: float = 0.0):
    mbar, c = model_matrices(p)
    r, b = p.wheel_radius, p.half_axle

    def f(_t: float, s: np.ndarray) -> np.ndarray:
        theta, eta = s[2], s[5:7]
        v = r * (eta[0] + eta[1]) / 2
        thd = r * (eta[0] - eta[1]) / (2 * b)
        vbar = np.array([[0.0, c * thd], [-c * thd, 0.0]])
        tau_d = coulomb * np.sign(eta) + viscous * eta
        eta_dot = np.linalg.solve(mbar, tau - tau_d - vbar @ eta)
        return np.concatenate([[v * math.cos(theta), v * math.sin(theta), thd], eta, eta_dot])

    return f


def reference_solution(p, s0, tau, t_end, coulomb=0.0, viscous=0.0) -> np.ndarray:
    sol = solve_ivp(model_rhs(p, np.asarray(tau, float), coulomb, viscous), (0.0, t_end),
                    np.asarray(s0, float), method="DOP853", rtol=1e-12, atol=1e-14)
    assert sol.success
    return sol.y[:, -1]


def energy(p: RobotParams, s: PlantState) -> float:
    mbar, _ = model_matrices(p)
    eta = np.array([s.speed_r, s.speed_l])
    return 0.5 * eta @ mbar @ eta


def run(plant: Plant, tau: tuple[float, float], steps: int, t0: float = 0.0) -> None:
    for k in range(steps):
        plant.advance(tau[0], tau[1], t0 + k * DT, DT)


# -- conservation and symmetry -------------------------------------------------------------
def test_energy_conserved_without_torque_or_friction() -> None:
    p = RobotParams()
    plant = Plant(p, PlantState(0.3, -0.2, 0.4, 0.0, 0.0, 12.0, 4.0))
    e0 = energy(p, plant.state)
    worst = 0.0
    for k in range(1000):  # 10 s
        plant.advance(0.0, 0.0, k * DT, DT)
        worst = max(worst, abs(energy(p, plant.state) - e0) / e0)
    assert worst < 1e-9
    # and the robot actually moved and turned (the test is not vacuous)
    s = plant.state
    assert math.hypot(s.x - 0.3, s.y + 0.2) > 0.1
    assert abs(s.theta - 0.4) > 0.5


def test_equal_torques_drive_straight() -> None:
    p = RobotParams()
    plant = Plant(p, PlantState(1.0, 0.0, 0.0))
    run(plant, (0.02, 0.02), 200)
    s = plant.state
    assert s.theta == 0.0
    assert s.y == 0.0
    assert s.x > 1.0 + 0.1
    assert s.speed_r == s.speed_l > 0


def test_equal_torques_drive_straight_at_any_heading() -> None:
    p = RobotParams()
    th = 0.7
    plant = Plant(p, PlantState(0.0, 0.0, th))
    run(plant, (-0.03, -0.03), 100)
    s = plant.state
    assert s.theta == th
    assert math.atan2(-s.y, -s.x) == pytest.approx(th, abs=1e-12)
    assert math.hypot(s.x, s.y) > 0.05


def test_opposite_torques_turn_in_place() -> None:
    """Exactly in place when the centre of mass is on the axle (d = 0)."""
    p = RobotParams(com_offset=0.0)
    plant = Plant(p, PlantState(0.5, -1.5, 0.3))
    run(plant, (0.01, -0.01), 200)
    s = plant.state
    assert abs(s.x - 0.5) < 1e-12
    assert abs(s.y + 1.5) < 1e-12
    assert s.theta - 0.3 > 0.5
    assert s.speed_r == -s.speed_l


def test_opposite_torques_with_com_offset_start_turning_in_place() -> None:
    """With d > 0 the Vbar term gives a common-mode force (m v' = m d omega^2 + ...): a robot
    spun by opposite torques turns in place at first and drifts forward as omega grows, as
    the independent model predicts (docs/model.md's "turn in place" check is exact only for
    d = 0)."""
    p = RobotParams()
    plant = Plant(p, PlantState(0.5, -1.5, 0.3))
    run(plant, (0.01, -0.01), 10)  # 0.1 s: omega still small
    s = plant.state
    assert math.hypot(s.x - 0.5, s.y + 1.5) < 1e-5
    assert s.theta - 0.3 > 0.005
    run(plant, (0.01, -0.01), 190, t0=0.1)
    ref = reference_solution(p, (0.5, -1.5, 0.3, 0, 0, 0, 0), (0.01, -0.01), 2.0)
    np.testing.assert_allclose(plant.state.as_tuple()[:5], ref[:5], rtol=0, atol=1e-8)
    assert plant.state.speed_r + plant.state.speed_l > 0  # drifts forward


# -- friction ------------------------------------------------------------------------------
def test_at_rest_with_friction_and_no_torque_stays_exactly_at_rest() -> None:
    p = RobotParams()
    start = PlantState(1.0, 2.0, 0.5, 0.1, -0.2, 0.0, 0.0)
    plant = Plant(p, start, FRICTION)
    run(plant, (0.0, 0.0), 500)
    assert plant.state == start


def test_moving_robot_with_friction_stops_then_stays_stopped() -> None:
    p = RobotParams()
    plant = Plant(p, PlantState(0.0, 0.0, 0.0, 0.0, 0.0, 8.0, 3.0), FRICTION)
    speeds = []
    for k in range(300):
        plant.advance(0.0, 0.0, k * DT, DT)
        s = plant.state
        assert all(math.isfinite(v) for v in s.as_tuple())
        speeds.append((s.speed_r, s.speed_l))
    speeds_arr = np.array(speeds)
    # never a sign flip: both wheels decay monotonically to exactly zero
    assert np.all(speeds_arr >= 0.0)
    assert np.all(np.diff(speeds_arr, axis=0) <= 0.0)
    stopped = plant.state
    assert stopped.speed_r == 0.0 and stopped.speed_l == 0.0
    first_stop = int(np.argmax(np.all(speeds_arr == 0.0, axis=1)))
    assert 0 < first_stop < 250
    run(plant, (0.0, 0.0), 100, t0=3.0)
    assert plant.state == stopped


def test_below_coulomb_threshold_does_not_move_above_does() -> None:
    p = RobotParams()
    start = PlantState(0.0, 0.0, 0.0)
    below = Plant(p, start, FRICTION)
    run(below, (0.099, 0.099), 100)
    assert below.state == start
    one_wheel = Plant(p, start, FRICTION)
    run(one_wheel, (0.0, -0.099), 100)
    assert one_wheel.state == start
    above = Plant(p, start, FRICTION)
    run(above, (0.12, 0.12), 100)
    assert above.state.x > 1e-3
    assert above.state.speed_r > 0 and above.state.speed_l > 0


def test_one_wheel_breaks_free_other_stays_stuck() -> None:
    p = RobotParams()
    plant = Plant(p, PlantState(), FRICTION)
    run(plant, (0.15, 0.0), 20)
    s = plant.state
    assert s.speed_r > 0
    assert s.speed_l == 0.0 and s.angle_l == 0.0
    assert s.theta > 0


# -- saturation, push, input checks --------------------------------------------------------
def test_saturation_clips_and_reports() -> None:
    p = RobotParams()
    sat = Plant(p, max_torque=0.05)
    sat.advance(2.0, -3.0, 0.0, DT)
    assert sat.applied_torque == (0.05, -0.05)
    assert (sat.wheels().effort_r, sat.wheels().effort_l) == (0.05, -0.05)
    ref = Plant(p)
    ref.advance(0.05, -0.05, 0.0, DT)
    assert sat.state == ref.state
    free = Plant(p)
    free.advance(0.01, 0.02, 0.0, DT)
    assert free.applied_torque == (0.01, 0.02)
    assert Plant(p, max_torque=0.05).saturate(0.01, -0.02) == (0.01, -0.02)


def test_push_acts_only_in_its_window() -> None:
    p = RobotParams()
    push = Push(start=0.05, duration=0.03, torque_r=0.02, torque_l=0.01)
    pushed = Plant(p, push=push)
    run(pushed, (0.0, 0.0), 5)
    assert pushed.state == PlantState()  # before the window: untouched
    driven = Plant(p)
    run(driven, (0.0, 0.0), 5)
    for k in range(5, 8):  # the window [0.05, 0.08)
        pushed.advance(0.0, 0.0, k * DT, DT)
        driven.advance(0.02, 0.01, k * DT, DT)
    for k in range(8, 20):  # after: no more push
        pushed.advance(0.0, 0.0, k * DT, DT)
        driven.advance(0.0, 0.0, k * DT, DT)
    np.testing.assert_allclose(pushed.state.as_tuple(), driven.state.as_tuple(),
                               rtol=1e-12, atol=1e-15)
    assert pushed.state.speed_r > 0
    assert pushed.applied_torque == (0.0, 0.0)  # the push is not a motor torque
    assert push.torque(0.049) == (0.0, 0.0)
    assert push.torque(0.05) == (0.02, 0.01)
    assert push.torque(0.08) == (0.0, 0.0)
    assert Push(start=0.0, duration=0.0, torque_r=1.0).torque(0.0) == (0.0, 0.0)


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0),
                                 (0.0, -math.inf)])
def test_advance_rejects_nonfinite_torque(bad: tuple[float, float]) -> None:
    plant = Plant(RobotParams(), PlantState(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0))
    before = plant.state
    with pytest.raises(ValueError):
        plant.advance(bad[0], bad[1], 0.0, DT)
    assert plant.state == before


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"max_torque": -1.0}, "robot.max_wheel_torque"),
     ({"max_torque": math.nan}, "robot.max_wheel_torque"),
     ({"substep": 0.0}, "scenario.integration_step"),
     ({"substep": -1e-3}, "scenario.integration_step")],
)
def test_plant_rejects_bad_settings(kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        Plant(RobotParams(), **kwargs)


@pytest.mark.parametrize("field", ["coulomb", "viscous"])
@pytest.mark.parametrize("value", [-0.1, math.nan, math.inf, True])
def test_friction_rejects_bad_values(field: str, value: float) -> None:
    with pytest.raises(ParameterError, match=f"disturbance.{field}_friction"):
        Friction(**{field: value})


@pytest.mark.parametrize(("kwargs", "name"), [({"start": -1.0}, "push.start"),
                                              ({"duration": -1.0}, "push.duration"),
                                              ({"torque_r": math.nan}, "push.torque")])
def test_push_rejects_bad_values(kwargs: dict, name: str) -> None:
    with pytest.raises(ParameterError, match=name):
        Push(**kwargs)


def test_substeps_split_the_period_evenly() -> None:
    """A control period that is not a multiple of the substep is split into equal substeps:
    the result matches a plant with the exact equal substep."""
    p = RobotParams()
    s0 = PlantState(0.0, 0.0, 0.0, 0.0, 0.0, 10.0, 2.0)
    a = Plant(p, s0, substep=1e-3)
    a.advance(0.01, -0.01, 0.0, 0.0095)  # 10 substeps of 0.95 ms
    b = Plant(p, s0, substep=0.95e-3)
    b.advance(0.01, -0.01, 0.0, 0.0095)
    np.testing.assert_allclose(a.state.as_tuple(), b.state.as_tuple(), rtol=1e-13, atol=1e-15)


def test_ground_truth_and_wheels_report_state() -> None:
    p = RobotParams()
    plant = Plant(p, PlantState(1.0, 2.0, 0.3, 4.0, 5.0, 10.0, 6.0))
    gt = plant.ground_truth()
    assert (gt.x, gt.y, gt.yaw) == (1.0, 2.0, 0.3)
    assert gt.v == pytest.approx(0.025 * 8.0)
    assert gt.omega == pytest.approx(0.025 * 4.0 / 0.2)
    w = plant.wheels()
    assert (w.angle_r, w.angle_l, w.speed_r, w.speed_l) == (4.0, 5.0, 10.0, 6.0)


# -- against the independent reference solution --------------------------------------------
SMOOTH_CASES = [
    # (initial state, torque, coulomb, viscous)
    ((0.0, 0.0, 0.0, 0.0, 0.0, 12.0, 4.0), (0.0, 0.0), 0.0, 0.0),
    ((0.5, -1.0, 2.0, 0.3, -0.1, 3.0, -9.0), (0.02, -0.01), 0.0, 0.0),
    ((0.0, 0.0, -1.0, 0.0, 0.0, 20.0, 15.0), (0.15, 0.13), 0.1, 0.057),  # wheels stay > 0
    ((1.0, 1.0, 0.5, 0.0, 0.0, -20.0, -10.0), (-0.25, -0.2), 0.1, 0.057),  # wheels stay < 0
]


@pytest.mark.parametrize(("s0", "tau", "coulomb", "viscous"), SMOOTH_CASES)
def test_rk4_matches_dop853_reference(s0, tau, coulomb, viscous) -> None:
    p = RobotParams()
    plant = Plant(p, PlantState(*s0), Friction(coulomb, viscous))
    plant.advance(tau[0], tau[1], 0.0, DT)
    ref = reference_solution(p, s0, tau, DT, coulomb, viscous)
    got = np.array(plant.state.as_tuple())
    np.testing.assert_allclose(got[:3], ref[:3], rtol=0, atol=1e-9)  # pose: m, rad
    # Wheel angles and speeds: RK4 truncation with 1 ms substeps under the fast viscous decay
    # (see test_rk4_converges_at_fourth_order) is ~1e-8 rad and ~1e-6 rad/s.
    np.testing.assert_allclose(got[3:5], ref[3:5], rtol=0, atol=1e-9 if viscous == 0 else 3e-8)
    np.testing.assert_allclose(got[5:], ref[5:], rtol=0, atol=1e-9 if viscous == 0 else 2e-6)
    for k in range(1, 100):  # to 1 s
        plant.advance(tau[0], tau[1], k * DT, DT)
    ref = reference_solution(p, s0, tau, 1.0, coulomb, viscous)
    got = np.array(plant.state.as_tuple())
    if coulomb:
        assert np.all(np.sign(got[5:]) == np.sign(s0[5:]))  # really the smooth regime
    np.testing.assert_allclose(got[:5], ref[:5], rtol=0, atol=1e-8)
    np.testing.assert_allclose(got[5:], ref[5:], rtol=0, atol=1e-6)


def test_rk4_converges_at_fourth_order() -> None:
    """Halving the substep cuts the error against the reference about 16-fold (with friction
    whose signs stay fixed), and a 0.1 ms substep agrees to 1e-11."""
    p = RobotParams()
    s0, tau = (0.0, 0.0, -1.0, 0.0, 0.0, 20.0, 15.0), (0.15, 0.13)
    ref = reference_solution(p, s0, tau, DT, 0.1, 0.057)
    errors = []
    for h in (1e-3, 5e-4, 2.5e-4, 1e-4):
        plant = Plant(p, PlantState(*s0), FRICTION, substep=h)
        plant.advance(tau[0], tau[1], 0.0, DT)
        errors.append(np.max(np.abs(np.array(plant.state.as_tuple()) - ref)))
    assert 12 < errors[0] / errors[1] < 20
    assert 12 < errors[1] / errors[2] < 20
    assert errors[3] < 1e-9
    assert np.max(np.abs(np.array(plant.state.as_tuple())[:5] - ref[:5])) < 1e-11


def test_static_friction_holds_weakly_pushed_wheel_when_other_breaks_free() -> None:
    # Right stuck, left free: the right wheel needs 0.15 - m12 * al ~ 0.021 N m < c_cu = 0.1.
    p = RobotParams()
    plant = Plant(p, PlantState(), FRICTION)
    plant.advance(0.15, -1.0, 0.0, DT)
    s = plant.state
    assert s.speed_l < 0
    assert s.angle_r == 0.0 and s.speed_r == 0.0


def test_break_free_from_rest_with_strong_coupling_matches_reference() -> None:
    p = RobotParams(wheel_radius=0.0625, half_axle=0.25, com_offset=0.0, body_mass=1.0,
                    wheel_mass=0.0, body_inertia=1.0, wheel_inertia=1e-3,
                    wheel_diameter_inertia=0.0)
    s0, tau = (0.0,) * 7, (1.0, -2.0)
    plant = Plant(p, PlantState(*s0), Friction(0.015625, 0.0))
    plant.advance(tau[0], tau[1], 0.0, DT)
    ref = reference_solution(p, s0, tau, DT, 0.015625, 0.0)
    assert ref[5] < 0 and ref[6] < 0  # both wheels turn backwards, though tau_r > 0
    np.testing.assert_allclose(plant.state.as_tuple(), ref, rtol=0, atol=1e-6)


def test_rk4_matches_reference_with_other_parameters() -> None:
    p = RobotParams(wheel_radius=0.05, half_axle=0.2, com_offset=0.1, body_mass=10.0,
                    wheel_mass=0.5, body_inertia=0.5, wheel_inertia=1e-3,
                    wheel_diameter_inertia=5e-4)
    s0 = (0.0, 0.0, 0.0, 0.0, 0.0, 5.0, -2.0)
    plant = Plant(p, PlantState(*s0))
    for k in range(100):
        plant.advance(0.3, 0.1, k * DT, DT)
    ref = reference_solution(p, s0, (0.3, 0.1), 1.0)
    np.testing.assert_allclose(plant.state.as_tuple(), ref, rtol=0, atol=1e-8)


# -- property tests ------------------------------------------------------------------------
finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
speeds = st.floats(-200.0, 200.0, allow_nan=False, allow_infinity=False)
torques = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
params = st.builds(
    RobotParams,
    wheel_radius=st.floats(0.01, 0.1),
    half_axle=st.floats(0.05, 0.5),
    com_offset=st.floats(0.0, 0.2),
    body_mass=st.floats(0.5, 20.0),
    wheel_mass=st.floats(0.0, 0.5),
    body_inertia=st.floats(0.005, 1.0),
    wheel_inertia=st.floats(1e-6, 1e-3),
    wheel_diameter_inertia=st.floats(0.0, 1e-3),
)
frictions = st.builds(Friction, coulomb=st.floats(0.0, 0.3), viscous=st.floats(0.0, 0.1))
states = st.builds(PlantState, finite, finite, st.floats(-10, 10), finite, finite, speeds, speeds)
maybe_zero_speeds = st.one_of(st.just(0.0), speeds)
# At most one wheel at rest: both at rest under torque is tested by the break-free cases above.
moving = speeds.filter(lambda w: w != 0.0)
wheel_pairs = st.one_of(
    st.tuples(speeds, moving), st.tuples(moving, speeds), st.tuples(st.just(0.0), moving)
)


@settings(max_examples=50, deadline=None)
@given(params, states, torques, torques, frictions, st.floats(0.0, 2.0))
def test_one_advance_stays_finite(p, s0, tr, tl, fr, limit) -> None:
    plant = Plant(p, s0, fr, max_torque=limit)
    plant.advance(tr, tl, 0.0, DT)
    assert all(math.isfinite(v) for v in plant.state.as_tuple())
    assert all(math.isfinite(v) for v in plant.applied_torque)
    if limit > 0:
        assert all(abs(v) <= limit for v in plant.applied_torque)


def coupling(p: RobotParams) -> float:
    """|Mbar_12| / Mbar_11: 0.14 for the paper's robot; near 1 when I >> m b^2."""
    m11, m12 = p.mass_entries
    return abs(m12) / m11


# Robots whose wheels are not much more strongly coupled than the paper's (0.14): <= 0.3.
realistic_params = params.filter(lambda p: coupling(p) <= 0.3)


@settings(max_examples=50, deadline=None)
@given(params, maybe_zero_speeds, maybe_zero_speeds, st.floats(1e-3, 0.1))
# Light wheels and strong friction: a viscous decay rate of 2e4 1/s, stiff for a 1 ms RK4
# substep (the plant shortens its substeps then; before, both diverged to inf).
@example(RobotParams(wheel_radius=0.01, half_axle=0.40625, com_offset=0.0625, body_mass=0.5,
                     wheel_mass=0.0, body_inertia=0.009765625, wheel_inertia=1e-06,
                     wheel_diameter_inertia=0.0), 1.0, -1.0, 0.09375)
@example(RobotParams(wheel_radius=0.01, half_axle=0.40625, com_offset=0.18265472537586125,
                     body_mass=0.5, wheel_mass=0.0, body_inertia=0.03125, wheel_inertia=1e-06,
                     wheel_diameter_inertia=0.0), 0.0, 141.0, 0.0625)
def test_energy_never_increases_with_viscous_friction(p, wr, wl, viscous) -> None:
    plant = Plant(p, PlantState(0.0, 0.0, 0.0, 0.0, 0.0, wr, wl), Friction(0.0, viscous))
    e_prev = energy(p, plant.state)
    for k in range(10):
        plant.advance(0.0, 0.0, k * DT, DT)
        e = energy(p, plant.state)
        assert e <= e_prev * (1 + 1e-12) + 1e-300
        e_prev = e
    e0 = energy(p, PlantState(speed_r=wr, speed_l=wl))
    if e0 > 1e-12:
        assert e_prev < e0


@settings(max_examples=50, deadline=None)
@given(st.one_of(st.just(0.0), st.floats(-40.0, 40.0)),
       st.one_of(st.just(0.0), st.floats(-40.0, 40.0)), st.floats(0.05, 0.3), st.floats(0.0, 0.1))
def test_energy_never_increases_with_coulomb_friction(wr, wl, coulomb, viscous) -> None:
    """The paper's robot (coupling 0.14) at up to 1 m/s; for faster or more strongly coupled
    wheels see test_stop_event_never_creates_energy."""
    p = RobotParams()
    plant = Plant(p, PlantState(0.0, 0.0, 0.0, 0.0, 0.0, wr, wl), Friction(coulomb, viscous))
    e_prev = energy(p, plant.state)
    for k in range(20):
        plant.advance(0.0, 0.0, k * DT, DT)
        e = energy(p, plant.state)
        assert e <= e_prev * (1 + 1e-8) + 1e-300  # RK4 error at high spin rates
        e_prev = e


@pytest.mark.parametrize(
    ("p", "wheel_l", "friction", "min_coupling"),
    [(RobotParams(wheel_radius=0.09375, half_axle=0.0625, com_offset=0.125, body_mass=2.0,
                  wheel_mass=0.0, body_inertia=1.0, wheel_inertia=8.26e-4,
                  wheel_diameter_inertia=0.0), -9.0, Friction(0.25, 0.0625), 0.98),
     (RobotParams(wheel_radius=0.078125, half_axle=0.099609375, com_offset=0.05859375,
                  body_mass=17.0, wheel_mass=0.0, body_inertia=0.234375,
                  wheel_inertia=0.000700588930791534, wheel_diameter_inertia=0.0),
      -35.0, Friction(0.25, 0.0), 0.25),
     (RobotParams(), -186.5, Friction(0.015625, 0.0), 0.14)],
    ids=["coupling-0.98", "coupling-0.27", "paper-robot-fast"],
)
def test_stop_event_never_creates_energy(p, wheel_l, friction, min_coupling) -> None:
    assert coupling(p) > min_coupling
    increases = 0
    for wl in np.linspace(wheel_l, wheel_l / 2, 21):
        plant = Plant(p, PlantState(speed_r=0.0, speed_l=wl), friction)
        e_prev = energy(p, plant.state)
        for k in range(300):  # substep by substep
            plant.advance(0.0, 0.0, k * 1e-3, 1e-3)
            e = energy(p, plant.state)
            increases += e > e_prev * (1 + 1e-9)
            e_prev = e
    assert increases == 0


@settings(max_examples=50, deadline=None)
@given(realistic_params, wheel_pairs, torques, torques, frictions)
def test_friction_only_removes_energy(p, wheels, tr, tl, fr) -> None:
    """Power balance over one control period at constant torque: the work of the motors is
    tau . (q(t+D) - q(t)); the kinetic energy can gain at most that (friction dissipates)."""
    s0 = PlantState(0.0, 0.0, 0.0, 0.0, 0.0, *wheels)
    plant = Plant(p, s0, fr)
    plant.advance(tr, tl, 0.0, DT)
    s = plant.state
    # No Coulomb stop event in the period (see test_stopping_wheel_never_runs_backwards).
    for w0, w1 in ((wheels[0], s.speed_r), (wheels[1], s.speed_l)):
        assume(w0 == 0.0 or (w1 != 0.0 and (w1 > 0) == (w0 > 0)) or fr.coulomb == 0.0)
    work = tr * s.angle_r + tl * s.angle_l
    gain = energy(p, s) - energy(p, s0)
    scale = 1e-7 * (abs(work) + energy(p, s0) + energy(p, s)) + 1e-15
    assert gain <= work + scale
    frictionless = Plant(p, s0)
    frictionless.advance(tr, tl, 0.0, DT)
    s1 = frictionless.state
    work1 = tr * s1.angle_r + tl * s1.angle_l
    assert energy(p, s1) - energy(p, s0) == pytest.approx(work1, rel=1e-6, abs=scale)


def test_stopping_wheel_never_runs_backwards() -> None:
    plant = Plant(RobotParams(), PlantState(speed_r=0.01, speed_l=0.01), FRICTION)
    plant.advance(0.0, 0.0, 0.0, DT)
    s = plant.state
    assert s.speed_r == 0.0 and s.speed_l == 0.0
    assert s.angle_r >= 0.0 and s.angle_l >= 0.0
    assert s.x >= 0.0
