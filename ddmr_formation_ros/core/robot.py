"""One differential-drive mobile robot: parameters, kinematics and the Lagrangian dynamics.

Notation of docs/model.md section 1. Wheel 2-vectors are ordered [right, left].
The dynamics in the wheel speeds eta = [phidot_r, phidot_l] (rad/s) are

    Mbar eta_dot + Vbar(thetadot) eta = tau - tau_d

with Mbar constant (2 x 2, kg m^2) and Vbar skew-symmetric (kg m^2/s).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..params import check, default


@dataclass(frozen=True, slots=True)
class RobotParams:
    """Physical parameters of one DDMR (the paper's table, corrected; docs/model.md).

    Attributes:
        wheel_radius: r (m), > 0.
        half_axle: b, wheel centre to axle midpoint A (m), > 0.
        com_offset: d, from A forward to the centre of mass C (m), >= 0.
        body_mass: m_c, body without wheels (kg), > 0.
        wheel_mass: m_w, one wheel with its motor (kg), >= 0.
        body_inertia: I_c about the vertical axis through C (kg m^2), > 0.
        wheel_inertia: I_w about the wheel axle (kg m^2), > 0.
        wheel_diameter_inertia: I_m about a wheel diameter (kg m^2), >= 0.
    """

    wheel_radius: float = default("robot.wheel_radius")
    half_axle: float = default("robot.half_axle")
    com_offset: float = default("robot.com_offset")
    body_mass: float = default("robot.body_mass")
    wheel_mass: float = default("robot.wheel_mass")
    body_inertia: float = default("robot.body_inertia")
    wheel_inertia: float = default("robot.wheel_inertia")
    wheel_diameter_inertia: float = default("robot.wheel_diameter_inertia")

    def __post_init__(self) -> None:
        for f in fields(self):  # each against its parameter's spec (ddmr_formation_ros.params)
            check(f"robot.{f.name}", getattr(self, f.name))

    @property
    def total_mass(self) -> float:
        """m = m_c + 2 m_w (kg)."""
        return self.body_mass + 2.0 * self.wheel_mass

    @property
    def total_inertia(self) -> float:
        """I = I_c + m_c d^2 + 2 m_w b^2 + 2 I_m about the vertical axis through A (kg m^2)."""
        return (
            self.body_inertia
            + self.body_mass * self.com_offset**2
            + 2.0 * self.wheel_mass * self.half_axle**2
            + 2.0 * self.wheel_diameter_inertia
        )

    @property
    def coriolis_coefficient(self) -> float:
        """c with Vbar = [[0, c thetadot], [-c thetadot, 0]]: c = r^2 m_c d / (2 b) (kg m^2)."""
        return self.wheel_radius**2 * self.body_mass * self.com_offset / (2.0 * self.half_axle)

    @property
    def mass_entries(self) -> tuple[float, float]:
        """(Mbar_11, Mbar_12) of the symmetric Mbar, whose diagonal entries are equal (kg m^2)."""
        r, b = self.wheel_radius, self.half_axle
        k = r * r / (4.0 * b * b)
        mb2 = self.total_mass * b * b
        inertia = self.total_inertia
        return self.wheel_inertia + k * (mb2 + inertia), k * (mb2 - inertia)


def mass_matrix(p: RobotParams) -> np.ndarray:
    """Mbar, shape (2, 2), kg m^2: symmetric positive definite."""
    m11, m12 = p.mass_entries
    return np.array([[m11, m12], [m12, m11]])


def coriolis_matrix(p: RobotParams, theta_dot: float) -> np.ndarray:
    """Vbar(thetadot), shape (2, 2), kg m^2/s: skew-symmetric."""
    c = p.coriolis_coefficient * theta_dot
    return np.array([[0.0, c], [-c, 0.0]])


def body_velocity(p: RobotParams, speed_r: float, speed_l: float) -> tuple[float, float]:
    """Wheel speeds (rad/s) to body speeds (v in m/s, omega in rad/s)."""
    r = p.wheel_radius
    return 0.5 * r * (speed_r + speed_l), 0.5 * r * (speed_r - speed_l) / p.half_axle


def wheel_speeds(p: RobotParams, v: float, omega: float) -> tuple[float, float]:
    """Body speeds (m/s, rad/s) to wheel speeds [right, left] (rad/s)."""
    r, b = p.wheel_radius, p.half_axle
    return (v + b * omega) / r, (v - b * omega) / r


def kinetic_energy(p: RobotParams, speed_r: float, speed_l: float) -> float:
    """eta^T Mbar eta / 2 (J)."""
    m11, m12 = p.mass_entries
    return 0.5 * (m11 * (speed_r**2 + speed_l**2) + 2.0 * m12 * speed_r * speed_l)
