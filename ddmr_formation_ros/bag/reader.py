"""Read rosbag2 MCAP bags (a bag directory or a single ``.mcap`` file) with the mcap library.

:func:`open_bag` validates the path and says in one line (:class:`BagError`) why it is not a
readable bag; :func:`iter_messages` yields decoded messages; :func:`read_run` gathers
what the metrics and plots need as numpy arrays. Works on any bag of the contract, whether
the graph (bag_recorder_node) or ``simulate`` wrote it.
"""

from __future__ import annotations

import bisect
import heapq
import math
import os
import re
import struct
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ddmr_formation_ros import messages
from ddmr_formation_ros.bag.errors import BagError
from ddmr_formation_ros.bag.metadata import METADATA_FILE, topic_entries
from ddmr_formation_ros.bag.source import (
    REINDEX_HINT,
    ChannelInfo,
    FileScan,
    bag_files,
    decoder_for,
    file_messages,
    first_line,
    is_service_event,
    scan_file,
)
from ddmr_formation_ros.core.types import SlotReference

if TYPE_CHECKING:  # rosbags is imported where it is used: read_run and info do without it
    from rosbags.typesys.store import Typestore

__all__ = [
    "Bag", "ParameterChange", "RobotRun", "RunData", "iter_messages", "open_bag",
    "parameter_changes", "read_metadata", "read_run",
]

_REINDEX_HINT = REINDEX_HINT


# ---------------------------------------------------------------------------------- opening


def read_metadata(path: Path) -> dict[str, Any]:
    """Check metadata.yaml of bag directory ``path`` and return its ``rosbag2_bagfile_information``.

    Raises:
        BagError: missing or unreadable metadata, unsupported version, storage other than
            MCAP, or a missing or empty data file.
    """
    _, info = bag_files(path)
    if info is None:
        raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml)")
    return info


def _tolerant_deserializer(store: Typestore) -> Any:
    """Return deserialize(raw, msgtype) that, unlike rosbags, accepts trailing bytes.

    Messages serialized with ``rclpy.serialization.serialize_message`` instead of
    :func:`ddmr_formation_ros.conversions.serialize` may carry a few trailing bytes (rmw's
    size estimate); rosbags rejects more than 3. Every other check stays.
    """
    from rosbags.serde import SerdeError

    strict = store.deserialize_cdr

    def deserialize(raw: bytes | memoryview, msgtype: str) -> Any:
        try:
            return strict(raw, msgtype)
        except SerdeError as err:
            if "size mismatch" not in str(err):
                raise
            msgdef = store.get_msgdef(msgtype)
            func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
            return func(raw[4:], 0, msgdef.cls, store)[0]

    return deserialize


def _claimed_counts(info: dict[str, Any] | None) -> dict[str, int]:
    """Topic -> message count as metadata.yaml lists them ({} without metadata)."""
    out: dict[str, int] = {}
    for entry in topic_entries(info):
        if entry.message_count is not None:
            out[entry.name] = out.get(entry.name, 0) + entry.message_count
    return out


