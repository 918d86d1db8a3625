"""Taylor-mode jets: arithmetic and elementary functions against analytic derivatives and
finite differences."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ddmr_formation_ros.core import jet as J
from ddmr_formation_ros.core.jet import Jet

T0 = 0.7


def t_jet(t0: float = T0, order: int = 4) -> Jet:
    return Jet.variable(t0, 1.0, order)


def fd_derivatives(f, t0: float, h: float = 1e-3) -> list[float]:
    """f, f', f'', f''' by central differences (5-point stencils)."""
    fm2, fm1, f0, f1, f2 = (f(t0 + k * h) for k in (-2, -1, 0, 1, 2))
    d1 = (fm2 - 8 * fm1 + 8 * f1 - f2) / (12 * h)
    d2 = (-fm2 + 16 * fm1 - 30 * f0 + 16 * f1 - f2) / (12 * h * h)
    d3 = (-fm2 + 2 * fm1 - 2 * f1 + f2) / (2 * h**3)
    return [f0, d1, d2, d3]


def test_variable_and_constant() -> None:
    t = Jet.variable(2.0, 3.0, order=4)
    assert t.c == [2.0, 3.0, 0.0, 0.0, 0.0]
    assert t.order == 4
    c = Jet.constant(5.0, order=3)
    assert c.derivatives() == [5.0, 0.0, 0.0, 0.0]


def test_polynomial_arithmetic_exact() -> None:
    t = t_jet()
    p = 3 * t**3 - 2 * t * t + t / 4 - 1 + 0 * t
    d = p.derivatives()
    assert d[0] == pytest.approx(3 * T0**3 - 2 * T0**2 + T0 / 4 - 1, rel=1e-14)
    assert d[1] == pytest.approx(9 * T0**2 - 4 * T0 + 0.25, rel=1e-14)
    assert d[2] == pytest.approx(18 * T0 - 4, rel=1e-14)
    assert d[3] == pytest.approx(18.0, rel=1e-14)
    assert d[4] == pytest.approx(0.0, abs=1e-13)
    q = (1 - t) - (t - 2) + (-t)
    assert q.derivatives()[:2] == pytest.approx([3 - 3 * T0, -3.0])
    assert (2.0 + t).c[0] == pytest.approx(2.0 + T0)
    assert (2.0 * t).c[1] == 2.0


def test_sin_of_t_squared() -> None:
    t = t_jet()
    d = J.sin(t * t).derivatives()
    u = T0 * T0
    want = [
        math.sin(u),
        2 * T0 * math.cos(u),
        2 * math.cos(u) - 4 * u * math.sin(u),
        -12 * T0 * math.sin(u) - 8 * T0**3 * math.cos(u),
    ]
    assert d[:4] == pytest.approx(want, rel=1e-12, abs=1e-12)
    assert d[:4] == pytest.approx(fd_derivatives(lambda s: math.sin(s * s), T0), rel=1e-5,
                                  abs=1e-5)


def test_cos_and_sincos_identity() -> None:
    t = t_jet(order=6)
    u = 3 * t + t * t
    s, c = J.sincos(u)
    one = s * s + c * c
    assert one.c[0] == pytest.approx(1.0, rel=1e-15)
    assert all(abs(a) < 1e-12 for a in one.c[1:])
    assert J.cos(u).c == c.c
    assert J.cos(1.0) == math.cos(1.0) and J.sin(1.0) == math.sin(1.0)
    want = fd_derivatives(lambda x: math.cos(3 * x + x * x), T0)
    assert c.derivatives()[:4] == pytest.approx(want, rel=1e-5, abs=1e-5)


def test_division_against_analytic() -> None:
    t = t_jet()
    q = (t + 1) / (t * t + 2)
    f = lambda x: (x + 1) / (x * x + 2)  # noqa: E731
    d1 = (2 - 2 * T0 - T0 * T0) / (T0 * T0 + 2) ** 2
    d = q.derivatives()
    assert d[0] == pytest.approx(f(T0), rel=1e-14)
    assert d[1] == pytest.approx(d1, rel=1e-13)
    assert d[:4] == pytest.approx(fd_derivatives(f, T0), rel=1e-5, abs=1e-6)
    r = 2.0 / (t + 1)
    assert r.derivatives()[:3] == pytest.approx(
        [2 / (T0 + 1), -2 / (T0 + 1) ** 2, 4 / (T0 + 1) ** 3], rel=1e-13
    )
    assert ((t * t + 2) * q - (t + 1)).c == pytest.approx([0.0] * 5, abs=1e-14)
    assert (t / 2.0).c[1] == 0.5


def test_sqrt() -> None:
    t = t_jet()
    r = J.sqrt(t * t + 1)
    d = r.derivatives()
    g = math.sqrt(T0 * T0 + 1)
    assert d[0] == pytest.approx(g, rel=1e-15)
    assert d[1] == pytest.approx(T0 / g, rel=1e-14)
    assert d[2] == pytest.approx(1 / g**3, rel=1e-13)
    assert d[3] == pytest.approx(-3 * T0 / g**5, rel=1e-12)
    assert ((r * r) - (t * t + 1)).c == pytest.approx([0.0] * 5, abs=1e-13)


@pytest.mark.parametrize("t0", [0.7, -2.1, 2.9, 0.0])
def test_atan2_of_polynomials(t0: float) -> None:
    """atan2(y, x) in every quadrant, against the analytic rate and finite differences."""
    fy = lambda s: s * s - 1.5  # noqa: E731
    fx = lambda s: 1 - s + 0.3 * s**3  # noqa: E731
    t = t_jet(t0)
    a = J.atan2(t * t - 1.5, 1 - t + 0.3 * t**3)
    d = a.derivatives()
    x, y = fx(t0), fy(t0)
    xd, yd = -1 + 0.9 * t0**2, 2 * t0
    assert d[0] == pytest.approx(math.atan2(y, x), rel=1e-14)
    assert d[1] == pytest.approx((x * yd - y * xd) / (x * x + y * y), rel=1e-12)
    fd = fd_derivatives(lambda s: math.atan2(fy(s), fx(s)), t0, h=1e-3)
    assert d[1:4] == pytest.approx(fd[1:], rel=1e-4, abs=1e-5)
    assert a.order == 4


def test_atan2_of_circle_is_linear() -> None:
    t = t_jet(1.0, order=5)
    s, c = J.sincos(2 * t)
    a = J.atan2(s, c)
    assert a.c[0] == pytest.approx(2.0)
    assert a.c[1] == pytest.approx(2.0, rel=1e-14)
    assert all(abs(v) < 1e-12 for v in a.c[2:])


def test_diff_and_truncate() -> None:
    t = t_jet()
    p = t**4
    dp = p.diff()
    assert dp.order == 3
    assert dp.derivatives() == pytest.approx([4 * T0**3, 12 * T0**2, 24 * T0, 24.0], rel=1e-13)
    assert p.truncate(2).c == p.c[:3]
    assert p.derivative(2) == pytest.approx(12 * T0**2, rel=1e-14)


def test_mixed_orders_truncate_to_the_shorter() -> None:
    a = Jet.variable(1.0, 1.0, 4)
    b = Jet.variable(2.0, 1.0, 2)
    assert (a * b).order == 2
    assert (a + b).order == 2


def test_pow_rejects_bad_exponent() -> None:
    with pytest.raises(ValueError):
        t_jet() ** -1
    with pytest.raises(ValueError):
        t_jet() ** 1.5
    assert (t_jet() ** 0).c == [1.0, 0.0, 0.0, 0.0, 0.0]


@settings(max_examples=100, deadline=None)
@given(st.floats(-3, 3), st.floats(0.1, 3), st.floats(-2, 2))
def test_chain_rule_property(t0: float, a: float, b: float) -> None:
    """d/dt sin(a t + b t^2) = cos(.) (a + 2 b t), d2 = -sin(.) (a + 2bt)^2 + 2 b cos(.)."""
    t = t_jet(t0)
    u = a * t + b * t * t
    d = J.sin(u).derivatives()
    uv, ud = a * t0 + b * t0 * t0, a + 2 * b * t0
    assert d[1] == pytest.approx(math.cos(uv) * ud, rel=1e-12, abs=1e-12)
    assert d[2] == pytest.approx(-math.sin(uv) * ud**2 + 2 * b * math.cos(uv), rel=1e-11,
                                 abs=1e-11)


def test_variable_of_order_zero() -> None:
    assert Jet.variable(1.0, 1.0, order=0).order == 0
