"""Fast CDR encoding and decoding of the graph's hot-path messages.

The lockstep graph moves about 18 messages per 10 ms step, and building rclpy message objects
and (de)serializing them costs more than the physics. This module writes and reads the
serialized form (little-endian XCDR1, what rmw_fastrtps puts on the wire and rosbag2 stores)
of the message types the nodes exchange (and /tf), with one precompiled ``struct`` layout per
message shape. The bytes decode (in rclpy, rosbags and mcap-ros2) to exactly the message that
``rclpy.serialization.serialize_message`` would encode, and equal its bytes except that padding
is always zero (rclpy leaves whatever was in its buffer in padding bytes, and appends stray
bytes after some JointStates) and that the length is padded to a multiple of 4, as the DDS
payload is (so a recorder receives the same bytes): a run's payloads are deterministic. Nodes
publish them raw, subscribers read them raw, and ``simulate`` writes them to the bag unchanged.

Layout rules (XCDR1): a 4-byte encapsulation header ``00 01 00 00``; offsets count from after
it; primitives align to their size; strings are a uint32 length (with the NUL) then the bytes;
sequences a uint32 count then the aligned elements.

Field mapping (docs/interfaces.md): see the encoders' docstrings.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from functools import lru_cache
from typing import NamedTuple

from .core.types import WHEEL_JOINTS, Pose2D, SlotReference, WheelState

WORLD_FRAME = "world"
"""Fixed frame of every pose, reference and marker."""

FORMATION_FRAME = "formation"
"""Child frame of the virtual structure's state."""

ENCAPSULATION = b"\x00\x01\x00\x00"
_NS = 1_000_000_000
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")


def base_link(robot: str) -> str:
    """Return the body frame of ``robot`` (e.g. ``'robot2/base_link'``), no leading slash."""
    return f"{robot.strip('/')}/base_link"


class _Layout:
    """Builds a struct format for one message shape: values, constant strings and padding."""

    def __init__(self) -> None:
        self.parts = ["<4s"]  # encapsulation header, passed as the first value
        self.pos = 0

    def align(self, n: int) -> None:
        pad = (-self.pos) % n
        if pad:
            self.parts.append(f"{pad}x")
            self.pos += pad

    def prim(self, code: str, size: int, count: int = 1) -> None:
        self.align(size)
        self.parts.append(f"{count}{code}" if count > 1 else code)
        self.pos += size * count

    def zeros(self, size: int, count: int) -> None:
        """count zero-valued primitives of this size (aligned; written as pad bytes)."""
        self.align(size)
        self.parts.append(f"{size * count}x")
        self.pos += size * count

    def string(self, text: str) -> None:
        """A constant string: its length and bytes are written as padding-free constants."""
        raw = text.encode() + b"\x00"
        self.prim("I", 4)
        self.parts.append(f"{len(raw)}s")
        self.pos += len(raw)

    def compile(self) -> struct.Struct:
        # The DDS payload is padded to a multiple of 4 bytes: a recorder gets it that way.
        self.align(4)
        return struct.Struct("".join(self.parts))


def _str(text: str) -> tuple[int, bytes]:
    raw = text.encode() + b"\x00"
    return len(raw), raw


def _yaw_quaternion(yaw: float) -> tuple[float, float]:
    """(z, w) of the unit quaternion of a rotation by yaw (rad) about z (x = y = 0)."""
    half = 0.5 * yaw
    return math.sin(half), math.cos(half)


# -------------------------------------------------------------------------------- Odometry
Covariance = tuple[float, ...]
"""A row-major 6x6 covariance (36 values) over (x, y, z, rotation about x, y, z)."""

ZERO_COVARIANCE: Covariance = (0.0,) * 36


def diagonal_covariance(diagonal: tuple[float, float, float, float, float, float]) -> Covariance:
    """The 36 values of the 6x6 covariance with this diagonal, zero elsewhere."""
    out = [0.0] * 36
    for i, value in enumerate(diagonal):
        out[7 * i] = float(value)
    return tuple(out)


