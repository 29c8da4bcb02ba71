"""ROS1 bags, ROS2 bag folders and bare ``.db3`` / ``.mcap`` files, through rosbags.

Messages are streamed: only the selected connections are read and each sample
is appended to a compact buffer, so memory grows with the demo, not the bag.
"""

from __future__ import annotations

import contextlib
import sqlite3
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag1 import ReaderError as Reader1Error
from rosbags.rosbag2 import ReaderError as Reader2Error
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

from lieskill.errors import IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest.reading import Samples, error_detail, sample_time, single_track, tick
from lieskill.stages.ingest.ros_messages import (
    GRIPPER_TYPES,
    POSE_TYPES,
    TF_TYPES,
    PoseValues,
    fast_pose_decoder,
    pose_of,
    stamp_ns,
    transform_values,
)
from lieskill.stages.ingest.summary import SourceSummary, SummaryTable
from lieskill.stages.ingest.tf_tree import TfTree
from lieskill.stages.ingest.track import PoseBuffer, ProgressFn, RawTrack, Signal, SignalBuffer

__all__ = ["default_typestore", "inspect_rosbag", "read_rosbag"]

_READ_ERRORS = (
    AnyReaderError,
    Reader1Error,
    Reader2Error,
    SerdeError,
    struct.error,
    ValueError,
    KeyError,
    IndexError,
    EOFError,
    OSError,
    AssertionError,
    sqlite3.Error,
)


def default_typestore() -> Typestore:
    """Typestore for bags without embedded message definitions (ROS2 Humble)."""
    return get_typestore(Stores.ROS2_HUMBLE)


def _corrupt(path: Path, exc: BaseException) -> IngestError:
    return IngestError(
        f"{path}: cannot read the bag ({error_detail(exc)}); the file is empty, truncated or corrupted "
        "(re-record it, or for a ROS1 bag try `rosbag reindex`)"
    )


@contextlib.contextmanager
def _open(path: Path) -> Iterator[AnyReader]:
    try:
        reader = AnyReader([path], default_typestore=default_typestore())
        reader.open()
    except _READ_ERRORS as exc:
        raise _corrupt(path, exc) from None
    try:
        yield reader
    finally:
        with contextlib.suppress(Exception):
            reader.close()


#: ``topic → (message type, message count, connections)``.
_Topics = dict[str, tuple[str, int, list[Connection]]]


def _topics(reader: AnyReader) -> _Topics:
    out: _Topics = {}
    for c in reader.connections:
        msgtype, count, conns = out.get(c.topic, (c.msgtype, 0, []))
        out[c.topic] = (msgtype, count + c.msgcount, [*conns, c])
    return out


def _listing(topics: _Topics, types: Any = None) -> str:
    items = [
        f"{t} ({m.rsplit('/', 1)[-1]}, {n})"
        for t, (m, n, _) in sorted(topics.items())
        if types is None or m in types
    ]
    return ", ".join(items) if items else "none"


def _pose_topic(path: Path, topics: _Topics, opts: IngestOptions) -> str:
    candidates = {t for t, (m, _, _) in topics.items() if m in POSE_TYPES}
    if opts.topic is None:
        if len(candidates) == 1:
            return candidates.pop()
        if not candidates:
            tf = [t for t, (m, _, _) in topics.items() if m in TF_TYPES]
            hint = " it has TF: pass --frame PARENT CHILD" if tf else ""
            raise IngestError(
                f"{path}: no pose topic (PoseStamped, PoseWithCovarianceStamped, "
                f"TransformStamped, Odometry);{hint} topics: {_listing(topics)}"
            )
        raise IngestError(
            f"{path}: several pose topics; choose one with --topic: {_listing(topics, POSE_TYPES)}"
        )
    if opts.topic not in topics:
        raise IngestError(
            f"{path}: no topic {opts.topic!r}; pose topics: {_listing(topics, POSE_TYPES)}; "
            f"all topics: {_listing(topics)}"
        )
    msgtype = topics[opts.topic][0]
    if msgtype in TF_TYPES:
        raise IngestError(
            f"{path}: topic {opts.topic!r} is {msgtype}; use --frame PARENT CHILD to pick a frame pair"
        )
    if msgtype not in POSE_TYPES:
        raise IngestError(
            f"{path}: topic {opts.topic!r} is {msgtype}, not a pose type "
            f"({', '.join(POSE_TYPES)}); pose topics: {_listing(topics, POSE_TYPES)}"
        )
    return opts.topic


