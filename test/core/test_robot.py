"""RobotParams validation, the mass and Coriolis matrices, and the wheel/body kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ddmr_formation_ros.core.errors import ParameterError
from ddmr_formation_ros.core.robot import (
    RobotParams,
    body_velocity,
    coriolis_matrix,
    kinetic_energy,
    mass_matrix,
    wheel_speeds,
)


def _pos(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


params_strategy = st.builds(
    RobotParams,
    wheel_radius=_pos(5e-3, 0.2),
    half_axle=_pos(2e-2, 1.0),
    com_offset=_pos(0.0, 1.0),
    body_mass=_pos(1e-2, 100.0),
    wheel_mass=_pos(0.0, 5.0),
    body_inertia=_pos(1e-5, 10.0),
    wheel_inertia=_pos(1e-8, 1.0),
    wheel_diameter_inertia=_pos(0.0, 1.0),
)


def test_defaults_are_the_corrected_table() -> None:
    p = RobotParams()
    assert (p.wheel_radius, p.half_axle, p.com_offset) == (0.025, 0.1, 0.05)
    assert (p.body_mass, p.wheel_mass) == (3.0, 0.01)
    assert p.body_inertia == 0.0327
    assert p.wheel_inertia == pytest.approx(p.wheel_mass * p.wheel_radius**2 / 2, rel=1e-12)
    assert p.wheel_diameter_inertia == 1.575e-6


def test_mass_matrix_matches_model_formula_for_defaults() -> None:
    p = RobotParams()
    r, b, d = 0.025, 0.1, 0.05
    m = 3.0 + 2 * 0.01
    inertia = 0.0327 + 3.0 * d**2 + 2 * 0.01 * b**2 + 2 * 1.575e-6
    k = r**2 / (4 * b**2)
    expected = np.array(
        [[3.125e-6 + k * (m * b**2 + inertia), k * (m * b**2 - inertia)],
         [k * (m * b**2 - inertia), 3.125e-6 + k * (m * b**2 + inertia)]]
    )
    np.testing.assert_allclose(mass_matrix(p), expected, rtol=1e-14)
    assert p.total_mass == pytest.approx(m)
    assert p.total_inertia == pytest.approx(inertia)
    assert p.coriolis_coefficient == pytest.approx(r**2 / (2 * b) * 3.0 * d)


def _assert_spd(mat: np.ndarray) -> None:
    assert mat.shape == (2, 2)
    assert mat[0, 1] == mat[1, 0]
    eig = np.linalg.eigvalsh(mat)
    assert np.all(eig > 0), eig


def test_mass_matrix_spd_defaults() -> None:
    _assert_spd(mass_matrix(RobotParams()))


@settings(max_examples=200, deadline=None)
@given(params_strategy)
def test_mass_matrix_spd_random(p: RobotParams) -> None:
    mat = mass_matrix(p)
    _assert_spd(mat)
    # The eigenvalues are I_w + 2 k m b^2 and I_w + 2 k I, both > 0.
    k = p.wheel_radius**2 / (4 * p.half_axle**2)
    eig = sorted(np.linalg.eigvalsh(mat))
    want = sorted([p.wheel_inertia + 2 * k * p.total_mass * p.half_axle**2,
                   p.wheel_inertia + 2 * k * p.total_inertia])
    np.testing.assert_allclose(eig, want, rtol=1e-9, atol=1e-12 * max(want))


@settings(max_examples=200, deadline=None)
@given(params_strategy, st.floats(-1e3, 1e3, allow_nan=False))
def test_coriolis_skew_symmetric(p: RobotParams, thetadot: float) -> None:
    v = coriolis_matrix(p, thetadot)
    np.testing.assert_array_equal(v, -v.T)
    assert v[0, 0] == 0.0 and v[1, 1] == 0.0
    assert v[0, 1] == pytest.approx(p.coriolis_coefficient * thetadot, rel=1e-12, abs=1e-300)
    eta = np.array([1.3, -0.7])
    assert eta @ v @ eta == pytest.approx(0.0, abs=1e-12 * (abs(v[0, 1]) + 1e-300))


@settings(max_examples=200, deadline=None)
@given(params_strategy, _pos(-50.0, 50.0), _pos(-50.0, 50.0))
def test_kinematics_round_trip(p: RobotParams, v: float, omega: float) -> None:
    wr, wl = wheel_speeds(p, v, omega)
    v2, om2 = body_velocity(p, wr, wl)
    assert v2 == pytest.approx(v, rel=1e-9, abs=1e-9)
    assert om2 == pytest.approx(omega, rel=1e-9, abs=1e-9)
    wr2, wl2 = wheel_speeds(p, v2, om2)
    assert wr2 == pytest.approx(wr, rel=1e-9, abs=1e-9)
    assert wl2 == pytest.approx(wl, rel=1e-9, abs=1e-9)


def test_kinematics_standard_form() -> None:
    p = RobotParams()
    v, om = body_velocity(p, 10.0, 6.0)
    assert v == pytest.approx(0.025 * 16 / 2)
    assert om == pytest.approx(0.025 * 4 / (2 * 0.1))
    # Pure rotation: wheels opposite, v = 0.
    assert body_velocity(p, 3.0, -3.0)[0] == 0.0
    assert wheel_speeds(p, 0.5, 0.0) == pytest.approx((20.0, 20.0))


def test_kinetic_energy_is_quadratic_form() -> None:
    p = RobotParams()
    eta = np.array([7.0, -2.5])
    assert kinetic_energy(p, *eta) == pytest.approx(0.5 * eta @ mass_matrix(p) @ eta, rel=1e-14)


STRICT = ["wheel_radius", "half_axle", "body_mass", "body_inertia", "wheel_inertia"]
NONNEG = ["com_offset", "wheel_mass", "wheel_diameter_inertia"]
ALL = STRICT + NONNEG


@pytest.mark.parametrize("name", STRICT)
@pytest.mark.parametrize("value", [0.0, -0.1])
def test_rejects_non_positive(name: str, value: float) -> None:
    with pytest.raises(ParameterError) as info:
        RobotParams(**{name: value})
    assert f"robot.{name}" in str(info.value)
    assert info.value.name == f"robot.{name}"


@pytest.mark.parametrize("name", NONNEG)
def test_rejects_negative_but_allows_zero(name: str) -> None:
    with pytest.raises(ParameterError, match=f"robot.{name}"):
        RobotParams(**{name: -1e-9})
    assert getattr(RobotParams(**{name: 0.0}), name) == 0.0


@pytest.mark.parametrize("name", ALL)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, True, False, "0.1", None])
def test_rejects_nonfinite_and_non_numbers(name: str, value: object) -> None:
    with pytest.raises(ParameterError) as info:
        RobotParams(**{name: value})
    assert f"'robot.{name}'" in str(info.value)
    assert "\n" not in str(info.value)


def test_accepts_ints_and_numpy_floats() -> None:
    p = RobotParams(body_mass=3, wheel_radius=np.float64(0.03))
    assert p.body_mass == 3
    assert p.wheel_radius == 0.03
