"""Training data of one skill, as the segment stage writes it and the train stage reads it.

On disk a skill's data is a folder with ``data.safetensors`` (the arrays, no
pickle) and ``meta.json`` (everything else). Chart coordinates are those of
the skill's group and chart at the skill's target x_H (DESIGN "The method" 1).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from safetensors.numpy import load_file, save_file

from lieskill.errors import InputError

__all__ = ["SkillData"]

_ARRAYS = ("states", "velocities", "poses", "gripper", "demo_index", "frame_index")


@dataclass
class SkillData:
    """One skill's training pairs and the demonstrations they came from.

    Attributes:
        name: skill name.
        group: group spec name (``"se3"``, ``"se3xr1"``, ``"so3"``, ``"r2"``, ...).
        chart: SE3 chart (``"decoupled"`` or ``"se3"``).
        target: x_H in the group's storage layout (rep_dim,).
        states: (N, m) chart coordinates ŷ of every sample.
        velocities: (N, m) chart velocities ẏ̂ (Savitzky–Golay, per second).
        poses: (N, 7) the samples' poses [x, y, z, qx, qy, qz, qw].
        gripper: (N, k) gripper values (k may be 0).
        demo_index: (N,) index into ``demo_names`` of each sample.
        frame_index: (N,) frame of each sample within its source demo.
        demo_names: the demos (segments) in order.
        dt: sample period (s).
        extra: free-form metadata (segment cuts, source hashes, conflicts found).
    """

    name: str
    group: str
    chart: str
    target: NDArray[np.float64]
    states: NDArray[np.float64]
    velocities: NDArray[np.float64]
    poses: NDArray[np.float64]
    gripper: NDArray[np.float64]
    demo_index: NDArray[np.int64]
    frame_index: NDArray[np.int64]
    demo_names: list[str]
    dt: float
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_demos(
        cls,
        name: str,
        group: str,
        target: NDArray[np.float64],
        states: list[NDArray[np.float64]],
        velocities: list[NDArray[np.float64]],
        dt: float,
        *,
        chart: str = "decoupled",
        poses: list[NDArray[np.float64]] | None = None,
        gripper: list[NDArray[np.float64]] | None = None,
        demo_names: list[str] | None = None,
    ) -> SkillData:
        """Concatenate per-demo arrays (each (T_d, ·)) and index them by demo and frame.

        Missing ``poses`` become zeros (N, 7) and missing ``gripper`` an empty (N, 0).
        """
        lengths = [len(s) for s in states]
        n = sum(lengths)
        return cls(
            name=name,
            group=group,
            chart=chart,
            target=np.asarray(target, dtype=np.float64),
            states=np.concatenate(states),
            velocities=np.concatenate(velocities),
            poses=np.concatenate(poses) if poses is not None else np.zeros((n, 7)),
            gripper=np.concatenate(gripper) if gripper is not None else np.zeros((n, 0)),
            demo_index=np.concatenate([np.full(k, d, dtype=np.int64) for d, k in enumerate(lengths)]),
            frame_index=np.concatenate([np.arange(k, dtype=np.int64) for k in lengths]),
            demo_names=demo_names or [f"demo_{d}" for d in range(len(states))],
            dt=dt,
        )

    def demo_slices(self) -> list[NDArray[np.int64]]:
        """Sample indices of each demo, in time order."""
        return [np.flatnonzero(self.demo_index == i) for i in range(len(self.demo_names))]

    def fingerprint(self) -> str:
        """sha256 of the arrays and metadata training reads (recorded by training as ``data_sha256``)."""
        h = hashlib.sha256()
        for a in (self.states, self.velocities, self.demo_index, self.target):
            arr = np.ascontiguousarray(a)
            h.update(f"{arr.dtype}{arr.shape}".encode())
            h.update(arr.tobytes())
        h.update(json.dumps([self.name, self.group, self.chart, self.demo_names]).encode())
        return h.hexdigest()

    def save(self, folder: Path) -> None:
        """Write ``data.safetensors`` and ``meta.json`` into ``folder`` (created)."""
        folder.mkdir(parents=True, exist_ok=True)
        arrays = {k: np.ascontiguousarray(getattr(self, k)) for k in _ARRAYS}
        arrays["target"] = np.ascontiguousarray(self.target)
        save_file(arrays, str(folder / "data.safetensors"))
        meta = {
            "name": self.name,
            "group": self.group,
            "chart": self.chart,
            "demo_names": self.demo_names,
            "dt": self.dt,
            "extra": self.extra,
        }
        (folder / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True))

    @classmethod
    def load(cls, folder: Path) -> SkillData:
        """Read a folder written by :meth:`save`."""
        try:
            arrays = load_file(str(folder / "data.safetensors"))
            meta = json.loads((folder / "meta.json").read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"{folder}: cannot read skill data ({exc}); re-run `lieskill segment`") from exc
        return cls(
            name=meta["name"],
            group=meta["group"],
            chart=meta["chart"],
            target=arrays["target"],
            states=arrays["states"],
            velocities=arrays["velocities"],
            poses=arrays["poses"],
            gripper=arrays["gripper"],
            demo_index=arrays["demo_index"].astype(np.int64),
            frame_index=arrays["frame_index"].astype(np.int64),
            demo_names=list(meta["demo_names"]),
            dt=float(meta["dt"]),
            extra=dict(meta.get("extra", {})),
        )