def _gripper_topic(path: Path, topics: _Topics, opts: IngestOptions) -> str | None:
    topic = opts.gripper_topic
    if topic is None:
        if opts.gripper_joints:
            raise IngestError(f"{path}: --gripper-joint needs --gripper-topic")
        return None
    if topic not in topics:
        raise IngestError(
            f"{path}: no gripper topic {topic!r}; candidates: {_listing(topics, GRIPPER_TYPES)}"
        )
    if topics[topic][0] not in GRIPPER_TYPES:
        raise IngestError(
            f"{path}: gripper topic {topic!r} is {topics[topic][0]}, not one of {', '.join(GRIPPER_TYPES)}"
        )
    return topic


class _Gripper:
    """Accumulates gripper values from JointState or Float64/Float32 messages."""

    def __init__(self, path: Path, topic: str, msgtype: str, joints: tuple[str, ...]) -> None:
        self.path, self.topic, self.msgtype = path, topic, msgtype
        self.joints = joints
        self.joint_state = msgtype == "sensor_msgs/msg/JointState"
        self.names: tuple[str, ...] = joints if self.joint_state else (topic.strip("/") or topic,)
        self.buf = SignalBuffer(len(self.names)) if self.names else None
        self._index: dict[tuple[str, ...], list[int]] = {}
        self.count = 0

    def add(self, msg: Any, log_ns: int, use_log: bool) -> None:
        self.count += 1
        if not self.joint_state:
            if self.buf is not None:
                self.buf.append(log_ns, [float(msg.data)])
            return
        names = tuple(str(n) for n in msg.name)
        if not self.joints:
            if len(names) != 1:
                raise IngestError(
                    f"{self.path}: gripper topic {self.topic!r} has joints {list(names)}; "
                    "choose with --gripper-joint NAME"
                )
            self.joints = self.names = names
            self.buf = SignalBuffer(1)
        idx = self._index.get(names)
        if idx is None:
            missing = [j for j in self.joints if j not in names]
            if missing:
                raise IngestError(
                    f"{self.path}: {self.topic}: message {self.count}: no joint "
                    f"{missing[0]!r}; joints: {', '.join(names)}"
                )
            idx = self._index[names] = [names.index(j) for j in self.joints]
        t = sample_time(stamp_ns(msg), log_ns, use_log)
        pos = msg.position
        if self.buf is not None:
            self.buf.append(t, [float(pos[i]) for i in idx])

    def signal(self) -> Signal:
        """The values read, as a signal named after the topic and its joints."""
        if self.buf is None or len(self.buf) == 0:
            raise IngestError(f"{self.path}: gripper topic {self.topic!r} has no messages")
        return self.buf.signal(self.names, f"{self.topic} {', '.join(self.names)}")


@dataclass
class _Plan:
    """What one read of a bag takes: the connections to stream and what they are for."""

    selector: str  # the pose topic, or PARENT->CHILD
    connections: list[Connection]
    total: int  # messages on them
    gripper_topic: str | None