class Bag:
    """An open bag: a rosbag2 directory or a single MCAP file. Use :func:`open_bag`.

    Read with the mcap library, as rosbag2 reads it: metadata versions 1 to 9, or none (the
    directory's files are scanned), files with or without summary, statistics, indexes.

    Attributes:
        path: the bag directory or ``.mcap`` file.
        files: what each data file holds (:class:`~.source.FileScan`).
        metadata: metadata.yaml's bag information, or None.
        topics: topic -> message type of the topics (service events apart), sorted by topic.
        services: service event topic -> event type, sorted by topic.
        message_counts: topic (services too) -> number of messages in the files.
        claimed_counts: topic -> number of messages metadata.yaml says it holds ({} without).
        message_count: number of messages in the bag.
        start_ns, end_ns: log times (int ns) of the first and last message; None when empty.
    """

    def __init__(self, path: Path) -> None:
        """Open ``path``; see :func:`open_bag`."""
        self.path = path
        paths, self.metadata = bag_files(path)
        self.files: list[FileScan] = [scan_file(p) for p in paths]
        self.claimed_counts: dict[str, int] = _claimed_counts(self.metadata)
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        for scan in self.files:
            for channel in scan.channels.values():
                types.setdefault(channel.topic, channel.msgtype)
                counts[channel.topic] = counts.get(channel.topic, 0) + channel.count
        everything = dict(sorted(types.items()))
        self.topics: dict[str, str] = {
            t: m for t, m in everything.items() if not is_service_event(t, m)}
        self.services: dict[str, str] = {
            t: m for t, m in everything.items() if is_service_event(t, m)}
        self.message_counts: dict[str, int] = {t: counts[t] for t in everything}
        self.message_count: int = sum(counts.values())
        starts = [s.start_ns for s in self.files if s.start_ns is not None]
        ends = [s.end_ns for s in self.files if s.end_ns is not None]
        self.start_ns: int | None = min(starts) if starts else None
        self.end_ns: int | None = max(ends) if ends else None

    def shortfall(self, found: dict[str, int]) -> list[str]:
        """Topics of which fewer messages than the bag says were ``found``, as
        ``topic (n of m)``; the bag says what metadata.yaml lists, or else its files."""
        out = []
        for topic, n in found.items():
            expected = max(self.claimed_counts.get(topic, 0), self.message_counts.get(topic, 0))
            if n < expected:
                out.append(f"{topic} ({n} of {expected})")
        return out

    def raw_messages(
        self, topics: Iterable[str] | None = None
    ) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield (topic, msgtype, log_time_ns, serialized CDR bytes) in log-time order.

        Args:
            topics: only these topics (None: all, service events too). Unknown topics are
                ignored.

        Raises:
            BagError: a record cannot be read.
        """
        yield from (
            (channel.topic, channel.msgtype, log_time, data)
            for channel, log_time, data in self._channel_messages(topics)
        )

    def _channel_messages(self, topics: Iterable[str] | None
                          ) -> Iterator[tuple[ChannelInfo, int, bytes]]:
        """(channel, log time, data) of every wanted message of every file, in log-time order."""
        wanted = None if topics is None else set(topics)
        sources = []
        for scan in self.files:
            ids = {cid for cid, c in scan.channels.items() if wanted is None or c.topic in wanted}
            sources.append(
                ((log_time, scan.channels[cid], data)
                 for cid, log_time, data in file_messages(scan, ids))
            )
        for log_time, channel, data in heapq.merge(*sources, key=lambda m: m[0]):
            yield channel, log_time, data

    def messages(self, topics: Iterable[str] | None = None,
                 skipped: Callable[[str, str], None] | None = None
                 ) -> Iterator[tuple[str, str, int, Any]]:
        """Yield (topic, msgtype, log_time_ns, decoded message) in log-time order.

        Messages are decoded with the schema their file carries; their fields are named as in
        the ROS messages.

        Args:
            topics: only these topics (None: all). Unknown topics are ignored.
            skipped: called once with (topic, reason) for a topic that cannot be decoded, whose
                messages are then left out; None: such a topic raises BagError.

        Raises:
            BagError: a record cannot be read, or (without ``skipped``) decoded.
        """
        decoders: dict[tuple[Path, int], Callable[[bytes], Any] | None] = {}
        owner = {id(c): s.path for s in self.files for c in s.channels.values()}
        for channel, log_time, data in self._channel_messages(topics):
            key = (owner[id(channel)], channel.id)
            if key not in decoders:
                try:
                    decoders[key] = decoder_for(channel)
                except ValueError as err:
                    if skipped is None:
                        raise BagError(f"{self.path}: cannot decode {channel.topic} "
                                       f"({channel.msgtype}): {err}") from None
                    skipped(channel.topic, str(err))
                    decoders[key] = None
            decode = decoders[key]
            if decode is None:
                continue
            try:
                msg = decode(data)
            except Exception as err:  # the decoders raise many types for bad bytes
                raise BagError(
                    f"{self.path}: cannot decode a {channel.msgtype} on {channel.topic} "
                    f"({first_line(err)})"
                ) from None
            yield channel.topic, channel.msgtype, log_time, msg

    def close(self) -> None:
        """Nothing to release (files are opened per read); kept for the context manager."""

    def __enter__(self) -> Bag:
        """Return the open bag."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        """Close the bag."""
        self.close()


def open_bag(path: str | os.PathLike[str]) -> Bag:
    """Open a rosbag2 MCAP bag directory or a single ``.mcap`` file for reading.

    Raises:
        BagError: one line saying why ``path`` is not a readable bag: missing, not a bag
            directory, unsupported metadata, not MCAP, another profile, empty or truncated.
    """
    return Bag(Path(path))


def check_path(bag_path: Path) -> None:
    """The checks of :func:`open_bag` that need no MCAP reading.

    Raises:
        BagError: see :func:`~.source.bag_files`.
    """
    bag_files(bag_path)


def data_files(bag_path: Path) -> list[Path]:
    """The MCAP files of a bag: a directory's files in metadata.yaml's order, or the file.

    Raises:
        BagError: see :func:`~.source.bag_files`.
    """
    return bag_files(bag_path)[0]


def iter_messages(
    path: str | os.PathLike[str], topics: Iterable[str] | None = None
) -> Iterator[tuple[str, str, int, Any]]:
    """Yield (topic, msgtype, log_time_ns, message) of the bag at ``path`` in log-time order.

    Messages are decoded with the bag's schemas; their fields are named as in the ROS
    messages, so :mod:`ddmr_formation_ros.conversions` readers accept them.

    Raises:
        BagError: see :func:`open_bag`.
    """
    with open_bag(path) as bag:
        yield from bag.messages(topics)


# ----------------------------------------------------------------------------------- runs


FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RobotRun:
    """One robot's recorded motion, aligned on the stamps of both ground_truth and reference.

    The one object a recorded robot is: the metrics, the figures, the report and the Python
    API (:class:`ddmr_formation_ros.api.Robot`) all read it. All arrays have one row per stamp;
    frame world, SI units.

    Attributes:
        name: robot name (namespace without the leading slash), e.g. ``robot1``.
        stamp_ns: header stamps (int ns).
        t: the same stamps in s.
        elapsed: time since the run's first sample, the same origin for every robot (s).
        x, y, yaw: actual pose of the axle midpoint from ground truth (m, m, rad).
        xd, yd, thetad: the slot's desired pose from reference (m, m, rad).
        torque: commanded torques [right, left] (N m) from wheel_torque_cmd, shape (N, 2),
            NaN where no command carries the stamp; None when the bag has no such topic.
        wheel_speed: measured wheel speeds [right, left] (rad/s) from joint_states, shape
            (N, 2), NaN where missing; None when the bag has no such topic.
        yaw_rate: true yaw rate omega, ground_truth twist angular.z (rad/s), shape (N,).
        yaw_rate_d: the slot's yaw rate omega_d, reference velocities angular.z (rad/s), at
            the row's stamp (constant over the first-order move of a real-time pairing),
            shape (N,).
        speed_ref: the controller's wheel-speed reference eta_d [right, left] (rad/s) from
            wheel_torque_cmd velocity, shape (N, 2), NaN where no command carries the stamp,
            its velocity is empty (older controllers) or its torques do not decode; None when
            the bag has no wheel_torque_cmd.
        speed: true forward speed v, ground_truth twist linear.x (m/s), shape (N,).
        slot_velocity: the slot's velocity [vx, vy] in the world frame, reference velocities
            linear (m/s), shape (N, 2).
    """

    name: str
    stamp_ns: NDArray[np.int64]
    t: FloatArray
    elapsed: FloatArray
    x: FloatArray
    y: FloatArray
    yaw: FloatArray
    xd: FloatArray
    yd: FloatArray
    thetad: FloatArray
    torque: FloatArray | None
    wheel_speed: FloatArray | None
    yaw_rate: FloatArray
    yaw_rate_d: FloatArray
    speed_ref: FloatArray | None
    speed: FloatArray
    slot_velocity: FloatArray

    # The Python API's spelling of the slot's pose (docs/api.md).
    x_d = property(lambda self: self.xd, doc="The slot's x_d (m), as :attr:`xd`.")
    y_d = property(lambda self: self.yd, doc="The slot's y_d (m), as :attr:`yd`.")
    theta_d = property(lambda self: self.thetad, doc="The slot's theta_d (rad), as :attr:`thetad`.")

    @property
    def e_x(self) -> FloatArray:
        """Tracking error e_x = x_d - x (m)."""
        return self.xd - self.x

    @property
    def e_y(self) -> FloatArray:
        """Tracking error e_y = y_d - y (m)."""
        return self.yd - self.y

    @property
    def e_heading(self) -> FloatArray:
        """Heading error wrap(theta_d - theta) (rad)."""
        from ddmr_formation_ros.core.metrics import wrap_angle

        return wrap_angle(self.thetad - self.yaw)

    @property
    def twist(self) -> FloatArray:
        """Ground-truth body twist [v (m/s), omega (rad/s)], shape (N, 2)."""
        return np.column_stack([self.speed, self.yaw_rate])

    @property
    def slot_speed(self) -> FloatArray:
        """The slot's speed along its heading v = (vx, vy) . (cos theta_d, sin theta_d) (m/s)
        and its heading rate omega_d (rad/s), shape (N, 2)."""
        vx, vy = self.slot_velocity[:, 0], self.slot_velocity[:, 1]
        return np.column_stack([vx * np.cos(self.thetad) + vy * np.sin(self.thetad),
                                self.yaw_rate_d])

    @property
    def has_speed_ref(self) -> bool:
        """Whether the commands carry the controller's eta_d (at some sample)."""
        return self.speed_ref is not None and bool(np.isfinite(self.speed_ref).any())


