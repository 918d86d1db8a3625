"""The bag reader's vectorized per-topic decoders (their home:
:mod:`ddmr_formation_ros.messages.columns`)."""

from ddmr_formation_ros.messages.columns import *  # noqa: F403
from ddmr_formation_ros.messages.columns import __all__  # noqa: F401
