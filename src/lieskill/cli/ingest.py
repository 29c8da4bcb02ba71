"""`lieskill` commands of the ingest area: ``inspect`` and ``ingest``.

Everything that comes from a file or from the user (topic, frame, column and
body names, paths, fixes) is printed verbatim: rich would otherwise read
``p_RS_R_x [m]`` as markup and print ``p_RS_R_x``, a name ``ingest`` then refuses.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from pydantic import ValidationError
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table
from rich.text import Text

from lieskill.cli.app import app
from lieskill.errors import ConfigError, IngestError, InputError, LieskillError
from lieskill.schemas.config import format_validation_error
from lieskill.schemas.ingest import SOURCE_FORMATS, IngestOptions, LeRobotMapping, TableMapping
from lieskill.stages.ingest import IngestReport, SourceSummary, check_format, ingest_sources, inspect_source

__all__ = ["app"]

_SOURCES_HELP = "Bags, MCAP, CSV, Parquet files or LeRobot folders."
_FORMAT_HELP = "Source format: " + ", ".join(SOURCE_FORMATS) + "."


def _split(value: str | None) -> tuple[str, ...] | None:
    if value is None:
        return None
    return tuple(v.strip() for v in value.split(",") if v.strip())


def _positions(value: str) -> tuple[str, ...] | None:
    """``--position-columns``: three names, or ``none`` / empty for orientation-only data."""
    if value.strip().lower() in ("", "none"):
        return None
    return _split(value)


@contextmanager
def _guard(what: str) -> Iterator[None]:
    """Turn anything but a LieskillError into one (no traceback reaches the user)."""
    try:
        yield
    except LieskillError:
        raise
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, "ingest options")) from None
    except OSError as exc:
        raise InputError(f"{what}: {exc}") from None
    except (typer.Exit, typer.Abort, KeyboardInterrupt):
        raise
    except Exception as exc:
        raise IngestError(
            f"{what}: unexpected {type(exc).__name__}: {exc} (please report this with the file)"
        ) from None


def _print_summary(console: Console, s: SourceSummary) -> None:
    head = Text(str(s.path), style="bold")
    head.append(f"  ({s.fmt})", style="")
    console.print(head)
    for key, value in s.facts:
        console.print(f"  {key}: {value}", markup=False, highlight=False)
    for t in s.tables:
        table = Table(title=Text(t.title), title_justify="left")
        for c in t.columns:
            table.add_column(Text(c))
        for row in t.rows:
            table.add_row(*(Text(cell) for cell in row))
        console.print(table)
    if s.tree:
        console.print("TF tree:")
        for line in s.tree:
            console.print(f"  {line}", markup=False, highlight=False)


@app.command("inspect")
def inspect_command(
    sources: Annotated[list[Path], typer.Argument(help=_SOURCES_HELP)],
    fmt: str = typer.Option("auto", "--format", help=_FORMAT_HELP),
) -> None:
    """List what sources hold: topics, TF frames, rigid bodies, columns, features."""
    console = Console()
    fmt = check_format(fmt)
    for src in sources:
        with _guard(str(src)):
            summary = inspect_source(src, fmt)
        _print_summary(console, summary)


def _report_table(report: IngestReport) -> Table:
    table = Table(title="ingested demos", title_justify="left", expand=False)
    table.add_column("demo", no_wrap=True)
    table.add_column("selector", overflow="fold")
    table.add_column("frames", justify="right")
    table.add_column("s", justify="right")
    table.add_column("src Hz", justify="right")
    table.add_column("fixes (dropped / repaired, why)", overflow="fold")
    for d in report.demos:
        table.add_row(
            Text(d.name),
            Text(d.selector),
            str(d.frames),
            f"{d.duration_s:.2f}",
            f"{d.original_rate_hz:.2f}",
            Text("; ".join(d.fixes) or "-"),
        )
    return table


def _progress_callback(progress: Progress) -> Callable[[str, int, int | None], None]:
    tasks: dict[str, Any] = {}

    def update(source: str, done: int, total: int | None) -> None:
        if source not in tasks:
            tasks[source] = progress.add_task(escape(Path(source).name), total=total)
        progress.update(tasks[source], completed=done, total=total)

    return update


# The options of ``lieskill ingest``, one type each (typer reads the Annotated metadata).
_Out = Annotated[Path, typer.Option("--out", help="Demo store folder to write (LeRobot v3.0).")]
_Topic = Annotated[str | None, typer.Option("--topic", help="Pose topic / channel.")]
_Frame = Annotated[
    tuple[str, str] | None,
    typer.Option("--frame", metavar="PARENT CHILD", help="Pose of CHILD in PARENT through TF."),
]
_RigidBody = Annotated[str | None, typer.Option("--rigid-body", help="Motive rigid body.")]
_GripperTopic = Annotated[str | None, typer.Option("--gripper-topic", help="Gripper topic.")]
_GripperJoint = Annotated[
    list[str] | None,
    typer.Option("--gripper-joint", help="JointState joint of the gripper (repeatable)."),
]
_Fps = Annotated[int | None, typer.Option("--fps", help="Output rate (default: median rate).")]
_LengthUnit = Annotated[str | None, typer.Option("--length-unit", help="Source unit: m or mm.")]
_Format = Annotated[str, typer.Option("--format", help=_FORMAT_HELP)]
_Task = Annotated[str | None, typer.Option("--task", help="Task text of the demos.")]
_TimeSource = Annotated[str, typer.Option("--time-source", help="header or log time.")]
_Gap = Annotated[float | None, typer.Option("--gap", help="Largest tolerated gap in seconds.")]
_OnGap = Annotated[str, typer.Option("--on-gap", help="fail, or split demos at gaps.")]
_TimeWindow = Annotated[
    tuple[float, float] | None,
    typer.Option("--time-window", metavar="START END", help="Seconds after the first sample."),
]
_MaxReorder = Annotated[
    float, typer.Option("--max-reorder", help="Sort samples out of order by at most this (s).")
]
_MinFrames = Annotated[int, typer.Option("--min-frames", help="Shortest accepted demo (frames).")]
_TimeColumn = Annotated[str, typer.Option("--time-column", help="Table: time column.")]
_TimeUnit = Annotated[str, typer.Option("--time-unit", help="Table: s, ms, us or ns.")]
_PositionColumns = Annotated[
    str, typer.Option("--position-columns", help="Table: x,y,z, or none (orientation only).")
]
_QuaternionColumns = Annotated[
    str | None, typer.Option("--quaternion-columns", help="Table: four columns (default qx,qy,qz,qw).")
]
_QuaternionOrder = Annotated[str, typer.Option("--quaternion-order", help="xyzw or wxyz.")]
_EulerColumns = Annotated[str | None, typer.Option("--euler-columns", help="Table: 3 columns.")]
_EulerConvention = Annotated[str, typer.Option("--euler-convention", help="scipy convention.")]
_EulerUnit = Annotated[str, typer.Option("--euler-unit", help="rad or deg.")]
_RotvecColumns = Annotated[
    str | None, typer.Option("--rotvec-columns", help="Table: 3 rotation-vector columns (radians).")
]
_GripperColumns = Annotated[str | None, typer.Option("--gripper-columns", help="Table columns.")]
_StateFeature = Annotated[str, typer.Option("--state-feature", help="LeRobot: feature holding the pose.")]
_PoseOffset = Annotated[int, typer.Option("--pose-offset", help="LeRobot: index of x.")]
_GripperIndices = Annotated[
    str | None, typer.Option("--gripper-indices", help="LeRobot: comma-separated state indices.")
]


def _ingest_with_progress(
    console: Console, sources: list[Path], options: IngestOptions, out: Path
) -> IngestReport:
    """Run the ingest stage with a transient progress bar per source."""
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    )
    with (
        Progress(*columns, console=console, transient=True) as progress,
        _guard(", ".join(str(s) for s in sources)),
    ):
        return ingest_sources(sources, options, out, progress=_progress_callback(progress))


def _print_report(console: Console, report: IngestReport) -> None:
    """The demo table on stdout; warnings and the closing line on ``console`` (stderr)."""
    Console().print(_report_table(report))
    for warning in report.warnings:
        console.print(Text(f"warning: {warning}", style="yellow"), soft_wrap=True)
    console.print(
        f"wrote {len(report.demos)} demos ({report.frames} frames) at {report.fps} fps to {report.out}",
        markup=False,
        highlight=False,
        soft_wrap=True,
    )


@app.command("ingest")
def ingest_command(
    sources: Annotated[list[Path], typer.Argument(help=_SOURCES_HELP)],
    out: _Out,
    topic: _Topic = None,
    frame: _Frame = None,
    rigid_body: _RigidBody = None,
    gripper_topic: _GripperTopic = None,
    gripper_joint: _GripperJoint = None,
    fps: _Fps = None,
    length_unit: _LengthUnit = None,
    fmt: _Format = "auto",
    task: _Task = None,
    time_source: _TimeSource = "header",
    gap: _Gap = None,
    on_gap: _OnGap = "fail",
    time_window: _TimeWindow = None,
    max_reorder: _MaxReorder = 0.05,
    min_frames: _MinFrames = 25,
    time_column: _TimeColumn = "time",
    time_unit: _TimeUnit = "s",
    position_columns: _PositionColumns = "x,y,z",
    quaternion_columns: _QuaternionColumns = None,
    quaternion_order: _QuaternionOrder = "xyzw",
    euler_columns: _EulerColumns = None,
    euler_convention: _EulerConvention = "xyz",
    euler_unit: _EulerUnit = "rad",
    rotvec_columns: _RotvecColumns = None,
    gripper_columns: _GripperColumns = None,
    state_feature: _StateFeature = "observation.state",
    pose_offset: _PoseOffset = 0,
    gripper_indices: _GripperIndices = None,
) -> None:
    """Ingest demonstrations into a LeRobotDataset v3.0 demo store."""
    console = Console(stderr=True)
    with _guard("options"):
        table = {
            "time_column": time_column,
            "time_unit": time_unit,
            "position_columns": _positions(position_columns),
            "quaternion_columns": _split(quaternion_columns),
            "quaternion_order": quaternion_order,
            "euler_columns": _split(euler_columns),
            "euler_convention": euler_convention,
            "euler_unit": euler_unit,
            "rotvec_columns": _split(rotvec_columns),
            "gripper_columns": _split(gripper_columns) or (),
        }
        lerobot = {
            "state_feature": state_feature,
            "pose_offset": pose_offset,
            "quaternion_order": quaternion_order,
            "gripper_indices": tuple(int(i) for i in (_split(gripper_indices) or ())),
        }
        options = IngestOptions.model_validate(
            {
                "format": check_format(fmt),
                "topic": topic,
                "frame": frame,
                "rigid_body": rigid_body,
                "gripper_topic": gripper_topic,
                "gripper_joints": tuple(gripper_joint or ()),
                "time_source": time_source,
                "fps": fps,
                "length_unit": length_unit,
                "task": task,
                "gap_s": gap,
                "on_gap": on_gap,
                "time_window": time_window,
                "max_reorder_s": max_reorder,
                "min_frames": min_frames,
                "table": TableMapping.model_validate(table),
                "lerobot": LeRobotMapping.model_validate(lerobot),
            }
        )
    _print_report(console, _ingest_with_progress(console, sources, options, out))
