"""MCAP files with foxglove JSON schemas (``foxglove.PoseInFrame``, ``foxglove.FrameTransform``).

rosbags only reads MCAP files of the ``ros2`` profile, so these go through the
``mcap`` package. A ``FrameTransform`` edge published once is treated as static.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import McapReader, make_reader

from lieskill.errors import IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest.reading import error_detail, sample_time, single_track, tick
from lieskill.stages.ingest.summary import SourceSummary, SummaryTable
from lieskill.stages.ingest.tf_tree import TfTree
from lieskill.stages.ingest.track import PoseBuffer, ProgressFn, RawTrack

__all__ = ["inspect_mcap_json", "mcap_profile", "read_mcap_json"]

POSE_SCHEMAS = ("foxglove.PoseInFrame",)
TF_SCHEMAS = ("foxglove.FrameTransform", "foxglove.FrameTransforms")
_MAGIC = b"\x89MCAP0\r\n"
_ERRORS = (McapError, OSError, ValueError, KeyError, TypeError, EOFError, AttributeError)


def mcap_profile(path: Path) -> str | None:
    """The profile of an MCAP file's header record, or ``None`` if it is not MCAP."""
    try:
        with path.open("rb") as fh:
            head = fh.read(64 + len(_MAGIC))
    except OSError:
        return None
    if not head.startswith(_MAGIC) or len(head) < len(_MAGIC) + 13 or head[8] != 0x01:
        return None
    n = int.from_bytes(head[17:21], "little")
    return head[21 : 21 + n].decode("utf-8", errors="replace")


def _corrupt(path: Path, exc: BaseException) -> IngestError:
    return IngestError(
        f"{path}: cannot read the MCAP file ({error_detail(exc)}); it is truncated or corrupted"
    )


def _channels(reader: McapReader, path: Path) -> dict[str, tuple[str, str, int]]:
    """``topic → (schema name, message encoding, message count)``."""
    summary = reader.get_summary()
    if summary is None:
        raise IngestError(f"{path}: the MCAP file has no summary section; it is truncated")
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out: dict[str, tuple[str, str, int]] = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        name = schema.name if schema is not None else ""
        _, _, prev = out.get(ch.topic, (name, ch.message_encoding, 0))
        out[ch.topic] = (name, ch.message_encoding, prev + counts.get(cid, 0))
    if not out:
        raise IngestError(f"{path}: the MCAP file lists no channels; it is empty or corrupted")
    return out


def _listing(channels: dict[str, tuple[str, str, int]], schemas: tuple[str, ...] | None) -> str:
    items = [
        f"{t} ({s or '?'}, {n})"
        for t, (s, _, n) in sorted(channels.items())
        if schemas is None or s in schemas
    ]
    return ", ".join(items) if items else "none"


def _time(msg: dict[str, Any], log_ns: int, use_log: bool) -> int:
    """The sample time of a message: its ``timestamp`` (unless zero or ``use_log``), else ``log_ns``."""
    if use_log:
        return log_ns
    ts = msg.get("timestamp")
    stamp = int(ts.get("sec", 0)) * 1_000_000_000 + int(ts.get("nsec", 0)) if isinstance(ts, dict) else 0
    return sample_time(stamp, log_ns, use_log)


def _xyz(d: dict[str, Any]) -> tuple[float, float, float]:
    return float(d.get("x", 0.0)), float(d.get("y", 0.0)), float(d.get("z", 0.0))


def _quat(d: dict[str, Any]) -> tuple[float, float, float, float]:
    return (
        float(d.get("x", 0.0)),
        float(d.get("y", 0.0)),
        float(d.get("z", 0.0)),
        float(d.get("w", 1.0)),
    )


def _transforms(msg: dict[str, Any], schema: str) -> Iterator[dict[str, Any]]:
    if schema == "foxglove.FrameTransforms":
        yield from msg.get("transforms", [])
    else:
        yield msg


def _add_transforms(
    tree: TfTree, msg: dict[str, Any], schema: str, log_ns: int, row: int, use_log: bool
) -> None:
    """Add the transforms of one FrameTransform(s) message to ``tree``."""
    for tf in _transforms(msg, schema):
        t = _time(tf, log_ns, use_log)
        values = _xyz(tf.get("translation", {})) + _quat(tf.get("rotation", {}))
        tree.add(
            str(tf.get("parent_frame_id", "")),
            str(tf.get("child_frame_id", "")),
            t,
            values,
            static=False,
            row=row,
        )


def _json(path: Path, topic: str, n: int, data: bytes) -> Any:
    try:
        return json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise IngestError(f"{path}: {topic}: message {n}: not valid JSON ({exc})") from None


