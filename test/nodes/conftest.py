"""Fixtures of the in-process node tests."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context


@pytest.fixture
def context() -> Iterator[Context]:
    """A fresh rclpy context of its own, shut down after the test."""
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)
