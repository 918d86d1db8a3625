"""Vectorized decoding of the per-step messages that :func:`..bag.reader.read_run` needs.

The messages of one topic almost always share one shape (the same frame names, joint names
and array lengths), so every value sits at the same offset in every payload. The shape is
taken from the first payload that the scalar decoder reads; every payload with that layout's
constant bytes (:func:`.cdr.same_layout`) is decoded with numpy at the layout's offsets, with
the declaration's value checks (:meth:`.cdr.Message.read_rows`); any other payload goes
through the scalar decoder. The results are the scalar decoders' to the last bit.

Each decoder returns (stamps, values): header stamps (int ns) of the payloads that have one
(at least 12 bytes), in the payloads' order, and their values, NaN in a row that does not
decode (the scalar decoder would have raised).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ..bag.mcap_index import ChannelPayloads, gather
from . import schema
from .cdr import NS, STAMP_END, Message, same_layout

__all__ = ["actual_row", "command_row", "decode_actual", "decode_command", "decode_desired",
           "decode_speed"]

FloatArray = NDArray[np.float64]
Columns = Callable[[tuple, dict[str, FloatArray], dict[str, FloatArray]],
                   tuple[FloatArray, NDArray[np.bool_]]]
"""(shape, doubles, yaws) of rows of one layout -> their columns, and which rows are good."""
_TEMPLATE_TRIES = 8
"""How many leading payloads to try for a shape before decoding every payload one by one."""


def _stamps(p: ChannelPayloads) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Indexes of the payloads that have a header stamp, and those stamps (int ns)."""
    has = np.flatnonzero(p.size >= STAMP_END)
    sec = gather(p, 4, "<i4", 1, has)[:, 0].astype(np.int64)
    nsec = gather(p, 8, "<u4", 1, has)[:, 0].astype(np.int64)
    return has, sec * NS + nsec


def _decode(p: ChannelPayloads, message: Message, what: str, width: int,
            row: Callable[[bytes], tuple[float, ...]], columns: Columns
            ) -> tuple[NDArray[np.int64], FloatArray]:
    """Stamps and values of every payload: ``columns`` of the rows of the first decodable
    payload's layout, ``row(payload)`` (ValueError: NaN) for the others."""
    index, stamps = _stamps(p)
    values = np.full((index.size, width), np.nan)
    same = np.zeros(index.size, dtype=bool)
    for i in index[:_TEMPLATE_TRIES]:
        template = p.payload(int(i))
        try:
            row(template)
        except ValueError:
            continue
        shape = message.read(template, what).shape
        lay = message.layout(shape)
        same = same_layout(p, index, lay, template)
        if same.any():
            doubles, yaws, good = message.read_rows(p, index[same], lay)
            out, also = columns(shape, doubles, yaws)
            out[~(good & also)] = np.nan
            values[same] = out
        break
    for j in np.flatnonzero(~same):
        with contextlib.suppress(ValueError):  # NaN: the scalar decoder raised
            values[j] = row(p.payload(int(index[j])))
    return stamps, values


def _finite(*arrays: FloatArray) -> NDArray[np.bool_]:
    return np.isfinite(np.column_stack(arrays)).all(axis=1)


# ------------------------------------------------------------------------------ per topic
def actual_row(data: bytes) -> tuple[float, ...]:
    """x, y (m), yaw (rad), yaw rate omega (rad/s), forward speed v (m/s) of a ground_truth;
    ValueError if it does not decode."""
    pose = schema.decode_odometry(data)[1]
    return pose.x, pose.y, pose.yaw, pose.omega, pose.v


def _actual(shape: tuple, d: dict[str, FloatArray], yaws: dict[str, FloatArray]
            ) -> tuple[FloatArray, NDArray[np.bool_]]:
    pose, twist = d["pose.pose"], d["twist.twist"]
    out = np.column_stack([pose[:, 0], pose[:, 1], yaws["pose.orientation"], twist[:, 5],
                           twist[:, 0]])
    return out, np.ones(len(out), dtype=bool)


