"""Source format detection from suffix and content."""

from __future__ import annotations

from pathlib import Path

from lieskill.errors import ConfigError, IngestError, InputError
from lieskill.schemas.ingest import SOURCE_FORMATS
from lieskill.stages.ingest.mcap_json import mcap_profile
from lieskill.stages.ingest.motive import is_motive
from lieskill.stages.ingest.rostopic_csv import is_rostopic_csv

__all__ = ["check_format", "detect_format"]

_ROSBAG1_MAGIC = b"#ROSBAG V2.0\n"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_SUPPORTED = (
    ".bag, ROS2 bag folders (metadata.yaml), .db3, .mcap, .csv (Motive, rostopic echo -p, "
    "mapped columns), .parquet and LeRobot v3 folders"
)


def _head(path: Path, n: int) -> bytes:
    try:
        with path.open("rb") as fh:
            return fh.read(n)
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc})") from None


def _first_line(path: Path) -> str:
    head = _head(path, 4096)
    return head.split(b"\n", 1)[0].decode("utf-8", errors="replace").lstrip("\ufeff")


def check_format(name: str) -> str:
    """Check a ``--format`` value against :data:`~lieskill.schemas.ingest.SOURCE_FORMATS`.

    Args:
        name: A format name, or ``"auto"``.

    Returns:
        ``name``.

    Raises:
        ConfigError: ``name`` is not a known format.
    """
    if name not in SOURCE_FORMATS:
        raise ConfigError(f"--format {name!r} is not one of {', '.join(SOURCE_FORMATS)}")
    return name


def detect_format(path: Path, forced: str = "auto") -> str:
    """The source format of ``path``.

    Args:
        path: A file or folder.
        forced: A format name to use instead of detecting (``"auto"`` detects).

    Returns:
        One of ``rosbag``, ``mcap-json``, ``motive``, ``rostopic-csv``, ``table``, ``lerobot``.

    Raises:
        InputError: The path does not exist.
        IngestError: The file is empty, its content does not match its suffix, or
            its format is unknown.
    """
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if path.is_dir():
        if forced not in ("auto", "rosbag", "lerobot"):
            raise IngestError(f"{path}: is a folder; --format {forced} expects a file")
        if (path / "metadata.yaml").is_file() and forced in ("auto", "rosbag"):
            return "rosbag"
        if (path / "meta" / "info.json").is_file() and forced in ("auto", "lerobot"):
            return "lerobot"
        raise IngestError(
            f"{path}: folder is neither a ROS2 bag (metadata.yaml) nor a LeRobot dataset (meta/info.json)"
        )
    if path.stat().st_size == 0:
        raise IngestError(f"{path}: empty file")
    if forced != "auto":
        if forced == "lerobot":
            raise IngestError(f"{path}: --format lerobot expects a dataset folder")
        return forced
    suffix = path.suffix.lower()
    if suffix == ".bag":
        if not _head(path, len(_ROSBAG1_MAGIC)) == _ROSBAG1_MAGIC:
            raise IngestError(f"{path}: not a ROS1 bag (no '#ROSBAG V2.0' header); corrupted?")
        return "rosbag"
    if suffix == ".db3":
        if not _head(path, len(_SQLITE_MAGIC)) == _SQLITE_MAGIC:
            raise IngestError(f"{path}: not an SQLite database (bad header); corrupted?")
        return "rosbag"
    if suffix == ".mcap":
        profile = mcap_profile(path)
        if profile is None:
            raise IngestError(f"{path}: not an MCAP file (bad magic or header); corrupted?")
        if profile == "ros2":
            return "rosbag"
        if profile == "ros1":
            raise IngestError(f"{path}: ROS1-profile MCAP is not supported; convert it to a .bag")
        return "mcap-json"
    if suffix in (".csv", ".txt"):
        line = _first_line(path)
        if is_motive(line):
            return "motive"
        if is_rostopic_csv(line):
            return "rostopic-csv"
        return "table"
    if suffix == ".parquet":
        return "table"
    head = _head(path, 16)
    for magic, kind, ext in (
        (_ROSBAG1_MAGIC, "a ROS1 bag", ".bag"),
        (_SQLITE_MAGIC, "a ROS2 sqlite3 bag", ".db3"),
        (b"\x89MCAP0\r\n", "an MCAP file", ".mcap"),
    ):
        if head.startswith(magic):
            raise IngestError(f"{path}: looks like {kind}; rename it to end in {ext}")
    raise IngestError(
        f"{path}: unknown format (suffix {suffix or '(none)'!r}); supported: {_SUPPORTED}; or pass --format"
    )
