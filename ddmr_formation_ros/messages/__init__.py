"""The graph's messages: each per-step message declared once, with its encoder and decoders.

The lockstep graph moves about 18 messages per 10 ms step, and building rclpy message objects
and (de)serializing them costs more than the physics. So the nodes, ``simulate`` and the bag
tools write and read the serialized form (little-endian XCDR1) directly:

* :mod:`.cdr`: message declarations (fields in order) and what is derived from them: one
  compiled ``struct`` layout per message shape (encoding is one ``pack``), the scalar decoder
  with its checks, and the vectorized decoder of many payloads of one layout;
* :mod:`.schema`: the declarations of the per-step messages and their mapping to core values
  (``encode_*``, ``decode_*``; field mapping: docs/interfaces.md);
* :mod:`.marker_array`: the formation markers (no fixed layout);
* :mod:`.topics`: topic names and types; :mod:`.columns`: the bag reader's vectorized
  per-topic decoders (imports numpy).

The bytes decode (in rclpy, rosbags and mcap-ros2) to exactly the message that
``rclpy.serialization.serialize_message`` would encode, and equal its bytes except that padding
is always zero (rclpy leaves whatever was in its buffer in padding bytes, and appends stray
bytes after some JointStates) and that the length is padded to a multiple of 4, as the DDS
payload is (so a recorder receives the same bytes): a run's payloads are deterministic.
"""

from .cdr import ENCAPSULATION, QUATERNION_TOLERANCE, WireError, read_stamp
from .marker_array import MarkerSpec, encode_marker_array
from .schema import (
    FORMATION_FRAME,
    WORLD_FRAME,
    ZERO_COVARIANCE,
    Covariance,
    FrameTransform,
    WireLink,
    base_link,
    decode_joint_state,
    decode_odometry,
    decode_reference,
    decode_speed_reference,
    decode_tf,
    decode_torque_command,
    decode_vector3_stamped,
    diagonal_covariance,
    encode_clock,
    encode_joint_state,
    encode_odometry,
    encode_reference,
    encode_tf,
    encode_time_reference,
    encode_torque_command,
    encode_vector3_stamped,
)

__all__ = [
    "ENCAPSULATION", "FORMATION_FRAME", "QUATERNION_TOLERANCE", "WORLD_FRAME", "ZERO_COVARIANCE",
    "Covariance", "FrameTransform", "MarkerSpec", "WireError", "WireLink", "base_link",
    "decode_joint_state", "decode_odometry", "decode_reference", "decode_speed_reference",
    "decode_tf", "decode_torque_command", "decode_vector3_stamped", "diagonal_covariance",
    "encode_clock", "encode_joint_state", "encode_marker_array", "encode_odometry",
    "encode_reference", "encode_tf", "encode_time_reference", "encode_torque_command",
    "encode_vector3_stamped", "read_stamp",
]
