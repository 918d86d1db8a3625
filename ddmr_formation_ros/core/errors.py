"""The one error type the core raises for bad input."""

from __future__ import annotations


class ParameterError(ValueError):
    """A parameter is missing, of the wrong type, out of range or not finite.

    ``str(error)`` is one line that names the parameter, e.g.
    ``parameter 'robot.wheel_radius': must be > 0, got -0.1``.
    """

    def __init__(self, name: str, problem: str) -> None:
        self.name = name
        self.problem = problem
        super().__init__(f"parameter '{name}': {problem}")