@lru_cache(maxsize=64)
def _odometry_layout(frame: str, child: str) -> tuple[struct.Struct, tuple]:
    lay = _Layout()
    lay.prim("i", 4)
    lay.prim("I", 4)  # header.stamp
    lay.string(frame)
    lay.string(child)
    lay.prim("d", 8, 7)  # pose.pose: position xyz, orientation xyzw
    lay.prim("d", 8, 36)  # pose.covariance
    lay.prim("d", 8, 6)  # twist.twist: linear xyz, angular xyz
    lay.prim("d", 8, 36)  # twist.covariance
    return lay.compile(), (*_str(frame), *_str(child))


def encode_odometry(
    stamp: int,
    child_frame: str,
    pose: Pose2D,
    frame: str = WORLD_FRAME,
    pose_covariance: Covariance = ZERO_COVARIANCE,
    twist_covariance: Covariance = ZERO_COVARIANCE,
) -> bytes:
    """nav_msgs/Odometry: pose of A in ``frame`` (z = 0, yaw as quaternion about z), twist in
    the child frame: linear.x = v (m/s), angular.z = omega (rad/s); the covariances as given
    (36 values each, m^2, rad^2, (m/s)^2, (rad/s)^2; zero by default)."""
    st, (lf, f, lc, c) = _odometry_layout(frame, child_frame)
    sec, nsec = divmod(stamp, _NS)
    qz, qw = _yaw_quaternion(pose.yaw)
    return st.pack(
        ENCAPSULATION, sec, nsec, lf, f, lc, c,
        pose.x, pose.y, 0.0, 0.0, 0.0, qz, qw, *pose_covariance,
        pose.v, 0.0, 0.0, 0.0, 0.0, pose.omega, *twist_covariance,
    )


# ------------------------------------------------------------------------------ JointState
@lru_cache(maxsize=8)
def _joint_state_layout(n_pos: int, n_vel: int, n_eff: int) -> struct.Struct:
    lay = _Layout()
    lay.prim("i", 4)
    lay.prim("I", 4)
    lay.string("")  # header.frame_id
    lay.prim("I", 4)  # name count
    for name in WHEEL_JOINTS:
        lay.string(name)
    for n in (n_pos, n_vel, n_eff):
        lay.prim("I", 4)
        if n:
            lay.prim("d", 8, n)
    return lay.compile()


_EMPTY = _str("")
_NAMES = tuple(x for name in WHEEL_JOINTS for x in _str(name))


def encode_joint_state(stamp: int, wheels: WheelState) -> bytes:
    """sensor_msgs/JointState of the wheels [right, left]: angle (rad), speed (rad/s), applied
    effort (N m); empty frame."""
    sec, nsec = divmod(stamp, _NS)
    return _joint_state_layout(2, 2, 2).pack(
        ENCAPSULATION, sec, nsec, *_EMPTY, 2, *_NAMES,
        2, wheels.angle_r, wheels.angle_l, 2, wheels.speed_r, wheels.speed_l,
        2, wheels.effort_r, wheels.effort_l,
    )


def encode_torque_command(
    stamp: int, tau_r: float, tau_l: float, speed_ref: tuple[float, float] | None = None
) -> bytes:
    """sensor_msgs/JointState wheel_torque_cmd: effort = [tau_r, tau_l] (N m); velocity =
    ``speed_ref``, the controller's wheel-speed reference eta_d = [right, left] (rad/s), when
    given (empty otherwise); no position. The plant reads only the effort."""
    sec, nsec = divmod(stamp, _NS)
    if speed_ref is None:
        return _joint_state_layout(0, 0, 2).pack(
            ENCAPSULATION, sec, nsec, *_EMPTY, 2, *_NAMES, 0, 0, 2, tau_r, tau_l
        )
    return _joint_state_layout(0, 2, 2).pack(
        ENCAPSULATION, sec, nsec, *_EMPTY, 2, *_NAMES, 0, 2, *speed_ref, 2, tau_r, tau_l
    )


# -------------------------------------------------------------------- MultiDOFJointTrajectory
@lru_cache(maxsize=64)
def _reference_layout(joint: str) -> tuple[struct.Struct, tuple]:
    lay = _Layout()
    lay.prim("i", 4)
    lay.prim("I", 4)
    lay.string(WORLD_FRAME)
    lay.prim("I", 4)  # joint_names count = 1
    lay.string(joint)
    lay.prim("I", 4)  # points count = 1
    lay.prim("I", 4)  # transforms count = 1
    lay.prim("d", 8, 7)  # translation xyz, rotation xyzw
    lay.prim("I", 4)  # velocities count = 1
    lay.prim("d", 8, 6)
    lay.prim("I", 4)  # accelerations count = 1
    lay.prim("d", 8, 6)
    lay.prim("i", 4)
    lay.prim("I", 4)  # time_from_start
    return lay.compile(), (*_str(WORLD_FRAME), 1, *_str(joint))


