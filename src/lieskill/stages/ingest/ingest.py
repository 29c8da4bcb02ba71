"""The ingest entry points: sources → normalised demos → demo store."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from lieskill.datasets.demo import Demo, DemoProvenance
from lieskill.datasets.store import write_store
from lieskill.errors import DataError, IngestError
from lieskill.schemas.ingest import IngestOptions
from lieskill.stages.ingest.detect import check_format, detect_format
from lieskill.stages.ingest.hashing import sha256_of
from lieskill.stages.ingest.lerobot_source import inspect_lerobot, read_lerobot
from lieskill.stages.ingest.mcap_json import inspect_mcap_json, read_mcap_json
from lieskill.stages.ingest.motive import inspect_motive, read_motive
from lieskill.stages.ingest.normalize import (
    MAX_FRAMES_PER_SOURCE,
    CleanTrack,
    clean_track,
    frame_count,
    resample_piece,
)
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
        warnings: What was dropped and why (e.g. pieces shorter than ``min_frames``
            after splitting at gaps), one line each.
    """

    out: Path | None
    fps: int
    demos: list[DemoReport] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def frames(self) -> int:
        """Frames written, over all demos."""
        return sum(d.frames for d in self.demos)


def _check_applicable(path: Path, fmt: str, opts: IngestOptions) -> None:
    for key, formats in _APPLIES.items():
        if getattr(opts, key) is not None and fmt not in formats:
            flag = "--" + key.replace("_", "-")
            raise IngestError(
                f"{path}: {flag} does not apply to a {fmt} source (it applies to {', '.join(formats)})"
            )


def inspect_source(path: Path, fmt: str = "auto") -> SourceSummary:
    """Summarise what a source holds (topics, TF tree, rigid bodies, columns, features).

    Args:
        path: File or folder.
        fmt: Forced format, or ``"auto"``.

    Returns:
        The summary.

    Raises:
        ConfigError: ``fmt`` is not a known format name.
        InputError: The source is missing, unreadable or of an unknown format.
    """
    path = Path(path)
    found = detect_format(path, check_format(fmt))
    return _INSPECTORS[found](path)


def _unique(name: str, taken: set[str]) -> str:
    out, k = name, 2
    while out in taken:
        out, k = f"{name}-{k}", k + 1
    taken.add(out)
    return out


def _check_frames(clean: CleanTrack, counts: list[int], fps: int) -> None:
    total = sum(counts)
    if total > MAX_FRAMES_PER_SOURCE:
        span = sum((int(clean.t_ns[hi - 1]) - int(clean.t_ns[lo])) / 1e9 for lo, hi in clean.pieces)
        raise DataError(
            f"{clean.track.where}: {span:.1f} s at {fps} fps would make {total} frames, more than "
            f"the {MAX_FRAMES_PER_SOURCE} one source may produce; lower --fps (sources.ingest.fps) "
            "or cut the source with --time-window"
        )


def _keep_pieces(
    clean: CleanTrack, counts: list[int], fps: int, options: IngestOptions
) -> tuple[list[int], list[str]]:
    """Indices of the pieces long enough to keep, and one note per dropped piece.

    Raises:
        DataError: No piece of the track is ``min_frames`` long.
    """
    track, need = clean.track, options.min_frames
    keep = [k for k, n in enumerate(counts) if n >= need]
    if not keep:
        if len(counts) == 1:
            n = counts[0]
            raise DataError(
                f"{track.where}: demo {track.name!r} has {n} frames ({(n - 1) / fps:.2f} s at "
                f"{fps} fps), fewer than the {need}-sample filter window; "
                "record a longer demo, raise --fps or lower --min-frames"
            )
        raise DataError(
            f"{track.where}: split at gaps into {len(counts)} pieces of {counts} frames at "
            f"{fps} fps, none of them the {need} frames of the filter window; raise --gap, "
            "raise --fps or lower --min-frames"
        )
    notes = []
    for k, n in enumerate(counts):
        if n < need:
            lo, _ = clean.pieces[k]
            at = (int(clean.t_ns[lo]) - int(clean.t_ns[0])) / 1e9
            notes.append(
                f"dropped piece #{k} ({n} frame{'s' if n != 1 else ''} at {at:.2f} s), shorter "
                f"than min_frames {need}"
            )
    return keep, notes


def _load(
    sources: Sequence[Path], options: IngestOptions, progress: ProgressFn | None
) -> tuple[list[Demo], list[str]]:
    if not sources:
        raise IngestError("no sources given")
    fps = options.fps
    demos: list[Demo] = []
    warnings: list[str] = []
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
            counts = [frame_count(clean, piece, fps) for piece in clean.pieces]
            _check_frames(clean, counts, fps)
            keep, notes = _keep_pieces(clean, counts, fps, options)
            warnings += [f"{track.where}: {note}" for note in notes]
            split = len(clean.pieces) > 1
            for k in keep:
                res = resample_piece(clean, clean.pieces[k], fps)
                base = f"{track.name}#{k}" if len(keep) > 1 else track.name
                name = _unique(base, taken)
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
                    fixes=(*res.fixes, *notes),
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
    return demos, warnings


def load_demos(
    sources: Sequence[Path], options: IngestOptions, progress: ProgressFn | None = None
) -> list[Demo]:
    """Read, normalise and resample every source into demos (nothing is written).

    The rate is ``options.fps`` or the first source's median rate, rounded; every
    demo is resampled to it by time. With ``on_gap="split"``, pieces shorter than
    ``options.min_frames`` (a stray sample before a gap) are dropped and noted in
    the fixes of the track's other demos; a track keeping a single piece gives a
    demo named after the track.

    Args:
        sources: Files or folders, in order.
        options: Ingest options.
        progress: Optional progress callback ``(source, done, total)``.

    Returns:
        The demos, in source order (a source may give several: gaps, episodes).

    Raises:
        InputError: A source is missing, unreadable, of an unknown format or lacks
            the requested topic/frame/body (``IngestError``).
        DataError: Invalid samples (NaN, non-unit quaternion, time going back, gap),
            a track with no piece of ``options.min_frames`` frames, or a source
            that would make more than
            :data:`~lieskill.stages.ingest.normalize.MAX_FRAMES_PER_SOURCE` frames.
    """
    return _load(sources, options, progress)[0]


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
    demos, warnings = _load(sources, options, progress)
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
    return IngestReport(out=Path(out), fps=demos[0].fps, demos=rows, warnings=warnings)
