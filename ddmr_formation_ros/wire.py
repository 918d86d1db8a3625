"""The per-step messages' encoders and decoders, under the name the nodes and tools import
(their home: :mod:`ddmr_formation_ros.messages`)."""

from .messages import *  # noqa: F403
from .messages import __all__  # noqa: F401