@dataclass(frozen=True)
class RunData:
    """A recorded run: every robot found in a bag, in natural name order (robot2 before
    robot10), and what the bag's metadata says about the run.

    Attributes:
        path: the bag (directory or ``.mcap`` file).
        robots: name -> :class:`RobotRun`.
        custom_data: metadata.yaml ``custom_data`` ({} without;
            :mod:`ddmr_formation_ros.provenance` lists the package's keys).
        metadata: metadata.yaml's ``rosbag2_bagfile_information``, or None without.
    """

    path: Path
    robots: dict[str, RobotRun]
    custom_data: dict[str, str] = field(default_factory=dict)
    metadata: dict[str, Any] | None = None

    @property
    def names(self) -> list[str]:
        """Robot names, in natural order."""
        return list(self.robots)

    @cached_property
    def parameters(self) -> dict[str, Any]:
        """The run's resolved parameters (flat names) stored in custom_data; {} without."""
        from ddmr_formation_ros.provenance import stored_parameters

        return stored_parameters(self.custom_data)

    @property
    def scenario(self) -> str:
        """The scenario's name: custom_data's (``scenario.name``), else the bag's directory
        name (a lone ``.mcap`` file without metadata: its stem)."""
        for key in ("scenario.name", "scenario", "scenario_name"):
            if self.custom_data.get(key, "").strip():
                return self.custom_data[key].strip()
        path = self.path
        if path.is_dir():
            return path.resolve().name
        if (path.parent / METADATA_FILE).is_file():
            return path.parent.resolve().name
        return path.stem

    @property
    def leader(self) -> str | None:
        """The leader: the first of the stored ``formation.robots`` that is in the bag, else
        the first robot (None without robots)."""
        stored = self.parameters.get("formation.robots")
        if isinstance(stored, list) and stored and stored[0] in self.robots:
            return str(stored[0])
        return next(iter(self.robots), None)

    @property
    def duration(self) -> float:
        """Time from the run's first to its last sample of any robot (s); 0 without samples."""
        ends = [float(r.elapsed[-1]) for r in self.robots.values() if r.elapsed.size]
        return max(ends, default=0.0)


