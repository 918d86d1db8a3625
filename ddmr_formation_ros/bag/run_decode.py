"""Vectorized decoding of the per-step messages that :func:`..reader.read_run` needs.

The messages of one topic almost always share one layout (the same frame names, joint names
and array lengths), so every value sits at the same offset in every payload. The layout is
taken from the first message that :mod:`ddmr_formation_ros.wire` decodes: the offsets of the
values it reads and the bytes that fix the layout (string lengths and contents, counts). Each
payload with those bytes equal and at least as long is decoded with numpy at those offsets,
with the same checks as wire (finite values, non-zero quaternion); any other payload goes
through the wire decoder itself. The results are the wire decoders' to the last bit.

Each decoder returns (stamps, values): header stamps (int ns) of the payloads that have one
(at least 12 bytes), in the payloads' order, and their values, NaN in a row that does not
decode (the wire decoder would have raised).
"""

from __future__ import annotations

import contextlib
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ddmr_formation_ros import wire
from ddmr_formation_ros.bag.mcap_index import ChannelPayloads, gather, same_bytes

__all__ = ["actual_row", "command_row", "decode_actual", "decode_command", "decode_desired",
           "decode_speed"]

FloatArray = NDArray[np.float64]
Rows = NDArray[np.int64]
"""Indexes of payloads."""
_NS = 1_000_000_000
_U32 = struct.Struct("<I")
_STAMP_END = 12
"""Payload bytes up to the end of header.stamp: encapsulation (4), sec (4), nanosec (4)."""
_TEMPLATE_TRIES = 8
"""How many leading payloads to try for a layout before decoding every payload with wire."""


class _Trace:
    """Follows wire's reads through one payload, recording absolute payload offsets."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 8  # after header.stamp, counted from after the encapsulation header

    def align(self, n: int) -> None:
        self.pos += (-self.pos) % n

    def u32(self) -> tuple[int, int]:
        """(absolute offset, value) of the next uint32."""
        self.align(4)
        at = 4 + self.pos
        self.pos += 4
        return at, _U32.unpack_from(self.data, at)[0]

    def string(self) -> None:
        n = self.u32()[1]
        self.pos += n

    def doubles(self, n: int) -> int:
        """Absolute offset of the next n doubles."""
        self.align(8)
        at = 4 + self.pos
        self.pos += 8 * n
        return at

    @property
    def end(self) -> int:
        """Absolute offset just after what has been read."""
        return 4 + self.pos


@dataclass(frozen=True)
class _Layout:
    """Where the values are in payloads like the template, and what must equal it.

    Attributes:
        fixed: (offset, template bytes) that a payload must repeat to share the layout.
        end: payload size needed (bytes).
        values: offset of each group of doubles, by name.
        counts: the number of doubles of each array of variable length (JointState), by name.
    """

    fixed: tuple[tuple[int, bytes], ...]
    end: int
    values: dict[str, int]
    counts: dict[str, int] = field(default_factory=dict)


def _odometry_layout(data: bytes) -> _Layout:
    tr = _Trace(data)
    tr.string()
    tr.string()
    pose = tr.doubles(7)
    tr.doubles(36)
    twist = tr.doubles(6)
    return _Layout(((_STAMP_END, data[_STAMP_END:pose]),), tr.end, {"pose": pose, "twist": twist})


def _reference_layout(data: bytes) -> _Layout:
    tr = _Trace(data)
    tr.string()
    for _ in range(tr.u32()[1]):
        tr.string()
    tr.u32()  # points
    fixed, values = [], {}
    for name, count in (("transforms", 7), ("velocities", 6), ("accelerations", 6)):
        at, _ = tr.u32()
        fixed.append((at, data[at:at + 4]))
        values[name] = tr.doubles(count)
    first = fixed[0][0] + 4
    fixed[0] = (_STAMP_END, data[_STAMP_END:first])
    return _Layout(tuple(fixed), tr.end, values)


def _joint_state_layout(data: bytes) -> _Layout:
    tr = _Trace(data)
    tr.string()
    for _ in range(tr.u32()[1]):
        tr.string()
    fixed, values, counts = [], {}, {}
    for name in ("position", "velocity", "effort"):
        at, n = tr.u32()
        fixed.append((at, data[at:at + 4]))
        counts[name] = n
        values[name] = tr.doubles(n) if n else tr.end
    fixed[0] = (_STAMP_END, data[_STAMP_END:fixed[0][0] + 4])
    return _Layout(tuple(fixed), tr.end, values, counts)


def _stamps(p: ChannelPayloads) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Indexes of the payloads that have a header stamp, and those stamps (int ns)."""
    has = np.flatnonzero(p.size >= _STAMP_END)
    sec = gather(p, 4, "<i4", 1, has)[:, 0].astype(np.int64)
    nsec = gather(p, 8, "<u4", 1, has)[:, 0].astype(np.int64)
    return has, sec * _NS + nsec