def encode_reference(stamp: int, joint: str, ref: SlotReference) -> bytes:
    """trajectory_msgs/MultiDOFJointTrajectory with one joint and one point in frame world:
    transforms[0] = slot position (m) and yaw theta; velocities[0] = (vx, vy) m/s, angular.z =
    omega; accelerations[0] = (ax, ay) m/s^2, angular.z = alpha; time_from_start 0."""
    st, head = _reference_layout(joint)
    sec, nsec = divmod(stamp, _NS)
    qz, qw = _yaw_quaternion(ref.theta)
    return st.pack(
        ENCAPSULATION, sec, nsec, *head, 1,
        1, ref.x, ref.y, 0.0, 0.0, 0.0, qz, qw,
        1, ref.vx, ref.vy, 0.0, 0.0, 0.0, ref.omega,
        1, ref.ax, ref.ay, 0.0, 0.0, 0.0, ref.alpha,
        0, 0,
    )


# -------------------------------------------------------------------- Clock, TimeReference
_CLOCK = struct.Struct("<4siI")  # 12 bytes: already a multiple of 4


def encode_clock(stamp: int) -> bytes:
    """rosgraph_msgs/Clock = stamp (ns)."""
    return _CLOCK.pack(ENCAPSULATION, *divmod(stamp, _NS))


@lru_cache(maxsize=8)
def _time_reference_layout(source: str) -> tuple[struct.Struct, tuple]:
    lay = _Layout()
    lay.prim("i", 4)
    lay.prim("I", 4)
    lay.string("")
    lay.prim("i", 4)
    lay.prim("I", 4)  # time_ref
    lay.string(source)
    return lay.compile(), _str(source)


def encode_time_reference(stamp: int, time_ref: int, source: str) -> bytes:
    """sensor_msgs/TimeReference: header.stamp = stamp, time_ref (both ns), source."""
    st, (ls, s) = _time_reference_layout(source)
    return st.pack(ENCAPSULATION, *divmod(stamp, _NS), *_EMPTY, *divmod(time_ref, _NS), ls, s)


# --------------------------------------------------------------------------- Vector3Stamped
@lru_cache(maxsize=8)
def _vector3_stamped_layout(frame: str) -> tuple[struct.Struct, tuple]:
    lay = _Layout()
    lay.prim("i", 4)
    lay.prim("I", 4)  # header.stamp
    lay.string(frame)  # header.frame_id
    lay.prim("d", 8, 3)  # vector: x, y, z
    return lay.compile(), _str(frame)


def encode_vector3_stamped(stamp: int, x: float, y: float, z: float,
                           frame: str = WORLD_FRAME) -> bytes:
    """geometry_msgs/Vector3Stamped: header (stamp ns, ``frame``) and vector (x, y, z), in
    the units of what it carries."""
    st, (lf, f) = _vector3_stamped_layout(frame)
    return st.pack(ENCAPSULATION, *divmod(stamp, _NS), lf, f, x, y, z)


# ------------------------------------------------------------------------------- TFMessage
class FrameTransform(NamedTuple):
    """One geometry_msgs/TransformStamped: where frame ``child`` is in frame ``parent`` at
    ``stamp`` (int ns): translation (x, y, z) in m, rotation by ``yaw`` (rad) about z."""

    stamp: int
    parent: str
    child: str
    x: float
    y: float
    z: float
    yaw: float


@lru_cache(maxsize=64)
def _tf_layout(frames: tuple[tuple[str, str], ...]) -> tuple[struct.Struct, tuple]:
    lay = _Layout()
    lay.prim("I", 4)  # transforms count
    strings = []
    for parent, child in frames:
        lay.prim("i", 4)
        lay.prim("I", 4)  # header.stamp
        lay.string(parent)  # header.frame_id
        lay.string(child)  # child_frame_id
        lay.prim("d", 8, 7)  # transform: translation xyz, rotation xyzw
        strings.append((*_str(parent), *_str(child)))
    return lay.compile(), tuple(strings)