_GROUND_TRUTH = re.compile(r"^/(?P<robot>.+)/ground_truth$")


def natural_key(name: str) -> list[str | int]:
    """Sort key putting robot2 before robot10 (digit runs compare as numbers)."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


_NAN4 = (math.nan,) * 4
_NAN5 = (math.nan,) * 5
_NAN6 = (math.nan,) * 6
_NAN2 = (math.nan, math.nan)


_RUN_TOPIC = re.compile(r"^/(?P<robot>.+)/(?P<kind>ground_truth|reference|wheel_torque_cmd|"
                        r"joint_states)$")


def read_run(path: str | os.PathLike[str]) -> RunData:
    """Read every robot's actual and desired motion (and torques, wheel speeds, the
    controller's wheel-speed reference) from a bag.

    A robot is any namespace with both ``/<robot>/ground_truth`` and ``/<robot>/reference``.
    Messages are decoded straight from their CDR bytes (:mod:`ddmr_formation_ros.messages`); a
    message that does not decode gives NaNs in its row. Rows are the ground-truth stamps:

    * lockstep bags stamp both topics t_k, so the rows are the stamps present on both;
    * in a real-time bag the stamps differ; each ground truth is then paired with the latest
      reference before it, moved forward to the ground truth's stamp with the reference's own
      velocity (first order), so the error is not inflated by the time between the two.
      Ground truths before the first reference or more than one reference interval after
      the last are left out: the run is the planner's (in real time the plants tick before
      it starts and until they are stopped after it ended).

    Reads only these topics, through the MCAP indexes, decoding whole topics at once
    (:mod:`ddmr_formation_ros.messages.columns`); a file without usable indexes is read record
    by record instead, with the same results.

    Raises:
        BagError: see :func:`open_bag`; also when the data files hold fewer messages of these
            topics than metadata.yaml lists (the metrics would be silently partial).
    """
    bag_path = Path(path)
    files, info = bag_files(bag_path)
    _check_run_counts(bag_path, files, info)
    run = _read_run_indexed(bag_path, files, info)
    return run if run is not None else _read_run_records(bag_path, info)


def _custom_data(info: dict[str, Any] | None) -> dict[str, str]:
    """The bag's custom_data from its metadata (the one place read_run reads metadata)."""
    from ddmr_formation_ros.provenance import custom_data_of

    return custom_data_of(info)


