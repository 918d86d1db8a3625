"""Truncated Taylor series ("jets") for exact time derivatives of references.

A ``Jet`` holds the normalized Taylor coefficients c_k = f^(k)(t0) / k! of a scalar function of
time around one instant, up to a fixed order. Arithmetic, sin, cos and atan2 on jets follow the
standard Taylor-mode recurrences, so a trajectory written once as ordinary formulas of a jet
time yields its position and all derivatives up to that order exactly (to rounding), with no
finite differences. The formation uses it for slot velocity, acceleration and jerk.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Number = float | int


def _check_order(order: int) -> None:
    if isinstance(order, bool) or not isinstance(order, int) or order < 0:
        raise ValueError(f"Jet order must be a non-negative integer, got {order!r}")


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
        return Jet([(k + 1) * a for k, a in enumerate(self.c[1:])])

    def truncate(self, order: int) -> Jet:
        """The same function with fewer derivatives."""
        return Jet(self.c[: order + 1])

    # -- arithmetic ---------------------------------------------------------------------------
    def _lift(self, other: Jet | Number) -> tuple[list[float], list[float]]:
        """Coefficients of self and other, cut to the shorter (a number is a constant jet)."""
        if not isinstance(other, Jet):
            return self.c, [float(other)] + [0.0] * (len(self.c) - 1)
        n = min(len(self.c), len(other.c))
        return self.c[:n], other.c[:n]

    def __add__(self, other: Jet | Number) -> Jet:
        return Jet([a + b for a, b in zip(*self._lift(other), strict=True)])

    __radd__ = __add__

    def __sub__(self, other: Jet | Number) -> Jet:
        return Jet([a - b for a, b in zip(*self._lift(other), strict=True)])

    def __rsub__(self, other: Jet | Number) -> Jet:
        return Jet([b - a for a, b in zip(*self._lift(other), strict=True)])

    def __neg__(self) -> Jet:
        return Jet([-a for a in self.c])

    def __mul__(self, other: Jet | Number) -> Jet:
        if not isinstance(other, Jet):
            k = float(other)
            return Jet([k * a for a in self.c])
        a, b = self.c, other.c
        n = min(len(a), len(b))
        return Jet([sum(a[i] * b[k - i] for i in range(k + 1)) for k in range(n)])

    __rmul__ = __mul__

    def __truediv__(self, other: Jet | Number) -> Jet:
        if not isinstance(other, Jet):
            k = 1.0 / float(other)
            return Jet([k * a for a in self.c])
        a, b = self.c, other.c
        n = min(len(a), len(b))
        q: list[float] = []
        for k in range(n):
            q.append((a[k] - sum(q[i] * b[k - i] for i in range(k))) / b[0])
        return Jet(q)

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
    a = u.c
    n = len(a)
    s = [math.sin(a[0])] + [0.0] * (n - 1)
    c = [math.cos(a[0])] + [0.0] * (n - 1)
    for k in range(1, n):
        s[k] = sum(j * a[j] * c[k - j] for j in range(1, k + 1)) / k
        c[k] = -sum(j * a[j] * s[k - j] for j in range(1, k + 1)) / k
    return Jet(s), Jet(c)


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
    return Jet(r)


def atan2(y: Jet, x: Jet) -> Jet:
    """atan2 of two jets: value by math.atan2, derivatives from (x y' - y x') / (x^2 + y^2).

    Needs x and y not both zero at t0. The result has the order of the inputs.
    """
    n = min(len(y.c), len(x.c))
    x, y = x.truncate(n - 1), y.truncate(n - 1)
    value = math.atan2(y.c[0], x.c[0])
    if n == 1:
        return Jet([value])
    rate = (x * y.diff() - y * x.diff()) / (x * x + y * y).truncate(n - 2)
    # Integrate the rate series: c_k = rate_(k-1) / k.
    return Jet([value] + [rk / (k + 1) for k, rk in enumerate(rate.c)])
