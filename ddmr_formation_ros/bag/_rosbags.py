"""What the bag writer takes from rosbags, in this one file (rosbags is imported nowhere else
in the writer, reindex or the QoS and metadata code).

Only rosbags' type store is used, through its public API: it knows every message type of ROS 2
Jazzy without a ROS installation, which the writer needs twice per topic:

* :func:`rihs01` -- the RIHS01 type description hash Jazzy's recorder writes into
  ``topic_type_hash`` and ``type_description_hash``; rclpy offers no way to compute it
  without the installed ``.json`` type descriptions (checked equal to them in the tests).
* :func:`msgdef_text` -- the ``ros2msg`` schema text, used only when the installed ``.msg``
  files (what Jazzy stores) are not found.

The MCAP container is written by :mod:`~.mcap_format` (the mcap library's records), the QoS
by :mod:`~.qos`, metadata.yaml by :mod:`~.metadata`: rosbags' internal writer pieces
(``storage_mcap``'s ``McapWriter``, ``PendingChunk``, ``write_record``, ``rosbag2.metadata``'s
QoS functions) are not used.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ["msgdef_text", "rihs01"]


@cache
def _typestore() -> Typestore:
    """The rosbags type store of ROS 2 Jazzy (built once)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def msgdef_text(msgtype: str) -> str:
    """rosbags' ``ros2msg`` text of ``msgtype`` with every dependency (as Jazzy's).

    Raises:
        Exception: whatever rosbags raises for an unknown type.
    """
    text, _ = _typestore().generate_msgdef(msgtype, ros_version=2)
    return text


def rihs01(msgtype: str) -> str:
    """The RIHS01 type description hash of ``msgtype``, as Jazzy computes it.

    Raises:
        Exception: whatever rosbags raises for an unknown type.
    """
    return _typestore().hash_rihs01(msgtype)