_Rows = tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray | None, FloatArray | None]
"""One robot's aligned rows: stamps (int ns), actual (N, 5: x, y, yaw, omega, v), desired
(N, 6: x, y, theta, vx, vy, omega, moved to the stamps), command (N, 4: tau_r, tau_l,
eta_d_r, eta_d_l) or None, wheel speeds (N, 2) or None."""


def _run_data(path: Path, rows: dict[str, _Rows], info: dict[str, Any] | None) -> RunData:
    """The :class:`RunData` of the robots' aligned rows; times count from the first sample."""
    starts = [int(r[0][0]) for r in rows.values() if r[0].size]
    t0 = min(starts, default=0)
    robots = {}
    for name, (stamps, act, des, cmd, speed) in rows.items():
        stamps = stamps.astype(np.int64)
        robots[name] = RobotRun(
            name=name,
            stamp_ns=stamps,
            t=stamps.astype(np.float64) * 1e-9,
            elapsed=(stamps - t0).astype(np.float64) * 1e-9,
            x=act[:, 0].copy(),
            y=act[:, 1].copy(),
            yaw=act[:, 2].copy(),
            xd=des[:, 0].copy(),
            yd=des[:, 1].copy(),
            thetad=des[:, 2].copy(),
            torque=None if cmd is None else cmd[:, :2].copy(),
            wheel_speed=speed,
            yaw_rate=act[:, 3].copy(),
            yaw_rate_d=des[:, 5].copy(),
            speed_ref=None if cmd is None else cmd[:, 2:].copy(),
            speed=act[:, 4].copy(),
            slot_velocity=des[:, 3:5].copy(),
        )
    return RunData(path=path, robots=robots, custom_data=_custom_data(info), metadata=info)