def _doubles(p: ChannelPayloads, rows: Rows, at: int, n: int) -> FloatArray:
    """n doubles at payload offset ``at`` of the payloads ``rows``, shape (M, n)."""
    return gather(p, at, "<f8", n, rows)


def _yaw(q: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Yaw of quaternions q = (x, y, z, w) rows as wire computes it, and which are non-zero."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    nonzero = ~((x == 0.0) & (y == 0.0) & (z == 0.0) & (w == 0.0))
    num, den = 2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)
    # math.atan2 (libm), as wire: numpy's own arctan2 differs from it in the last bit at times.
    yaw = np.fromiter(map(math.atan2, num.tolist(), den.tolist()), np.float64, count=num.size)
    return yaw, nonzero


def _decode(
    p: ChannelPayloads,
    width: int,
    layout_of: Callable[[bytes], _Layout],
    slow: Callable[[bytes], tuple[float, ...]],
    fast: Callable[[ChannelPayloads, Rows, _Layout], FloatArray],
) -> tuple[NDArray[np.int64], FloatArray]:
    """Stamps and values of every payload: ``fast`` for those sharing the layout, else ``slow``.

    ``slow(payload)`` returns the values or raises ValueError (then NaN); ``fast`` returns the
    values of the rows given, NaN where wire would have raised.
    """
    index, stamps = _stamps(p)
    values = np.full((index.size, width), np.nan)
    layout = None
    for i in index[:_TEMPLATE_TRIES]:
        data = p.payload(int(i))
        try:
            slow(data)
        except ValueError:
            continue
        layout = layout_of(data)
        break
    same = np.zeros(index.size, dtype=bool)
    if layout is not None:
        cand = np.flatnonzero(p.size[index] >= layout.end)  # positions in ``index``
        ok = gather(p, 1, "u1", 1, index[cand])[:, 0] == 1  # little-endian, as wire requires
        for at, raw in layout.fixed:
            ok &= same_bytes(p, at, raw, index[cand])
        same[cand[ok]] = True
        if same.any():
            values[same] = fast(p, index[same], layout)
    for j in np.flatnonzero(~same):
        with contextlib.suppress(ValueError):  # NaN: the wire decoder raised
            values[j] = slow(p.payload(int(index[j])))
    return stamps, values


def _nan_unless(good: NDArray[np.bool_], values: FloatArray) -> FloatArray:
    values[~good] = np.nan
    return values


# ------------------------------------------------------------------------------ per topic


def actual_row(data: bytes) -> tuple[float, ...]:
    """x, y (m), yaw (rad), yaw rate omega (rad/s), forward speed v (m/s) of a ground_truth;
    ValueError if it does not decode."""
    pose = wire.decode_odometry(data)[1]
    return pose.x, pose.y, pose.yaw, pose.omega, pose.v


def _actual_fast(p: ChannelPayloads, rows: Rows, lay: _Layout) -> FloatArray:
    pose = _doubles(p, rows, lay.values["pose"], 7)
    twist = _doubles(p, rows, lay.values["twist"], 6)
    yaw, nonzero = _yaw(pose[:, 3:7])
    checked = np.column_stack([pose[:, [0, 1, 3, 4, 5, 6]], twist[:, [0, 5]]])
    good = np.isfinite(checked).all(axis=1) & nonzero
    return _nan_unless(good, np.column_stack([pose[:, 0], pose[:, 1], yaw, twist[:, 5],
                                              twist[:, 0]]))


def decode_actual(p: ChannelPayloads) -> tuple[NDArray[np.int64], FloatArray]:
    """ground_truth (nav_msgs/Odometry): columns x, y (m), yaw (rad), yaw rate twist
    angular.z (rad/s), forward speed twist linear.x (m/s); see :func:`actual_row`."""
    return _decode(p, 5, _odometry_layout, actual_row, _actual_fast)