def _plan(path: Path, topics: _Topics, opts: IngestOptions) -> _Plan:
    grip_topic = _gripper_topic(path, topics, opts)
    if opts.frame is not None:
        tf_topics = [t for t, (m, _, _) in topics.items() if m in TF_TYPES]
        if not tf_topics:
            raise IngestError(
                f"{path}: no TF topic (tf2_msgs/TFMessage) to resolve --frame; topics: {_listing(topics)}"
            )
        selected = tf_topics
        selector = f"{opts.frame[0]}->{opts.frame[1]}"
    else:
        selected = [_pose_topic(path, topics, opts)]
        selector = selected[0]
    if grip_topic is not None and grip_topic not in selected:
        selected.append(grip_topic)
    conns = [c for t in selected for c in topics[t][2]]
    return _Plan(selector, conns, sum(topics[t][1] for t in selected), grip_topic)


def _add_transforms(tree: TfTree, msg: Any, topic: str, log_ns: int, row: int, use_log: bool) -> None:
    """Add the transforms of one TF message to ``tree``."""
    static = topic.endswith("tf_static")
    for tf in msg.transforms:
        tree.add(
            tf.header.frame_id,
            tf.child_frame_id,
            sample_time(stamp_ns(tf), log_ns, use_log),
            transform_values(tf.transform),
            static=static,
            row=row,
        )


class _Sink:
    """Where the messages of one bag read go: the pose buffer, the TF tree, the gripper."""

    def __init__(self, path: Path, opts: IngestOptions, gripper: _Gripper | None, ros1: bool) -> None:
        self.tree = TfTree(str(path), opts.quat_tolerance)
        self.buf = PoseBuffer()
        self.gripper = gripper
        self.use_log = opts.time_source == "log"
        self.ros1 = ros1
        self.zero_stamps = 0  # pose messages without a header stamp

    def add(self, reader: AnyReader, conn: Connection, log_ns: int, raw: bytes, n: int) -> None:
        """Decode message ``n`` (1-based) of ``conn`` and add it where it belongs."""
        topic, msgtype = conn.topic, conn.msgtype
        if self.gripper is not None and topic == self.gripper.topic:
            self.gripper.add(reader.deserialize(raw, msgtype), log_ns, self.use_log)
        elif msgtype in TF_TYPES:
            _add_transforms(self.tree, reader.deserialize(raw, msgtype), topic, log_ns, n, self.use_log)
        else:
            stamp, values = self._pose(reader, msgtype, raw)
            if stamp == 0:
                self.zero_stamps += 1
            self.buf.append(sample_time(stamp, log_ns, self.use_log), values, n)

    def _pose(self, reader: AnyReader, msgtype: str, raw: bytes) -> tuple[int, PoseValues]:
        """Header stamp and pose of a pose message (the fast decoder where it applies)."""
        fast = fast_pose_decoder(msgtype, self.ros1)
        if fast is not None:
            try:
                return fast(raw)
            except (struct.error, ValueError):
                pass
        msg = reader.deserialize(raw, msgtype)
        return stamp_ns(msg), pose_of(msg, msgtype)

    def samples(self, path: Path, opts: IngestOptions) -> tuple[Samples, list[str]]:
        """The pose track (from the buffer or resolved through TF) and its fixes."""
        fixes: list[str] = []
        if opts.frame is not None:
            if self.tree.conflicts:
                fixes.append("ignored TF links with a second parent: " + "; ".join(self.tree.conflicts[:3]))
            t, poses, rows, notes = self.tree.resolve(*opts.frame)
            return (t, poses, rows), fixes + notes
        if self.zero_stamps and not self.use_log:
            fixes.append(f"used the log time for {self.zero_stamps} messages without a header stamp")
        return self.buf.arrays(), fixes


def _stream(path: Path, reader: AnyReader, plan: _Plan, sink: _Sink, progress: ProgressFn | None) -> None:
    """Feed the planned connections' messages to ``sink``."""
    n = 0
    try:
        for conn, log_ns, raw in reader.messages(connections=plan.connections):
            n += 1
            tick(progress, path, n, plan.total)
            sink.add(reader, conn, log_ns, raw, n)
    except IngestError:
        raise
    except _READ_ERRORS as exc:
        raise _corrupt(path, exc) from None
    if progress is not None:
        progress(str(path), n, plan.total)