def _check_run_counts(path: Path, files: list[Path], info: dict[str, Any] | None) -> None:
    """Check the files as :func:`open_bag` does (MCAP, profile, complete), and refuse a bag
    whose files hold fewer messages of a run topic than metadata.yaml lists.

    Raises:
        BagError: see :func:`~.source.scan_file`; or naming the topics, with what
            metadata.yaml lists and what the files hold.
    """
    found: dict[str, int] = {}
    for file in files:
        for channel in scan_file(file).channels.values():
            found[channel.topic] = found.get(channel.topic, 0) + channel.count
    short = [f"{topic} ({found.get(topic, 0)} of {n})"
             for topic, n in _claimed_counts(info).items()
             if _RUN_TOPIC.match(topic) and found.get(topic, 0) < n]
    if short:
        raise BagError(f"{path}: the data files hold fewer messages than metadata.yaml lists: "
                       f"{', '.join(short)}")


def _read_run_indexed(path: Path, files: list[Path], info: dict[str, Any] | None = None
                      ) -> RunData | None:
    """:func:`read_run` through the MCAP indexes (``info``: the bag's metadata); None when a
    file's indexes are unusable."""
    from ddmr_formation_ros.bag.mcap_index import IndexUnusable, read_channels
    from ddmr_formation_ros.messages import columns

    decoders = {"ground_truth": columns.decode_actual, "reference": columns.decode_desired,
                "wheel_torque_cmd": columns.decode_command,
                "joint_states": columns.decode_speed}
    parts: dict[str, list[tuple[NDArray[np.int64], NDArray[np.int64], FloatArray]]] = {}
    try:
        for file in files:
            for topic, payloads in read_channels(file, lambda t: bool(_RUN_TOPIC.match(t))).items():
                match = _RUN_TOPIC.match(topic)
                assert match is not None
                stamps, values = decoders[match.group("kind")](payloads)
                log_time = payloads.log_time[payloads.size >= 12]
                parts.setdefault(topic, []).append((log_time, stamps, values))
    except (IndexUnusable, OSError, ValueError, IndexError):
        return None
    merged: dict[str, tuple[NDArray[np.int64], FloatArray]] = {}
    for topic, segs in parts.items():
        log_time = np.concatenate([s[0] for s in segs])
        stamps = np.concatenate([s[1] for s in segs])
        values = np.concatenate([s[2] for s in segs])
        order = np.argsort(log_time, kind="stable")
        merged[topic] = _last_per_stamp(stamps[order], values[order])
    robots = sorted(
        (
            m.group("robot")
            for topic in merged
            if (m := _GROUND_TRUTH.match(topic)) and f"/{m.group('robot')}/reference" in merged
        ),
        key=natural_key,
    )
    runs: dict[str, _Rows] = {}
    for robot in robots:
        act_stamps, act = merged[f"/{robot}/ground_truth"]
        ref_stamps, ref = merged[f"/{robot}/reference"]
        common = np.intersect1d(act_stamps, ref_stamps, assume_unique=True)
        if common.size and common.size >= act_stamps.size // 2:
            stamps = common
            ref_rows = np.searchsorted(ref_stamps, stamps)
            dt = np.zeros(stamps.size)
        else:
            i = np.searchsorted(ref_stamps, act_stamps, side="right") - 1
            keep = (i >= 0) & (act_stamps <= ref_stamps[-1] + _ref_interval(ref_stamps))
            stamps, ref_rows = act_stamps[keep], i[keep]
            dt = (stamps - ref_stamps[ref_rows]).astype(np.float64) * 1e-9
        r = ref[ref_rows]
        des = np.column_stack([r[:, 0] + r[:, 3] * dt, r[:, 1] + r[:, 4] * dt,
                               r[:, 2] + r[:, 5] * dt, r[:, 3], r[:, 4], r[:, 5]])
        a = act[np.searchsorted(act_stamps, stamps)]
        runs[robot] = (stamps, a, des, _at_stamps(merged.get(f"/{robot}/wheel_torque_cmd"), stamps),
                       _at_stamps(merged.get(f"/{robot}/joint_states"), stamps))
    return _run_data(path, runs, info)


