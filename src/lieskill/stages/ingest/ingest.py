"""The ingest entry points: sources → normalised demos → demo store."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from lieskill.datasets.demo import Demo, DemoProvenance
from lieskill.datasets.store import write_store
from lieskill.errors import DataError, IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest.detect import detect_format
from lieskill.stages.ingest.hashing import sha256_of
from lieskill.stages.ingest.lerobot_source import inspect_lerobot, read_lerobot
from lieskill.stages.ingest.mcap_json import inspect_mcap_json, read_mcap_json
from lieskill.stages.ingest.motive import inspect_motive, read_motive
from lieskill.stages.ingest.normalize import clean_track, resample_piece
from lieskill.stages.ingest.rosbag import inspect_rosbag, read_rosbag
from lieskill.stages.ingest.rostopic_csv import inspect_rostopic_csv, read_rostopic_csv
from lieskill.stages.ingest.summary import SourceSummary
from lieskill.stages.ingest.table import inspect_table, read_table
from lieskill.stages.ingest.track import ProgressFn, RawTrack

__all__ = ["DemoReport", "IngestReport", "ingest_sources", "inspect_source", "load_demos"]

_Reader = Callable[[Path, IngestOptions, ProgressFn | None], list[RawTrack]]
_READERS: dict[str, _Reader] = {
    "rosbag": read_rosbag,
    "mcap-json": read_mcap_json,
    "motive": read_motive,
    "rostopic-csv": read_rostopic_csv,
    "table": read_table,
    "lerobot": read_lerobot,
}
_INSPECTORS: dict[str, Callable[[Path], SourceSummary]] = {
    "rosbag": inspect_rosbag,
    "mcap-json": inspect_mcap_json,
    "motive": inspect_motive,
    "rostopic-csv": inspect_rostopic_csv,
    "table": inspect_table,
    "lerobot": inspect_lerobot,
}
#: Options that only make sense for some formats.
_APPLIES: dict[str, tuple[str, ...]] = {
    "topic": ("rosbag", "mcap-json"),
    "frame": ("rosbag", "mcap-json"),
    "rigid_body": ("motive",),
    "gripper_topic": ("rosbag",),
}
_DEFAULT_TASK = "demonstration"


@dataclass(frozen=True)
class DemoReport:
    """One row of the ingest summary.

    Attributes:
        name: Demo name.
        source: Source path.
        selector: Topic, frame pair, rigid body or columns.
        frames: Number of output frames.
        duration_s: Duration in seconds.
        original_rate_hz: Median source rate.
        fps: Output rate.
        fixes: Repairs applied.
    """

    name: str
    source: str
    selector: str
    frames: int
    duration_s: float
    original_rate_hz: float
    fps: int
    fixes: tuple[str, ...]


@dataclass
class IngestReport:
    """What ``ingest`` produced.

    Attributes:
        out: The store folder (``None`` if nothing was written).
        fps: The store's rate.
        demos: One row per demo.
    """

    out: Path | None
    fps: int
    demos: list[DemoReport] = field(default_factory=list)


def _check_applicable(path: Path, fmt: str, opts: IngestOptions) -> None:
    for key, formats in _APPLIES.items():
        if getattr(opts, key) is not None and fmt not in formats:
            flag = "--" + key.replace("_", "-")
            raise IngestError(
                f"{path}: {flag} does not apply to a {fmt} source (it applies to "
                f"{', '.join(formats)})"
            )


def inspect_source(path: Path, fmt: str = "auto") -> SourceSummary:
    """Summarise what a source holds (topics, TF tree, rigid bodies, columns, features).

    Args:
        path: File or folder.
        fmt: Forced format, or ``"auto"``.

    Returns:
        The summary.

    Raises:
        InputError: The source is missing, unreadable or of an unknown format.
    """
    path = Path(path)
    found = detect_format(path, fmt)
    return _INSPECTORS[found](path)


def _unique(name: str, taken: set[str]) -> str:
    out, k = name, 2
    while out in taken:
        out, k = f"{name}-{k}", k + 1
    taken.add(out)
    return out


def load_demos(
    sources: Sequence[Path], options: IngestOptions, progress: ProgressFn | None = None
) -> list[Demo]:
    """Read, normalise and resample every source into demos (nothing is written).

    The rate is ``options.fps`` or the first source's median rate, rounded; every
    demo is resampled to it.

    Args:
        sources: Files or folders, in order.
        options: Ingest options.
        progress: Optional progress callback ``(source, done, total)``.

    Returns:
        The demos, in source order (a source may give several: gaps, episodes).

    Raises:
        InputError: A source is missing, unreadable, of an unknown format or lacks
            the requested topic/frame/body (``IngestError``).
        DataError: Invalid samples (NaN, non-unit quaternion, time going back, gap)
            or a demo shorter than ``options.min_frames``.
    """
    if not sources:
        raise IngestError("no sources given")
    fps = options.fps
    demos: list[Demo] = []
    taken: set[str] = set()
    for src in sources:
        path = Path(src)
        fmt = detect_format(path, options.format)
        _check_applicable(path, fmt, options)
        tracks = _READERS[fmt](path, options, progress)
        digest = sha256_of(path)
        for track in tracks:
            clean = clean_track(track, options)
            if fps is None:
                fps = max(1, round(clean.rate_hz))
            split = len(clean.pieces) > 1
            for k, piece in enumerate(clean.pieces):
                res = resample_piece(clean, piece, fps)
                base = f"{track.name}#{k}" if split else track.name
                name = _unique(base, taken)
                n = res.poses.shape[0]
                if n < options.min_frames:
                    raise DataError(
                        f"{track.where}: demo {name!r} has {n} frames ({(n - 1) / fps:.2f} s at "
                        f"{fps} fps), fewer than the {options.min_frames}-sample filter window; "
                        "record a longer demo, raise --fps or lower --min-frames"
                    )
                sig = track.gripper
                prov = DemoProvenance(
                    source_path=str(path),
                    source_sha256=digest,
                    source_format=fmt,
                    selector=track.selector,
                    original_rate_hz=float(clean.rate_hz),
                    start_time_s=res.start_ns / 1e9,
                    segment=track.segment + k if not split else k,
                    gripper_source=sig.source if sig is not None else "",
                    fixes=tuple(res.fixes),
                )
                task = options.task or track.task or _DEFAULT_TASK
                demos.append(
                    Demo(
                        name=name,
                        fps=fps,
                        poses=res.poses,
                        gripper=res.gripper,
                        gripper_names=sig.names if sig is not None else (),
                        task=task,
                        provenance=prov,
                    )
                )
    return demos


def ingest_sources(
    sources: Sequence[Path],
    options: IngestOptions,
    out: Path,
    progress: ProgressFn | None = None,
) -> IngestReport:
    """Ingest sources into a demo store at ``out`` (written atomically).

    Args:
        sources: Files or folders.
        options: Ingest options.
        out: Store folder to create (or replace, if it is a store).
        progress: Optional progress callback ``(source, done, total)``.

    Returns:
        The report (one row per demo).

    Raises:
        InputError: See :func:`load_demos`; also when ``out`` exists and is not a store.
        DataError: See :func:`load_demos`.
    """
    demos = load_demos(sources, options, progress)
    write_store(demos, Path(out))
    rows = [
        DemoReport(
            name=d.name,
            source=d.provenance.source_path,
            selector=d.provenance.selector,
            frames=len(d),
            duration_s=d.duration,
            original_rate_hz=d.provenance.original_rate_hz,
            fps=d.fps,
            fixes=d.provenance.fixes,
        )
        for d in demos
    ]
    return IngestReport(out=Path(out), fps=demos[0].fps, demos=rows)
