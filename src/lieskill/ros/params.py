"""The nodes' private ROS parameters: names, defaults, checks, and one clear line for a bad value.

Each node reads its settings from its private parameters (``~rate``: ``_rate:=100`` on
the command line, ``<param name="rate" value="100"/>`` in a launch file). A value of the
wrong type or out of range is a :class:`lieskill.errors.ConfigError` naming the
parameter, the value and what is allowed; nothing is started then.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from lieskill.errors import ConfigError

__all__ = ["FAKE_ROBOT_PARAMS", "SERVE_PARAMS", "Param", "read_params"]

Getter = Callable[[str, Any], Any]


@dataclass(frozen=True)
class Param:
    """One private parameter.

    Attributes:
        name: the name without ``~``.
        kind: ``float``, ``int``, ``bool``, ``str``, ``floats`` (a list of numbers),
            ``strs`` (a list of strings) or ``choice``.
        default: the value when the parameter is not set (``None``: see ``help``).
        help: what it does (the README's table says the same).
        low: the smallest allowed number (``float``/``int``).
        high: the largest allowed number.
        low_open: ``low`` itself is not allowed (``> low``).
        choices: the allowed strings (``choice``).
        sizes: the allowed list lengths (``floats``; empty: any).
        optional: ``None`` is allowed and means "none" (no limit).
    """

    name: str
    kind: str
    default: Any
    help: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple[str, ...] = ()
    sizes: tuple[int, ...] = ()
    optional: bool = False

    def allowed(self) -> str:
        """The allowed values, in words."""
        if self.kind in ("float", "int"):
            what = "an integer" if self.kind == "int" else "a number"
            lo = "" if self.low is None else f" {'>' if self.low_open else '>='} {self.low:g}"
            hi = "" if self.high is None else f" <= {self.high:g}"
            both = " and" if lo and hi else ""
            none = " (or null for none)" if self.optional else ""
            return f"{what}{lo}{both}{hi}{none}"
        if self.kind == "bool":
            return "true or false"
        if self.kind == "choice":
            return " or ".join(repr(c) for c in self.choices)
        if self.kind == "floats":
            n = " or ".join(str(s) for s in self.sizes) if self.sizes else "any number of"
            return f"a list of {n} finite numbers"
        if self.kind == "strs":
            return "a list of strings"
        return "a string"

    def check(self, value: Any) -> Any:
        """The value, converted; raises ConfigError naming the parameter otherwise."""
        if value is None and (self.optional or self.default is None):
            return None
        bad = ConfigError(f"parameter ~{self.name}: {value!r} is not allowed (allowed: {self.allowed()})")
        if self.kind in ("float", "int"):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise bad
            if self.kind == "int" and not float(value).is_integer():
                raise bad
            v = float(value)
            if not math.isfinite(v):
                raise bad
            if self.low is not None and (v < self.low or (self.low_open and v == self.low)):
                raise bad
            if self.high is not None and v > self.high:
                raise bad
            return int(v) if self.kind == "int" else v
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise bad
            return value
        if self.kind == "choice":
            if value not in self.choices:
                raise bad
            return str(value)
        if self.kind == "floats":
            ok = isinstance(value, (list, tuple)) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value
            )
            if not ok or (self.sizes and len(value) not in self.sizes):
                raise bad
            return [float(v) for v in value]
        if self.kind == "strs":
            if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
                raise bad
            return [str(v) for v in value]
        if not isinstance(value, str):
            raise bad
        return value


def read_params(
    get: Getter, params: Sequence[Param], overrides: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """Read and check every parameter.

    Args:
        get: ``get(name, default)`` (``rospy.get_param("~" + name, default)`` in a node).
        params: the parameters.
        overrides: values that replace ``default`` when the parameter is not set (e.g.
            the artifact's frames).

    Raises:
        ConfigError: a value of the wrong type or out of range (one line naming it).
    """
    out: dict[str, Any] = {}
    over = overrides or {}
    for p in params:
        default = over.get(p.name, p.default)
        out[p.name] = p.check(get(p.name, default))
    return out


_LIMIT = "the artifact's own limit (its manifest's `limits`); a value here can only lower it"

SERVE_PARAMS: tuple[Param, ...] = (
    Param("artifact", "str", "", "the skill or task artifact, when it is not given on the command line"),
    Param("trusted_keys", "strs", [], "Ed25519 public keys (.pub): load only an artifact signed by one"),
    Param("rate", "float", 100.0, "control rate (Hz)", low=0.0, high=1000.0, low_open=True),
    Param("base_frame", "str", None, "the robot's base frame (default: the artifact's target frame_id)"),
    Param("ee_frame", "str", None, "the end-effector frame (default: the artifact's child_frame_id)"),
    Param("pose_topic", "str", "", "read the end-effector pose from this PoseStamped topic instead of TF"),
    Param("target_frame", "str", "lieskill_target", "TF frame of the target; '' = always the trained one"),
    Param(
        "target_orientation",
        "choice",
        "frame",
        "'frame': the target frame's pose; 'operator': only its position, z up, x away from the robot",
        choices=("frame", "operator"),
    ),
    Param("target_skill", "int", 0, "a task: the skill whose target the target frame gives", low=0),
    Param(
        "command",
        "choice",
        "twist",
        "what is published: 'twist', 'pose' (waypoints) or 'both'",
        choices=("twist", "pose", "both"),
    ),
    Param(
        "twist_frame",
        "choice",
        "base",
        "cmd_twist in the 'base' frame or the 'body' (end-effector) frame",
        choices=("base", "body"),
    ),
    Param(
        "horizon",
        "float",
        None,
        "waypoints are the pose at t + horizon (s; default: one control period)",
        low=0.0,
        high=1.0,
        low_open=True,
    ),
    Param(
        "tolerance",
        "float",
        None,
        "converged within this ‖Log‖ of the target (m and rad; default: a task's last switch tolerance, "
        "else 0.01)",
        low=0.0,
        low_open=True,
    ),
    Param("hold", "bool", True, "keep servoing at the target after converging (a push is then corrected)"),
    Param("autostart", "bool", False, "start at once, without waiting for ~start"),
    Param(
        "max_linear_velocity",
        "float",
        None,
        f"‖v‖ limit (m/s; default: {_LIMIT})",
        low=0.0,
        low_open=True,
        optional=True,
    ),
    Param(
        "max_angular_velocity",
        "float",
        None,
        f"‖ω‖ limit (rad/s; default: {_LIMIT})",
        low=0.0,
        low_open=True,
        optional=True,
    ),
    Param(
        "max_gripper_velocity",
        "float",
        None,
        f"gripper rate limit (units/s; default: {_LIMIT})",
        low=0.0,
        low_open=True,
        optional=True,
    ),
    Param(
        "max_linear_acceleration",
        "float",
        2.0,
        "‖Δv‖/Δt limit of successive commands (m/s²)",
        low=0.0,
        low_open=True,
        optional=True,
    ),
    Param(
        "max_angular_acceleration",
        "float",
        6.0,
        "‖Δω‖/Δt limit of successive commands (rad/s²)",
        low=0.0,
        low_open=True,
        optional=True,
    ),
    Param(
        "max_gripper_acceleration",
        "float",
        None,
        "gripper rate change limit (units/s²; default: none)",
        low=0.0,
        low_open=True,
        optional=True,
    ),
    Param(
        "tf_timeout",
        "float",
        0.1,
        "stop when the end-effector pose is older than this (s)",
        low=0.0,
        high=10.0,
        low_open=True,
    ),
    Param(
        "jump_linear",
        "float",
        0.05,
        "stop when the pose moves more than this (m) between two samples beyond what the speed limit allows",
        low=0.0,
        low_open=True,
    ),
    Param("jump_angular", "float", 0.35, "the same for the rotation (rad)", low=0.0, low_open=True),
    Param(
        "gripper_start",
        "floats",
        None,
        "SE3×R skills without a gripper_state topic: the gripper values at the start "
        "(default: the first skill's target)",
    ),
    Param(
        "status_rate",
        "float",
        10.0,
        "~status while running (Hz; also on every change)",
        low=0.0,
        high=1000.0,
        low_open=True,
    ),
)

FAKE_ROBOT_PARAMS: tuple[Param, ...] = (
    Param("base_frame", "str", "world", "the base frame of the broadcast TF"),
    Param("ee_frame", "str", "end_effector", "the end-effector frame of the broadcast TF"),
    Param("rate", "float", 200.0, "simulation and TF rate (Hz)", low=0.0, high=2000.0, low_open=True),
    Param("start", "floats", [0.6, 0.0, 0.4, 0.0, 0.0, 0.0, 1.0], "start pose x,y,z,qx,qy,qz,qw", sizes=(7,)),
    Param("gripper_start", "floats", [], "start gripper values"),
    Param(
        "command_timeout",
        "float",
        0.1,
        "stop when no twist arrived for this long (s), as a driver does",
        low=0.0,
        low_open=True,
    ),
    Param(
        "push_after",
        "float",
        None,
        "push once, this long (s) after the first moving command",
        low=0.0,
        optional=True,
    ),
    Param(
        "push_offset",
        "floats",
        [0.05, 0.0, 0.0],
        "the push: a displacement x,y,z (m, base frame)",
        sizes=(3,),
    ),
    Param(
        "push_duration",
        "float",
        0.2,
        "a push's displacement is spread over this long (s; 0: a jump)",
        low=0.0,
    ),
)