def _desired_slow(data: bytes) -> tuple[float, ...]:
    r = wire.decode_reference(data)[1]
    return r.x, r.y, r.theta, r.vx, r.vy, r.omega


def _desired_fast(p: ChannelPayloads, rows: Rows, lay: _Layout) -> FloatArray:
    tf = _doubles(p, rows, lay.values["transforms"], 7)
    vel = _doubles(p, rows, lay.values["velocities"], 6)
    acc = _doubles(p, rows, lay.values["accelerations"], 6)
    theta, nonzero = _yaw(tf[:, 3:7])
    checked = np.column_stack([tf[:, [0, 1, 3, 4, 5, 6]], vel[:, [0, 1, 5]], acc[:, [0, 1, 5]]])
    good = np.isfinite(checked).all(axis=1) & nonzero
    out = np.column_stack([tf[:, 0], tf[:, 1], theta, vel[:, 0], vel[:, 1], vel[:, 5]])
    return _nan_unless(good, out)


def decode_desired(p: ChannelPayloads) -> tuple[NDArray[np.int64], FloatArray]:
    """reference (MultiDOFJointTrajectory): columns x, y (m), theta (rad), vx, vy (m/s),
    omega (rad/s) of the slot."""
    return _decode(p, 6, _reference_layout, _desired_slow, _desired_fast)


def _wheel_order(p: ChannelPayloads, rows: Rows) -> list[int]:
    """Columns [right, left] of the joint arrays, from the names of the first of ``rows``."""
    first = p.payload(int(rows[0]))
    order = wire._joint_arrays(first, "JointState")[1]
    return list(order)


def _speed_slow(data: bytes) -> tuple[float, ...]:
    w = wire.decode_joint_state(data)[1]
    return w.speed_r, w.speed_l


def _speed_fast(p: ChannelPayloads, rows: Rows, lay: _Layout) -> FloatArray:
    order = _wheel_order(p, rows)
    pos = _doubles(p, rows, lay.values["position"], 2)
    vel = _doubles(p, rows, lay.values["velocity"], 2)
    eff = _doubles(p, rows, lay.values["effort"], 2)
    good = np.isfinite(np.column_stack([pos, vel, eff])).all(axis=1)
    return _nan_unless(good, vel[:, order])


def decode_speed(p: ChannelPayloads) -> tuple[NDArray[np.int64], FloatArray]:
    """joint_states (JointState): columns wheel speed right, left (rad/s)."""
    return _decode(p, 2, _joint_state_layout, _speed_slow, _speed_fast)


_NAN2 = (math.nan, math.nan)


def command_row(data: bytes) -> tuple[float, ...]:
    """tau_r, tau_l (N m), eta_d_r, eta_d_l (rad/s) of a wheel_torque_cmd: the torques
    (effort) and the controller's wheel-speed reference (velocity; NaN when it is empty or not
    two finite values). ValueError when the torques do not decode."""
    tau = wire.decode_torque_command(data)[1]
    try:
        eta = wire.decode_speed_reference(data)[1] or _NAN2
    except ValueError:
        eta = _NAN2
    return (*tau, *eta)


def _command_fast(p: ChannelPayloads, rows: Rows, lay: _Layout) -> FloatArray:
    order = _wheel_order(p, rows)
    eff = _doubles(p, rows, lay.values["effort"], 2)[:, order]
    eta = np.full_like(eff, np.nan)
    if lay.counts["velocity"] == 2:  # else wire finds no reference (empty, or not a pair)
        vel = _doubles(p, rows, lay.values["velocity"], 2)[:, order]
        finite = np.isfinite(vel).all(axis=1)
        eta[finite] = vel[finite]
    return _nan_unless(np.isfinite(eff).all(axis=1), np.column_stack([eff, eta]))


def decode_command(p: ChannelPayloads) -> tuple[NDArray[np.int64], FloatArray]:
    """wheel_torque_cmd (JointState): columns commanded torque right, left (N m) and the
    wheel-speed reference eta_d right, left (rad/s); see :func:`command_row`."""
    return _decode(p, 4, _joint_state_layout, command_row, _command_fast)