def read_rosbag(path: Path, opts: IngestOptions, progress: ProgressFn | None = None) -> list[RawTrack]:
    """Read the pose track (topic or TF frame pair) and optional gripper of a bag.

    Args:
        path: ``.bag`` file, ROS2 bag folder, ``.db3`` or ROS2 ``.mcap``.
        opts: ``topic`` or ``frame``, ``gripper_topic``/``gripper_joints``, ``time_source``.
        progress: Optional progress callback.

    Returns:
        One raw track.

    Raises:
        IngestError: Unreadable bag, missing topic/frame (listing what there is).
    """
    with _open(path) as reader:
        topics = _topics(reader)
        if not topics:
            raise IngestError(f"{path}: the bag holds no topics")
        plan = _plan(path, topics, opts)
        grip = plan.gripper_topic
        gripper = None if grip is None else _Gripper(path, grip, topics[grip][0], opts.gripper_joints)
        sink = _Sink(path, opts, gripper, ros1=not reader.is2)
        _stream(path, reader, plan, sink, progress)
    samples, fixes = sink.samples(path, opts)
    if samples[0].size == 0:
        raise IngestError(f"{path}: {plan.selector}: no messages on the selected topic")
    signal = gripper.signal() if gripper is not None else None
    name = path.stem if path.is_file() else path.name
    return single_track(
        path, "rosbag", plan.selector, samples, "message", name=name, fixes=fixes, gripper=signal
    )


def inspect_rosbag(path: Path) -> SourceSummary:
    """Topics with types and counts, the TF tree and JointState joint names of a bag.

    Args:
        path: The bag.

    Returns:
        The summary.

    Raises:
        IngestError: The bag cannot be read.
    """
    summary = SourceSummary(path=path, fmt="rosbag")
    with _open(path) as reader:
        topics = _topics(reader)
        duration = (reader.end_time - reader.start_time) / 1e9 if reader.message_count else 0.0
        summary.facts += [
            ("storage", "ROS2" if reader.is2 else "ROS1"),
            ("messages", str(reader.message_count)),
            ("duration", f"{duration:.3f} s"),
        ]
        table = SummaryTable("topics", ("topic", "type", "messages", "use"))
        for topic, (msgtype, count, _) in sorted(topics.items()):
            use = (
                "--topic" if msgtype in POSE_TYPES
                else "--frame" if msgtype in TF_TYPES
                else "--gripper-topic" if msgtype in GRIPPER_TYPES
                else ""
            )  # fmt: skip
            table.rows.append((topic, msgtype, str(count), use))
        summary.tables.append(table)
        tf_conns = [c for t, (m, _, cs) in topics.items() if m in TF_TYPES for c in cs]
        js_conns = {t: cs for t, (m, _, cs) in topics.items() if m == "sensor_msgs/msg/JointState"}
        tree = TfTree(str(path))
        joints = SummaryTable("joint states", ("topic", "joints"))
        try:
            # an empty connection list would mean "all messages"
            tf_stream = reader.messages(connections=tf_conns) if tf_conns else iter(())
            for n, (conn, log_ns, raw) in enumerate(tf_stream):
                tfs = reader.deserialize(raw, conn.msgtype)
                _add_transforms(tree, tfs, conn.topic, log_ns, n, use_log=True)
            for topic, cs in sorted(js_conns.items()):
                for _conn, _t, raw in reader.messages(connections=cs):
                    msg: Any = reader.deserialize(raw, cs[0].msgtype)
                    joints.rows.append((topic, ", ".join(str(x) for x in msg.name)))
                    break
        except _READ_ERRORS as exc:
            raise _corrupt(path, exc) from None
        summary.tree = tree.tree_lines()
        if joints.rows:
            summary.tables.append(joints)
    return summary
