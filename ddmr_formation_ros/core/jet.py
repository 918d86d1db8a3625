"""Truncated Taylor series ("jets") for exact time derivatives of references.

A ``Jet`` holds the normalized Taylor coefficients c_k = f^(k)(t0) / k! of a scalar function of
time around one instant, up to a fixed order. Arithmetic, sin, cos and atan2 on jets follow the
standard Taylor-mode recurrences, so a trajectory written once as ordinary formulas of a jet
time yields its position and all derivatives up to that order exactly (to rounding), with no
finite differences. The formation uses it for slot velocity, acceleration and jerk.

Speed: the planner evaluates these recurrences for every slot at every control step, so the
kernels below work on plain lists and write out the first five coefficients (the orders the
formation uses) by hand. Each fast path performs the same floating-point operations, on the
same operands and in the same order, as the plain formula in its docstring: results are
bit-identical, not merely close.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Number = float | int


def _check_order(order: int) -> None:
    if isinstance(order, bool) or not isinstance(order, int) or order < 0:
        raise ValueError(f"Jet order must be a non-negative integer, got {order!r}")


# -- coefficient-list kernels ---------------------------------------------------------------
# Every convolution sum is accumulated from its first term upward starting from 0.0, which is
# exactly what sum(a[i] * b[k - i] for i in range(k + 1)) computes (sum() starts from the
# integer 0, and 0 + x is 0.0 + x). The leading "0.0 +" is kept on purpose: it is not a no-op
# when the first term is -0.0.


def _product(a: Sequence[float], b: Sequence[float], n: int) -> list[float]:
    """c_k = sum(a[i] * b[k - i] for i in range(k + 1)) for k < n: the first n of a * b."""
    if n <= 0:
        return []
    a0, b0 = a[0], b[0]
    out = [0.0 + a0 * b0]
    if n > 1:
        a1, b1 = a[1], b[1]
        out.append(0.0 + a0 * b1 + a1 * b0)
    if n > 2:
        a2, b2 = a[2], b[2]
        out.append(0.0 + a0 * b2 + a1 * b1 + a2 * b0)
    if n > 3:
        a3, b3 = a[3], b[3]
        out.append(0.0 + a0 * b3 + a1 * b2 + a2 * b1 + a3 * b0)
    if n > 4:
        a4, b4 = a[4], b[4]
        out.append(0.0 + a0 * b4 + a1 * b3 + a2 * b2 + a3 * b1 + a4 * b0)
    for k in range(5, n):
        out.append(sum(a[i] * b[k - i] for i in range(k + 1)))
    return out


def _quotient(a: Sequence[float], b: Sequence[float], n: int) -> list[float]:
    """q_k = (a[k] - sum(q[i] * b[k - i] for i in range(k))) / b[0] for k < n: a / b."""
    if n <= 0:
        return []
    b0 = b[0]
    q0 = a[0] / b0  # a[0] - (the empty sum, integer 0) is exactly a[0]
    q = [q0]
    if n > 1:
        b1 = b[1]
        q1 = (a[1] - (0.0 + q0 * b1)) / b0
        q.append(q1)
    if n > 2:
        b2 = b[2]
        q2 = (a[2] - (0.0 + q0 * b2 + q1 * b1)) / b0
        q.append(q2)
    if n > 3:
        b3 = b[3]
        q3 = (a[3] - (0.0 + q0 * b3 + q1 * b2 + q2 * b1)) / b0
        q.append(q3)
    if n > 4:
        q.append((a[4] - (0.0 + q0 * b[4] + q1 * b3 + q2 * b2 + q3 * b1)) / b0)
    for k in range(5, n):
        q.append((a[k] - sum(q[i] * b[k - i] for i in range(k))) / b0)
    return q


def _sincos(a: Sequence[float]) -> tuple[list[float], list[float]]:
    """Coefficients of sin u and cos u from those of u (a), all len(a) of them.

    s_k = sum(j * a[j] * c[k - j] for j in 1..k) / k, c_k = -sum(j * a[j] * s[k - j] ...) / k.
    j * a[j] is computed once per j; the division by k = 1 is left out, being exact.
    """
    n = len(a)
    s0, c0 = math.sin(a[0]), math.cos(a[0])
    s, c = [s0], [c0]
    if n > 1:
        d1 = a[1]  # 1 * a[1]
        s1, c1 = 0.0 + d1 * c0, -(0.0 + d1 * s0)
        s.append(s1)
        c.append(c1)
    if n > 2:
        d2 = 2 * a[2]
        s2 = (0.0 + d1 * c1 + d2 * c0) / 2
        c2 = -(0.0 + d1 * s1 + d2 * s0) / 2
        s.append(s2)
        c.append(c2)
    if n > 3:
        d3 = 3 * a[3]
        s3 = (0.0 + d1 * c2 + d2 * c1 + d3 * c0) / 3
        c3 = -(0.0 + d1 * s2 + d2 * s1 + d3 * s0) / 3
        s.append(s3)
        c.append(c3)
    if n > 4:
        d4 = 4 * a[4]
        s.append((0.0 + d1 * c3 + d2 * c2 + d3 * c1 + d4 * c0) / 4)
        c.append(-(0.0 + d1 * s3 + d2 * s2 + d3 * s1 + d4 * s0) / 4)
    for k in range(5, n):
        s.append(sum(j * a[j] * c[k - j] for j in range(1, k + 1)) / k)
        c.append(-sum(j * a[j] * s[k - j] for j in range(1, k + 1)) / k)
    return s, c


_new = object.__new__


def _jet(c: list[float]) -> Jet:
    """A Jet owning c, a list of floats built in this module (skips the float() conversion)."""
    j = _new(Jet)
    j.c = c
    return j


class Jet:
    """Taylor coefficients [f, f', f''/2, f'''/6, ...] of a scalar function at one instant."""

    __slots__ = ("c",)

    def __init__(self, coeffs: Sequence[float]) -> None:
        self.c: list[float] = [float(a) for a in coeffs]

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def variable(cls, value: float, rate: float = 1.0, order: int = 4) -> Jet:
        """The jet of t -> value + rate * (t - t0), up to the given order (>= 0)."""
        _check_order(order)
        return cls(([value, rate] + [0.0] * (order - 1))[: order + 1])

    @classmethod
    def constant(cls, value: float, order: int = 4) -> Jet:
        """The jet of a constant, up to the given order (>= 0)."""
        _check_order(order)
        return cls([value] + [0.0] * order)

    @property
    def order(self) -> int:
        """Highest derivative held."""
        return len(self.c) - 1

    def derivative(self, k: int = 0) -> float:
        """f^(k)(t0)."""
        return self.c[k] * math.factorial(k)

    def derivatives(self) -> list[float]:
        """[f, f', f'', ...] at t0."""
        return [a * math.factorial(k) for k, a in enumerate(self.c)]

    def diff(self) -> Jet:
        """The jet of f' (one order lower)."""
        c = self.c
        return _jet([k * c[k] for k in range(1, len(c))])

    def truncate(self, order: int) -> Jet:
        """The same function with fewer derivatives."""
        return _jet(self.c[: order + 1])

    # -- arithmetic ---------------------------------------------------------------------------
    # A number x acts as the constant jet [x, 0.0, 0.0, ...]; jets of different orders are cut
    # to the shorter. The operations on a constant's zero coefficients are kept (x + 0.0 turns
    # -0.0 into 0.0), so the results equal those of the jet-by-jet formulas bit for bit.
    def _pair(self, other: Jet) -> tuple[list[float], list[float]]:
        """Coefficients of self and other, cut to the shorter."""
        a, b = self.c, other.c
        if len(a) == len(b):
            return a, b
        n = min(len(a), len(b))
        return a[:n], b[:n]

    def __add__(self, other: Jet | Number) -> Jet:
        a = self.c
        if isinstance(other, Jet):
            a, b = self._pair(other)
            return _jet([x + y for x, y in zip(a, b, strict=True)])
        return _jet([a[0] + float(other)] + [x + 0.0 for x in a[1:]])

    __radd__ = __add__

    def __sub__(self, other: Jet | Number) -> Jet:
        a = self.c
        if isinstance(other, Jet):
            a, b = self._pair(other)
            return _jet([x - y for x, y in zip(a, b, strict=True)])
        return _jet([a[0] - float(other)] + [x - 0.0 for x in a[1:]])

    def __rsub__(self, other: Jet | Number) -> Jet:
        a = self.c
        if isinstance(other, Jet):
            return other - self
        return _jet([float(other) - a[0]] + [0.0 - x for x in a[1:]])

    def __neg__(self) -> Jet:
        return _jet([-a for a in self.c])

    def __mul__(self, other: Jet | Number) -> Jet:
        if not isinstance(other, Jet):
            k = float(other)
            return _jet([k * a for a in self.c])
        a, b = self.c, other.c
        return _jet(_product(a, b, min(len(a), len(b))))

    __rmul__ = __mul__

    def __truediv__(self, other: Jet | Number) -> Jet:
        if not isinstance(other, Jet):
            k = 1.0 / float(other)
            return _jet([k * a for a in self.c])
        a, b = self.c, other.c
        return _jet(_quotient(a, b, min(len(a), len(b))))

    def __rtruediv__(self, other: Number) -> Jet:
        return Jet.constant(float(other), self.order) / self

    def __pow__(self, n: int) -> Jet:
        if not isinstance(n, int) or n < 0:
            raise ValueError("Jet powers must be non-negative integers")
        out = Jet.constant(1.0, self.order)
        for _ in range(n):
            out = out * self
        return out

    def __repr__(self) -> str:
        return f"Jet({self.c!r})"


def sincos(u: Jet) -> tuple[Jet, Jet]:
    """(sin u, cos u) by the coupled recurrences s' = c u', c' = -s u'."""
    s, c = _sincos(u.c)
    return _jet(s), _jet(c)


def sin(u: Jet | Number) -> Jet | float:
    """sin of a jet (or of a number)."""
    return sincos(u)[0] if isinstance(u, Jet) else math.sin(u)


def cos(u: Jet | Number) -> Jet | float:
    """cos of a jet (or of a number)."""
    return sincos(u)[1] if isinstance(u, Jet) else math.cos(u)


def sqrt(u: Jet) -> Jet:
    """Square root of a jet with a positive value."""
    a = u.c
    n = len(a)
    r = [math.sqrt(a[0])] + [0.0] * (n - 1)
    for k in range(1, n):
        r[k] = (a[k] - sum(r[i] * r[k - i] for i in range(1, k))) / (2.0 * r[0])
    return _jet(r)


def atan2_coeffs(yc: Sequence[float], xc: Sequence[float]) -> list[float]:
    """``atan2`` on coefficient lists: atan2(y, x) up to the shorter input's order.

    The value is math.atan2; the rest integrates the rate (x y' - y x') / (x^2 + y^2).
    """
    n = min(len(yc), len(xc))
    x0, y0 = xc[0], yc[0]
    value = math.atan2(y0, x0)
    if n == 1:
        return [value]
    if n <= 4:
        return _atan2_short(xc, yc, n, value)
    m = n - 1  # coefficients of the rate
    dx = [k * xc[k] for k in range(1, n)]
    dy = [k * yc[k] for k in range(1, n)]
    num = [p - q for p, q in zip(_product(xc, dy, m), _product(yc, dx, m), strict=True)]
    den = [p + q for p, q in zip(_product(xc, xc, m), _product(yc, yc, m), strict=True)]
    rate = _quotient(num, den, m)
    # Integrate the rate series: c_k = rate_(k-1) / k.
    return [value] + [rk / (k + 1) for k, rk in enumerate(rate)]


def _atan2_short(xc: Sequence[float], yc: Sequence[float], n: int, value: float) -> list[float]:
    """The general branch of atan2_coeffs written out for 2 <= n <= 4 (orders 1 to 3).

    With x' = [x1, 2 x2, 3 x3] (likewise y'): num_k = (x y')_k - (y x')_k, den_k = (x x)_k +
    (y y)_k, rate = num / den by the _quotient recurrence, and c_k = rate_(k-1) / k; every
    sum in the same order as _product and _quotient (1 * x1 is x1, and / 1 is exact).
    """
    x0, y0, x1, y1 = xc[0], yc[0], xc[1], yc[1]
    den0 = (0.0 + x0 * x0) + (0.0 + y0 * y0)
    q0 = ((0.0 + x0 * y1) - (0.0 + y0 * x1)) / den0
    out = [value, q0]
    if n > 2:
        x2, y2 = xc[2], yc[2]
        dx1, dy1 = 2 * x2, 2 * y2
        num1 = (0.0 + x0 * dy1 + x1 * y1) - (0.0 + y0 * dx1 + y1 * x1)
        den1 = (0.0 + x0 * x1 + x1 * x0) + (0.0 + y0 * y1 + y1 * y0)
        q1 = (num1 - (0.0 + q0 * den1)) / den0
        out.append(q1 / 2)
    if n > 3:
        x3, y3 = xc[3], yc[3]
        dx2, dy2 = 3 * x3, 3 * y3
        num2 = (0.0 + x0 * dy2 + x1 * dy1 + x2 * y1) - (0.0 + y0 * dx2 + y1 * dx1 + y2 * x1)
        den2 = (0.0 + x0 * x2 + x1 * x1 + x2 * x0) + (0.0 + y0 * y2 + y1 * y1 + y2 * y0)
        q2 = (num2 - (0.0 + q0 * den2 + q1 * den1)) / den0
        out.append(q2 / 3)
    return out


def atan2(y: Jet, x: Jet) -> Jet:
    """atan2 of two jets: value by math.atan2, derivatives from (x y' - y x') / (x^2 + y^2).

    Needs x and y not both zero at t0. The result has the order of the inputs.
    """
    return _jet(atan2_coeffs(y.c, x.c))