def encode_tf(transforms: Sequence[FrameTransform]) -> bytes:
    """tf2_msgs/TFMessage of these transforms, in this order (each with its own stamp)."""
    st, strings = _tf_layout(tuple((t.parent, t.child) for t in transforms))
    values: list = [ENCAPSULATION, len(transforms)]
    for t, names in zip(transforms, strings, strict=True):
        qz, qw = _yaw_quaternion(t.yaw)
        values += (*divmod(t.stamp, _NS), *names, t.x, t.y, t.z, 0.0, 0.0, qz, qw)
    return st.pack(*values)


# ----------------------------------------------------------------------------- MarkerArray
class MarkerSpec(NamedTuple):
    """One visualization_msgs/Marker, action ADD, no lifetime, not frame locked, no texture or
    mesh: ``kind`` is the marker type (ARROW = 0 ...); pose (x, y, z, qx, qy, qz, qw) m; scale
    (m); colour and per-point colours RGBA in [0, 1]; points (x, y, z) m; text."""

    stamp: int
    frame: str
    ns: str
    marker_id: int
    kind: int
    pose: tuple[float, float, float, float, float, float, float]
    scale: tuple[float, float, float]
    colour: tuple[float, float, float, float]
    points: tuple[tuple[float, float, float], ...] = ()
    colours: tuple[tuple[float, float, float, float], ...] = ()
    text: str = ""


def encode_marker_array(markers: Sequence[MarkerSpec]) -> bytes:
    """visualization_msgs/MarkerArray of these markers, in this order (see MarkerSpec)."""
    out = [ENCAPSULATION, _U32.pack(len(markers))]
    pos = 4  # offset after the encapsulation header
    for m in markers:
        pos = _marker(out, pos, m)
    out.append(b"\x00" * (-pos % 4))
    return b"".join(out)


def _pad(out: list[bytes], pos: int, n: int) -> int:
    pad = -pos % n
    if pad:
        out.append(b"\x00" * pad)
    return pos + pad


def _put_string(out: list[bytes], pos: int, text: str) -> int:
    raw = text.encode() + b"\x00"
    pos = _pad(out, pos, 4)
    out.append(_U32.pack(len(raw)) + raw)
    return pos + 4 + len(raw)


def _marker(out: list[bytes], pos: int, m: MarkerSpec) -> int:
    """Append one marker's CDR at offset ``pos`` (from after the encapsulation); new offset."""
    pos = _pad(out, pos, 4)
    out.append(_TIME.pack(*divmod(m.stamp, _NS)))
    pos = _put_string(out, pos + 8, m.frame)
    pos = _put_string(out, pos, m.ns)
    pos = _pad(out, pos, 4)
    # id, type, action (12 bytes), then the doubles aligned to 8.
    out.append(_IDS.pack(m.marker_id, m.kind, 0))
    pos = _pad(out, pos + 12, 8)
    out.append(_POSE_SCALE_COLOUR.pack(*m.pose, *m.scale, *m.colour, 0, 0, False))
    pos += _POSE_SCALE_COLOUR.size
    pos = _pad(out, pos, 4)
    out.append(_U32.pack(len(m.points)))
    pos += 4
    if m.points:
        pos = _pad(out, pos, 8)
        out.append(struct.pack(f"<{3 * len(m.points)}d", *(v for p in m.points for v in p)))
        pos += 24 * len(m.points)
    pos = _pad(out, pos, 4)
    out.append(_U32.pack(len(m.colours)))
    pos += 4
    if m.colours:
        out.append(struct.pack(f"<{4 * len(m.colours)}f", *(v for c in m.colours for v in c)))
        pos += 16 * len(m.colours)
    pos = _put_string(out, pos, "")  # texture_resource
    pos = _pad(out, pos, 4)
    out.append(_TIME.pack(0, 0))  # texture.header.stamp
    pos = _put_string(out, pos + 8, "")  # texture.header.frame_id
    pos = _put_string(out, pos, "")  # texture.format
    for _ in range(2):  # texture.data, uv_coordinates: empty
        pos = _pad(out, pos, 4)
        out.append(_U32.pack(0))
        pos += 4
    pos = _put_string(out, pos, m.text)
    pos = _put_string(out, pos, "")  # mesh_resource
    pos = _put_string(out, pos, "")  # mesh_file.filename
    pos = _pad(out, pos, 4)
    out.append(_U32.pack(0) + b"\x00")  # mesh_file.data empty, mesh_use_embedded_materials
    return pos + 5