def _last_per_stamp(stamps: NDArray[np.int64], values: FloatArray
                    ) -> tuple[NDArray[np.int64], FloatArray]:
    """Sorted unique stamps and, for each, the values of the last message with that stamp."""
    unique, first_from_end = np.unique(stamps[::-1], return_index=True)
    return unique, values[::-1][first_from_end]


def _at_stamps(series: tuple[NDArray[np.int64], FloatArray] | None, stamps: NDArray[np.int64]
               ) -> FloatArray | None:
    """A (stamps, values) series at ``stamps``, NaN where it has no such stamp; None if absent."""
    if series is None:
        return None
    have, values = series
    out = np.full((stamps.size, values.shape[1]), np.nan)
    if have.size:
        at = np.minimum(np.searchsorted(have, stamps), have.size - 1)
        hit = have[at] == stamps
        out[hit] = values[at[hit]]
    return out


def _read_run_records(path: Path, info: dict[str, Any] | None = None) -> RunData:
    """:func:`read_run` reading every record of the wanted topics (any readable bag;
    ``info``: its metadata)."""
    from ddmr_formation_ros.messages import columns

    with open_bag(path) as bag:
        robots = sorted(
            (
                m.group("robot")
                for topic in bag.topics
                if (m := _GROUND_TRUTH.match(topic))
                and f"/{m.group('robot')}/reference" in bag.topics
            ),
            key=natural_key,
        )
        actual: dict[str, dict[int, tuple[float, ...]]] = {r: {} for r in robots}
        desired: dict[str, dict[int, SlotReference | None]] = {r: {} for r in robots}
        command: dict[str, dict[int, tuple[float, ...]]] = {}
        speed: dict[str, dict[int, tuple[float, float]]] = {}
        handlers: dict[str, tuple[str, str]] = {}
        for robot in robots:
            handlers[f"/{robot}/ground_truth"] = (robot, "actual")
            handlers[f"/{robot}/reference"] = (robot, "desired")
            if f"/{robot}/wheel_torque_cmd" in bag.topics:
                handlers[f"/{robot}/wheel_torque_cmd"] = (robot, "command")
                command[robot] = {}
            if f"/{robot}/joint_states" in bag.topics:
                handlers[f"/{robot}/joint_states"] = (robot, "speed")
                speed[robot] = {}
        for topic, _, _, raw in bag.raw_messages(handlers):
            robot, kind = handlers[topic]
            try:
                stamp = messages.read_stamp(raw)
            except struct.error:  # too short to hold a stamp: not a sample
                continue
            try:
                if kind == "actual":
                    actual[robot][stamp] = columns.actual_row(raw)
                elif kind == "desired":
                    desired[robot][stamp] = messages.decode_reference(raw)[1]
                elif kind == "command":
                    command[robot][stamp] = columns.command_row(raw)
                else:
                    w = messages.decode_joint_state(raw)[1]
                    speed[robot][stamp] = (w.speed_r, w.speed_l)
            except ValueError:  # messages.WireError, or a name that is not UTF-8
                table = {"actual": actual, "desired": desired, "command": command, "speed": speed}
                table[kind][robot][stamp] = (
                    None if kind == "desired" else _NAN2 if kind == "speed" else
                    _NAN5 if kind == "actual" else _NAN4
                )

    runs: dict[str, _Rows] = {}
    for robot in robots:
        common = actual[robot].keys() & desired[robot].keys()
        if common and len(common) >= len(actual[robot]) // 2:
            stamps = sorted(common)
            des = [_slot_pose(desired[robot][s], s, s) for s in stamps]
        else:
            stamps, des = _as_of(actual[robot], desired[robot])
        runs[robot] = (
            np.array(stamps, dtype=np.int64),
            np.array([actual[robot][s] for s in stamps], dtype=float).reshape(-1, 5),
            np.array(des, dtype=float).reshape(-1, 6),
            _aligned(command.get(robot), stamps, 4),
            _aligned(speed.get(robot), stamps),
        )
    return _run_data(Path(path), runs, info)


