"""Typed options of the ``ingest`` stage (embeddable in the workspace config)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from lieskill.schemas.base import StrictModel

__all__ = [
    "MAX_FPS",
    "SOURCE_FORMATS",
    "IngestOptions",
    "LeRobotMapping",
    "SourceFormat",
    "TableMapping",
]

SourceFormat = Literal["auto", "rosbag", "mcap-json", "motive", "rostopic-csv", "table", "lerobot"]
#: Accepted values of :attr:`IngestOptions.format`.
SOURCE_FORMATS: tuple[str, ...] = (
    "auto",
    "rosbag",
    "mcap-json",
    "motive",
    "rostopic-csv",
    "table",
    "lerobot",
)
#: Highest output rate accepted (frames per second).
MAX_FPS = 10_000


class TableMapping(StrictModel):
    """Column mapping of a generic CSV or Parquet table (one row per sample).

    The orientation comes from ``quaternion_columns`` (the default ``qx, qy, qz,
    qw``), ``euler_columns`` or ``rotvec_columns``: give at most one of them.

    Attributes:
        time_column: Column holding the sample time.
        time_unit: Unit of ``time_column``.
        position_columns: Columns of x, y, z (in ``length_unit`` of the options);
            ``None`` for orientation-only data (positions are stored as 0, for
            SO(3) skills).
        quaternion_columns: Four quaternion columns, in ``quaternion_order``
            (``None``: ``qx, qy, qz, qw`` unless Euler or rotation-vector columns
            are given).
        quaternion_order: Order of ``quaternion_columns``: ``"xyzw"`` or ``"wxyz"``.
        euler_columns: Three Euler-angle columns (instead of quaternions).
        euler_convention: scipy convention: upper case intrinsic (``"XYZ"``),
            lower case extrinsic (``"xyz"``).
        euler_unit: ``"rad"`` or ``"deg"``.
        rotvec_columns: Three rotation-vector columns (axis × angle, radians),
            instead of quaternions.
        gripper_columns: Optional gripper columns (stored as gripper values).
    """

    time_column: str = "time"
    time_unit: Literal["s", "ms", "us", "ns"] = "s"
    position_columns: tuple[str, str, str] | None = ("x", "y", "z")
    quaternion_columns: tuple[str, str, str, str] | None = None
    quaternion_order: Literal["xyzw", "wxyz"] = "xyzw"
    euler_columns: tuple[str, str, str] | None = None
    euler_convention: str = Field(default="xyz", pattern=r"^([xyz]{3}|[XYZ]{3})$")
    euler_unit: Literal["rad", "deg"] = "rad"
    rotvec_columns: tuple[str, str, str] | None = None
    gripper_columns: tuple[str, ...] = ()

    @model_validator(mode="after")
    def _one_rotation(self) -> TableMapping:
        given = [
            name
            for name, cols in (
                ("quaternion_columns", self.quaternion_columns),
                ("euler_columns", self.euler_columns),
                ("rotvec_columns", self.rotvec_columns),
            )
            if cols is not None
        ]
        if len(given) > 1:
            raise ValueError(f"give one of quaternion_columns, euler_columns, rotvec_columns, not {given}")
        return self

    @property
    def quat_columns(self) -> tuple[str, str, str, str] | None:
        """The quaternion columns in use (``None`` when Euler angles or rotation vectors are mapped)."""
        if self.euler_columns is not None or self.rotvec_columns is not None:
            return None
        return self.quaternion_columns or ("qx", "qy", "qz", "qw")


class LeRobotMapping(StrictModel):
    """Where the end-effector pose sits in an existing LeRobot v3 dataset's state.

    Attributes:
        state_feature: The feature holding the pose.
        pose_offset: Index of ``x`` in the feature; ``x, y, z`` and the four
            quaternion components follow.
        quaternion_order: Order of the four quaternion components.
        gripper_indices: Indices in the feature of gripper values to keep.
    """

    state_feature: str = "observation.state"
    pose_offset: int = Field(default=0, ge=0, le=100_000)
    quaternion_order: Literal["xyzw", "wxyz"] = "xyzw"
    gripper_indices: tuple[Annotated[int, Field(ge=0, le=100_000)], ...] = ()


class IngestOptions(StrictModel):
    """Options of ``lieskill ingest`` (and of the pipeline's ingest stage).

    Attributes:
        format: Source format, or ``"auto"`` to detect it from suffix and content.
        topic: Pose topic of a bag or MCAP (PoseStamped, PoseWithCovarianceStamped,
            TransformStamped, Odometry, foxglove.PoseInFrame).
        frame: ``(PARENT, CHILD)``: resolve the pose of CHILD in PARENT through TF.
        rigid_body: Motive rigid body name.
        gripper_topic: Topic with gripper values (JointState or Float64/Float32).
        gripper_joints: Joint names to read from a JointState gripper topic.
        time_source: ``"header"`` stamps (falls back to log time when zero) or ``"log"``.
        fps: Output rate (an integer, at most :data:`MAX_FPS`): every source is
            resampled to it by time; ``None`` uses the first source's median rate,
            rounded.
        length_unit: Unit of positions in the source; ``None`` reads it from the
            source (Motive header) or assumes metres.
        task: Task text stored with every demo; ``None`` keeps a LeRobot source's
            own tasks and is ``"demonstration"`` otherwise.
        gap_s: Largest tolerated time gap between samples; ``None`` is 10 median
            sample periods (at least 0.1 s).
        on_gap: ``"fail"``, or ``"split"`` the demo at each larger gap.
        time_window: ``(start, end)`` seconds after each source's first sample.
        max_reorder_s: Samples out of order by at most this much are sorted; a
            larger backward jump is an error.
        quat_tolerance: Largest accepted deviation of a quaternion's norm from 1
            (smaller deviations are renormalised).
        min_frames: Shortest accepted demo, in output frames (the 25-sample
            Savitzky–Golay window of ``prepare``); with ``on_gap="split"``, shorter
            pieces are dropped (and reported) as long as a piece of the track is left.
        table: Column mapping for ``format="table"``.
        lerobot: Pose layout for ``format="lerobot"``.
    """

    format: SourceFormat = "auto"
    topic: str | None = None
    frame: tuple[str, str] | None = None
    rigid_body: str | None = None
    gripper_topic: str | None = None
    gripper_joints: tuple[str, ...] = ()
    time_source: Literal["header", "log"] = "header"
    fps: int | None = Field(default=None, gt=0, le=MAX_FPS)
    length_unit: Literal["m", "mm"] | None = None
    task: str | None = None
    gap_s: float | None = Field(default=None, gt=0)
    on_gap: Literal["fail", "split"] = "fail"
    time_window: tuple[float, float] | None = None
    max_reorder_s: float = Field(default=0.05, ge=0, le=3600)
    quat_tolerance: float = Field(default=1e-2, gt=0, lt=1)
    min_frames: int = Field(default=25, ge=2, le=1_000_000)
    table: TableMapping = TableMapping()
    lerobot: LeRobotMapping = LeRobotMapping()

    @model_validator(mode="after")
    def _check(self) -> IngestOptions:
        if self.topic is not None and self.frame is not None:
            raise ValueError("give either topic or frame, not both")
        if self.time_window is not None and self.time_window[1] <= self.time_window[0]:
            raise ValueError("time_window end must be after its start")
        return self