_IDS = struct.Struct("<3i")  # id, type, action (ADD)
_POSE_SCALE_COLOUR = struct.Struct("<10d4fiI?")  # pose, scale, color, lifetime, frame_locked


# ---------------------------------------------------------------------------------- reading
class WireError(ValueError):
    """A serialized message that cannot be read: one line naming the field."""


class _Reader:
    __slots__ = ("data", "pos", "what")

    def __init__(self, data: bytes, what: str) -> None:
        if len(data) < 4 or data[1] != 1:
            raise WireError(f"{what}: not a little-endian CDR message")
        self.data = data
        self.pos = 0
        self.what = what

    def align(self, n: int) -> None:
        self.pos += (-self.pos) % n

    def unpack(self, st: struct.Struct, size: int) -> tuple:
        self.align(size)
        try:
            out = st.unpack_from(self.data, 4 + self.pos)
        except struct.error:
            raise WireError(f"{self.what}: message is truncated") from None
        self.pos += st.size
        return out

    def u32(self) -> int:
        return self.unpack(_U32, 4)[0]

    def string(self) -> str:
        n = self.u32()
        start = 4 + self.pos
        raw = self.data[start:start + n]
        if len(raw) != n or n == 0:
            raise WireError(f"{self.what}: message is truncated")
        self.pos += n
        return raw[:-1].decode()

    def doubles(self, n: int) -> tuple[float, ...]:
        return self.unpack(_doubles(n), 8)

    def double_seq(self, field: str, limit: int = 64) -> tuple[float, ...]:
        n = self.u32()
        if n > limit:
            raise WireError(f"{self.what}: field '{field}' has {n} values")
        return self.doubles(n) if n else ()


@lru_cache(maxsize=16)
def _doubles(n: int) -> struct.Struct:
    return struct.Struct(f"<{n}d")


def read_stamp(data: bytes) -> int:
    """header.stamp (ns) of any message that starts with a Header or a Time."""
    sec, nsec = _TIME.unpack_from(data, 4)
    return sec * _NS + nsec


def _checked_stamp(data: bytes, what: str) -> int:
    """header.stamp (ns), or WireError when it is truncated or its nanosec is >= 1e9 (such a
    stamp is not a valid builtin_interfaces/Time and could alias a real one: 0 s + 1e10 ns)."""
    try:
        sec, nsec = _TIME.unpack_from(data, 4)
    except struct.error:
        raise WireError(f"{what}: message is truncated") from None
    if nsec >= _NS:
        raise WireError(f"{what}: field 'header.stamp.nanosec' is {nsec}, must be < 1e9")
    return sec * _NS + nsec


def _finite(what: str, names: tuple[str, ...], values: tuple[float, ...]) -> None:
    for name, v in zip(names, values, strict=True):
        if not math.isfinite(v):
            raise WireError(f"{what}: field '{name}' is not finite ({v})")


QUATERNION_TOLERANCE = 1e-3
"""A quaternion whose squared norm differs from 1 by more than this is rejected (tf2 warns
about such "denormalized" quaternions; the yaw formula below assumes a unit one)."""


def _yaw(x: float, y: float, z: float, w: float, what: str, field: str) -> float:
    """Yaw (rad) of a unit quaternion; WireError naming the field if it is not one."""
    norm2 = x * x + y * y + z * z + w * w
    if abs(norm2 - 1.0) > QUATERNION_TOLERANCE:
        kind = ("a zero quaternion" if norm2 == 0.0
                else f"not a unit quaternion (norm {math.sqrt(norm2):.6g})")
        raise WireError(f"{what}: field '{field}' is {kind}")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


_ODOM_FIELDS = ("pose.position.x", "pose.position.y", "pose.orientation.x", "pose.orientation.y",
                "pose.orientation.z", "pose.orientation.w", "twist.linear.x", "twist.angular.z")