def _select(path: Path, channels: dict[str, tuple[str, str, int]], opts: IngestOptions) -> list[str]:
    non_json = sorted(t for t, (_, enc, _) in channels.items() if enc != "json")
    if non_json and len(non_json) == len(channels):
        raise IngestError(
            f"{path}: MCAP channels are not JSON-encoded ({channels[non_json[0]][1]}); "
            "only foxglove JSON schemas or ROS2 MCAP bags are supported"
        )
    if opts.frame is not None:
        topics = [t for t, (s, _, _) in channels.items() if s in TF_SCHEMAS]
        if not topics:
            raise IngestError(
                f"{path}: no foxglove.FrameTransform channel to resolve --frame; "
                f"channels: {_listing(channels, None)}"
            )
        return topics
    poses = sorted(t for t, (s, _, _) in channels.items() if s in POSE_SCHEMAS)
    if opts.topic is None:
        if len(poses) == 1:
            return poses
        what = "several" if poses else "no"
        raise IngestError(
            f"{path}: {what} foxglove.PoseInFrame channels; choose with --topic (or --frame for "
            f"FrameTransform): {_listing(channels, None)}"
        )
    if opts.topic not in channels:
        raise IngestError(
            f"{path}: no channel {opts.topic!r}; pose channels: {_listing(channels, POSE_SCHEMAS)}"
        )
    if channels[opts.topic][0] not in POSE_SCHEMAS:
        raise IngestError(
            f"{path}: channel {opts.topic!r} has schema {channels[opts.topic][0]!r}, not "
            "foxglove.PoseInFrame (use --frame PARENT CHILD for FrameTransform)"
        )
    return [opts.topic]


def _stream(
    path: Path,
    reader: McapReader,
    topics: list[str],
    total: int,
    opts: IngestOptions,
    progress: ProgressFn | None,
) -> tuple[PoseBuffer, TfTree]:
    """The pose samples and the transform tree of the selected channels' messages."""
    use_log = opts.time_source == "log"
    buf = PoseBuffer()
    tree = TfTree(str(path), opts.quat_tolerance)
    n = 0
    for schema, channel, message in reader.iter_messages(topics=topics):
        n += 1
        tick(progress, path, n, total)
        name = schema.name if schema is not None else ""
        msg = _json(path, channel.topic, n, message.data)
        if name in TF_SCHEMAS:
            _add_transforms(tree, msg, name, message.log_time, n, use_log)
            continue
        pose = msg.get("pose", {})
        t = _time(msg, message.log_time, use_log)
        buf.append(t, _xyz(pose.get("position", {})) + _quat(pose.get("orientation", {})), n)
    if progress is not None:
        progress(str(path), n, total)
    return buf, tree


def read_mcap_json(path: Path, opts: IngestOptions, progress: ProgressFn | None = None) -> list[RawTrack]:
    """Read a pose channel or a FrameTransform frame pair of a foxglove JSON MCAP file.

    Args:
        path: The ``.mcap`` file.
        opts: ``topic`` or ``frame``, ``time_source``.
        progress: Optional progress callback.

    Returns:
        One raw track.

    Raises:
        IngestError: Unreadable file, unsupported encoding, missing channel/frame.
    """
    if opts.gripper_topic is not None:
        raise IngestError(f"{path}: --gripper-topic is not supported for foxglove JSON MCAP")
    try:
        with path.open("rb") as fh:
            reader = make_reader(fh)
            channels = _channels(reader, path)
            topics = _select(path, channels, opts)
            total = sum(channels[t][2] for t in topics)
            buf, tree = _stream(path, reader, topics, total, opts, progress)
    except IngestError:
        raise
    except _ERRORS as exc:
        raise _corrupt(path, exc) from None
    if opts.frame is None:
        return single_track(path, "mcap-json", topics[0], buf.arrays(), "message", name=path.stem)
    tree.mark_single_sample_edges_static()
    t_ns, poses, rows, fixes = tree.resolve(*opts.frame)
    selector = f"{opts.frame[0]}->{opts.frame[1]}"
    return single_track(
        path, "mcap-json", selector, (t_ns, poses, rows), "message", name=path.stem, fixes=fixes
    )


def inspect_mcap_json(path: Path) -> SourceSummary:
    """Channels with schemas and counts, and the FrameTransform tree, of an MCAP file.

    Args:
        path: The ``.mcap`` file.

    Returns:
        The summary.

    Raises:
        IngestError: The file cannot be read.
    """
    summary = SourceSummary(path=path, fmt="mcap-json")
    tree = TfTree(str(path))
    try:
        with path.open("rb") as fh:
            reader = make_reader(fh)
            channels = _channels(reader, path)
            table = SummaryTable("channels", ("topic", "schema", "encoding", "messages", "use"))
            for topic, (schema, enc, count) in sorted(channels.items()):
                use = "--topic" if schema in POSE_SCHEMAS else "--frame" if schema in TF_SCHEMAS else ""
                table.rows.append((topic, schema, enc, str(count), use))
            summary.tables.append(table)
            summary.facts.append(("profile", mcap_profile(path) or "(none)"))
            tf_topics = [t for t, (s, _, _) in channels.items() if s in TF_SCHEMAS]
            if tf_topics:
                for n, (sch, _ch, message) in enumerate(reader.iter_messages(topics=tf_topics)):
                    msg = json.loads(message.data)
                    _add_transforms(tree, msg, sch.name if sch else "", message.log_time, n, use_log=True)
    except IngestError:
        raise
    except (*_ERRORS, json.JSONDecodeError) as exc:
        raise _corrupt(path, exc) from None
    tree.mark_single_sample_edges_static()
    summary.tree = tree.tree_lines()
    return summary