def _slot_pose(ref: SlotReference | None, ref_stamp: int, at: int) -> tuple[float, ...]:
    """The slot's (x, y, theta, vx, vy, omega) at stamp ``at``, moved forward from
    ``ref_stamp`` to first order."""
    if ref is None:
        return _NAN6
    dt = (at - ref_stamp) * 1e-9
    return (ref.x + ref.vx * dt, ref.y + ref.vy * dt, ref.theta + ref.omega * dt,
            ref.vx, ref.vy, ref.omega)


def _ref_interval(ref_stamps: NDArray[np.int64]) -> int:
    """The median interval between references (ns; 0 for fewer than two)."""
    return int(np.median(np.diff(ref_stamps))) if len(ref_stamps) > 1 else 0


def _as_of(
    actual: dict[int, tuple[float, ...]], desired: dict[int, SlotReference | None]
) -> tuple[list[int], list[tuple[float, ...]]]:
    """Pair each ground-truth stamp with the latest reference at or before it."""
    ref_stamps = sorted(desired)
    stamps, des = [], []
    end = ref_stamps[-1] + _ref_interval(np.array(ref_stamps)) if ref_stamps else 0
    for s in sorted(actual):
        i = bisect.bisect_right(ref_stamps, s) - 1
        if i < 0 or s > end:
            continue
        stamps.append(s)
        des.append(_slot_pose(desired[ref_stamps[i]], ref_stamps[i], s))
    return stamps, des


def _aligned(values: dict[int, tuple[float, ...]] | None, stamps: list[int], width: int = 2
             ) -> FloatArray | None:
    """Return ``values`` at ``stamps`` as an (N, width) array, NaN where missing; None if
    absent."""
    if values is None:
        return None
    nan = (math.nan,) * width
    return np.array([values.get(s, nan) for s in stamps], dtype=float).reshape(-1, width)


# ------------------------------------------------------------------------ parameter changes
PARAMETER_EVENTS = "/parameter_events"
"""The topic of rcl_interfaces/msg/ParameterEvent, on which every node says what changed."""

_VALUE_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
                 5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
                 8: "double_array_value", 9: "string_array_value"}
"""rcl_interfaces/msg/ParameterType constants -> the ParameterValue field holding the value."""


@dataclass(frozen=True)
class ParameterChange:
    """One parameter changed (or deleted) while the graph ran, from /parameter_events.

    Attributes:
        log_time: the message's log time (ns): lockstep, the step it was recorded at (sim
            time); real time, when the recorder received it (system time).
        stamp: the node's time of the change (ns, the event's stamp; system time).
        node: the node's full name, e.g. ``/robot1/ctc_controller_node``.
        name: the parameter, e.g. ``controller.realtime.kd``.
        value: its new value (a list for an array; None when it was deleted).
    """

    log_time: int
    stamp: int
    node: str
    name: str
    value: Any


def parameter_changes(path: str | os.PathLike[str]) -> list[ParameterChange]:
    """Every parameter change recorded in a bag, in log-time order ([] without the topic).

    The recorder keeps only the events that change or delete a parameter (not those of the
    nodes declaring theirs at start), so this is the list of live changes of the run.

    Raises:
        BagError: see :func:`open_bag`.
    """
    out: list[ParameterChange] = []
    with open_bag(path) as bag:
        for _, _, log_time, event in bag.messages([PARAMETER_EVENTS]):
            stamp = event.stamp.sec * 1_000_000_000 + event.stamp.nanosec
            for param in event.changed_parameters:
                field = _VALUE_FIELDS.get(param.value.type)
                value = None if field is None else getattr(param.value, field)
                if hasattr(value, "tolist"):
                    value = value.tolist()
                out.append(ParameterChange(log_time, stamp, event.node, param.name, value))
            out.extend(ParameterChange(log_time, stamp, event.node, param.name, None)
                       for param in event.deleted_parameters)
    return out