def decode_odometry(data: bytes) -> tuple[int, Pose2D]:
    """(stamp ns, Pose2D) of a serialized nav_msgs/Odometry; WireError naming a bad field."""
    r = _Reader(data, "Odometry")
    stamp = _checked_stamp(data, "Odometry")
    r.pos = 8
    r.string()
    r.string()
    px, py, _, qx, qy, qz, qw = r.doubles(7)
    r.doubles(36)
    vx, _, _, _, _, wz = r.doubles(6)
    _finite("Odometry", _ODOM_FIELDS, (px, py, qx, qy, qz, qw, vx, wz))
    return stamp, Pose2D(px, py, _yaw(qx, qy, qz, qw, "Odometry", "pose.orientation"), vx, wz)


def _joint_arrays(data: bytes, what: str) -> tuple[int, tuple[int, int], list[tuple[float, ...]]]:
    r = _Reader(data, what)
    stamp = _checked_stamp(data, what)
    r.pos = 8
    r.string()
    n = r.u32()
    if n > 64:
        raise WireError(f"{what}: field 'name' has {n} entries")
    names = [r.string() for _ in range(n)]
    if len(names) != 2 or set(names) != set(WHEEL_JOINTS):
        raise WireError(
            f"{what}: field 'name' must be exactly {list(WHEEL_JOINTS)} (any order), got {names}"
        )
    order = (0, 1) if names[0] == WHEEL_JOINTS[0] else (1, 0)
    arrays = [r.double_seq(f) for f in ("position", "velocity", "effort")]
    return stamp, order, arrays


def _pair(what: str, field: str, values: tuple[float, ...], order: tuple[int, int]
          ) -> tuple[float, float]:
    if len(values) != 2:
        raise WireError(f"{what}: field '{field}' must have 2 values (one per wheel), "
                        f"got {len(values)}")
    a, b = values[order[0]], values[order[1]]
    if not (math.isfinite(a) and math.isfinite(b)):
        raise WireError(f"{what}: field '{field}' is not finite: [{a}, {b}] (right, left)")
    return a, b


def decode_joint_state(data: bytes) -> tuple[int, WheelState]:
    """(stamp ns, WheelState) of a serialized joint_states message, mapped by joint name."""
    what = "JointState"
    stamp, order, (pos, vel, eff) = _joint_arrays(data, what)
    ar, al = _pair(what, "position", pos, order)
    sr, sl = _pair(what, "velocity", vel, order)
    er, el = _pair(what, "effort", eff, order)
    return stamp, WheelState(ar, al, sr, sl, er, el)


def decode_torque_command(data: bytes) -> tuple[int, tuple[float, float]]:
    """(stamp ns, (tau_r, tau_l) N m) of a serialized wheel_torque_cmd, mapped by joint name."""
    what = "wheel torque command"
    stamp, order, (_, _, eff) = _joint_arrays(data, what)
    return stamp, _pair(what, "effort", eff, order)


def decode_speed_reference(data: bytes) -> tuple[int, tuple[float, float] | None]:
    """(stamp ns, eta_d = (right, left) rad/s) of a serialized wheel_torque_cmd: the
    controller's wheel-speed reference in its velocity, mapped by joint name; None when the
    velocity is empty (a controller that does not publish it). WireError: bad joint names, or a
    velocity that is not two finite values."""
    what = "wheel torque command"
    stamp, order, (_, vel, _) = _joint_arrays(data, what)
    return stamp, _pair(what, "velocity", vel, order) if vel else None


_REF_FIELDS = ("transforms[0].translation.x", "transforms[0].translation.y",
               "transforms[0].rotation.x", "transforms[0].rotation.y",
               "transforms[0].rotation.z", "transforms[0].rotation.w",
               "velocities[0].linear.x", "velocities[0].linear.y", "velocities[0].angular.z",
               "accelerations[0].linear.x", "accelerations[0].linear.y",
               "accelerations[0].angular.z")


def _one(what: str, field: str, count: int) -> None:
    """The contract's reference holds exactly one point with one of each (docs/interfaces.md)."""
    if count != 1:
        raise WireError(f"{what}: field '{field}' must hold exactly 1 element, got {count}")