def decode_actual(p: ChannelPayloads) -> tuple[NDArray[np.int64], FloatArray]:
    """ground_truth (nav_msgs/Odometry): columns x, y (m), yaw (rad), yaw rate twist
    angular.z (rad/s), forward speed twist linear.x (m/s); see :func:`actual_row`."""
    return _decode(p, schema.ODOMETRY, schema.ODOMETRY.what, 5, actual_row, _actual)


def _desired_row(data: bytes) -> tuple[float, ...]:
    r = schema.decode_reference(data)[1]
    return r.x, r.y, r.theta, r.vx, r.vy, r.omega


def _desired(shape: tuple, d: dict[str, FloatArray], yaws: dict[str, FloatArray]
             ) -> tuple[FloatArray, NDArray[np.bool_]]:
    tf, vel = d["points[0].transforms[0]"], d["points[0].velocities[0]"]
    out = np.column_stack([tf[:, 0], tf[:, 1], yaws["transforms[0].rotation"], vel[:, 0],
                           vel[:, 1], vel[:, 5]])
    return out, np.ones(len(out), dtype=bool)


def decode_desired(p: ChannelPayloads) -> tuple[NDArray[np.int64], FloatArray]:
    """reference (MultiDOFJointTrajectory): columns x, y (m), theta (rad), vx, vy (m/s),
    omega (rad/s) of the slot."""
    return _decode(p, schema.TRAJECTORY, schema.TRAJECTORY.what, 6, _desired_row, _desired)


def _speed_row(data: bytes) -> tuple[float, ...]:
    w = schema.decode_joint_state(data)[1]
    return w.speed_r, w.speed_l


def _speed(shape: tuple, d: dict[str, FloatArray], yaws: dict[str, FloatArray]
           ) -> tuple[FloatArray, NDArray[np.bool_]]:
    order = list(schema.wheel_order(shape[1]))  # the scalar decoder checked: 2 of each
    return d["velocity"][:, order], _finite(d["position"], d["velocity"], d["effort"])


def decode_speed(p: ChannelPayloads) -> tuple[NDArray[np.int64], FloatArray]:
    """joint_states (JointState): columns wheel speed right, left (rad/s)."""
    return _decode(p, schema.JOINT_STATE, schema.JOINT_STATE.what, 2, _speed_row, _speed)


_NAN2 = (math.nan, math.nan)


def command_row(data: bytes) -> tuple[float, ...]:
    """tau_r, tau_l (N m), eta_d_r, eta_d_l (rad/s) of a wheel_torque_cmd: the torques
    (effort) and the controller's wheel-speed reference (velocity; NaN when it is empty or not
    two finite values). ValueError when the torques do not decode."""
    tau = schema.decode_torque_command(data)[1]
    try:
        eta = schema.decode_speed_reference(data)[1] or _NAN2
    except ValueError:
        eta = _NAN2
    return (*tau, *eta)


def _command(shape: tuple, d: dict[str, FloatArray], yaws: dict[str, FloatArray]
             ) -> tuple[FloatArray, NDArray[np.bool_]]:
    order = list(schema.wheel_order(shape[1]))
    eff = d["effort"][:, order]
    eta = np.full_like(eff, np.nan)
    if shape[3] == 2:  # velocity: else the scalar decoder finds no reference
        vel = d["velocity"][:, order]
        finite = _finite(vel)
        eta[finite] = vel[finite]
    return np.column_stack([eff, eta]), _finite(eff)


def decode_command(p: ChannelPayloads) -> tuple[NDArray[np.int64], FloatArray]:
    """wheel_torque_cmd (JointState): columns commanded torque right, left (N m) and the
    wheel-speed reference eta_d right, left (rad/s); see :func:`command_row`."""
    return _decode(p, schema.JOINT_STATE, schema.TORQUE_COMMAND, 4, command_row, _command)
