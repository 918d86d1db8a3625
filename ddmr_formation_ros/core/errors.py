"""The one error type the core raises for bad input."""

from __future__ import annotations

import math


class ParameterError(ValueError):
    """A parameter is missing, of the wrong type, out of range or not finite.

    ``str(error)`` is one line that names the parameter, e.g.
    ``parameter 'robot.wheel_radius': must be > 0, got -0.1``.
    """

    def __init__(self, name: str, problem: str) -> None:
        self.name = name
        self.problem = problem
        super().__init__(f"parameter '{name}': {problem}")


def check_number(name: str, value: object, minimum: float | None = None,
                 strict: bool = False) -> float:
    """Return value as a float, or raise ParameterError naming the parameter.

    value must be a real number (int or float; a bool is not a number here), finite, and,
    if minimum is given, >= minimum (> minimum when strict). Units are the caller's.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(name, f"must be a number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:  # an int beyond the double range
        number = math.inf
    if not math.isfinite(number):
        raise ParameterError(name, f"must be finite, got {number!r}")
    if minimum is not None and (number <= minimum if strict else number < minimum):
        raise ParameterError(name, f"must be {'>' if strict else '>='} {minimum:g}, "
                             f"got {value!r}")
    return number