def decode_reference(data: bytes, joint: str | None = None) -> tuple[int, SlotReference]:
    """(stamp ns, SlotReference) of a serialized reference (first joint, first point)."""
    what = "reference"
    r = _Reader(data, what)
    stamp = _checked_stamp(data, what)
    r.pos = 8
    r.string()
    n = r.u32()
    names = [r.string() for _ in range(min(n, 64))]
    if n != 1:
        raise WireError(f"{what}: field 'joint_names' must hold one joint, got {names}")
    if joint is not None and names[0] != joint:
        raise WireError(f"{what}: field 'joint_names' is {names}, expected ['{joint}']")
    _one(what, "points", r.u32())
    values = []
    for field, count in (("transforms", 7), ("velocities", 6), ("accelerations", 6)):
        _one(what, f"points[0].{field}", r.u32())
        values.append(r.doubles(count))
    (tx, ty, _, qx, qy, qz, qw), (vx, vy, _, _, _, wz), (ax, ay, _, _, _, az) = values
    _finite(what, _REF_FIELDS, (tx, ty, qx, qy, qz, qw, vx, vy, wz, ax, ay, az))
    theta = _yaw(qx, qy, qz, qw, what, "transforms[0].rotation")
    return stamp, SlotReference(tx, ty, theta, vx, vy, wz, ax, ay, az)


_TF_FIELDS = ("translation.x", "translation.y", "translation.z", "rotation.x", "rotation.y",
              "rotation.z", "rotation.w")


def decode_tf(data: bytes) -> list[FrameTransform]:
    """The transforms of a serialized tf2_msgs/TFMessage (yaw of each rotation; the encoder
    writes rotations about z only); WireError naming a bad field."""
    what = "TFMessage"
    r = _Reader(data, what)
    n = r.u32()
    if n > 4096:
        raise WireError(f"{what}: field 'transforms' has {n} entries")
    out = []
    for i in range(n):
        sec, nsec = r.unpack(_TIME, 4)
        if nsec >= _NS:
            raise WireError(f"{what}: field 'transforms[{i}].header.stamp.nanosec' is {nsec}")
        parent, child = r.string(), r.string()
        values = r.doubles(7)
        _finite(what, tuple(f"transforms[{i}].transform.{f}" for f in _TF_FIELDS), values)
        x, y, z, qx, qy, qz, qw = values
        yaw = _yaw(qx, qy, qz, qw, what, f"transforms[{i}].transform.rotation")
        out.append(FrameTransform(sec * _NS + nsec, parent, child, x, y, z, yaw))
    return out


class WireLink:
    """The round trip of a value through its message: what a subscriber decodes.

    ``simulate`` passes it to the TeamStepper so that the controllers see exactly the numbers
    they see in the graph (a yaw carried as a quaternion comes back rounded in its last bits).

    Only the yaw changes on the way: every other value travels as a double, unchanged. So the
    link computes just that, with the encoders' ``_yaw_quaternion`` and the decoders' checks
    and ``_yaw``, in the decoders' order: the same numbers (and the same WireError for a
    non-finite value) as encode_odometry then decode_odometry (likewise for references),
    without building and parsing the bytes, which cost more than the controller (simulate's
    hot path).
    """

    def pose(self, pose: Pose2D) -> Pose2D:
        """An odometry pose after encode_odometry then decode_odometry."""
        qz, qw = _yaw_quaternion(pose.yaw)
        x, y, v, om = float(pose.x), float(pose.y), float(pose.v), float(pose.omega)
        _finite("Odometry", _ODOM_FIELDS, (x, y, 0.0, 0.0, qz, qw, v, om))
        return Pose2D(x, y, _yaw(0.0, 0.0, qz, qw, "Odometry", "pose.orientation"), v, om)

    def reference(self, ref: SlotReference) -> SlotReference:
        """A slot reference after encode_reference then decode_reference."""
        what = "reference"
        qz, qw = _yaw_quaternion(ref.theta)
        x, y, vx, vy = float(ref.x), float(ref.y), float(ref.vx), float(ref.vy)
        om, ax, ay, al = float(ref.omega), float(ref.ax), float(ref.ay), float(ref.alpha)
        _finite(what, _REF_FIELDS, (x, y, 0.0, 0.0, qz, qw, vx, vy, om, ax, ay, al))
        theta = _yaw(0.0, 0.0, qz, qw, what, "transforms[0].rotation")
        return SlotReference(x, y, theta, vx, vy, om, ax, ay, al)
