"""The train stage's output folder (``skills/<name>/``): its file names, in one place.

Everything that reads a trained skill (the report, the package stage, ``lieskill
verify``, ``lieskill report``) finds the files through :class:`TrainedSkillDir`;
:func:`~lieskill.stages.train.load_trained` reads the field back.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

__all__ = ["TrainedSkillDir"]


@dataclass(frozen=True)
class TrainedSkillDir:
    """A trained skill's folder and the paths of its files.

    Attributes:
        root: the folder (``WORKSPACE/skills/<name>`` or a training's ``--out``).
    """

    MODEL: ClassVar[str] = "model.safetensors"
    SPEC: ClassVar[str] = "field_spec.json"
    METRICS: ClassVar[str] = "metrics.jsonl"
    SUMMARY: ClassVar[str] = "train_summary.json"
    SELECTION: ClassVar[str] = "selection.json"
    CHECKPOINT: ClassVar[str] = "checkpoint"

    root: Path

    @property
    def model(self) -> Path:
        """The best weights (float32 safetensors)."""
        return self.root / self.MODEL

    @property
    def spec(self) -> Path:
        """The field spec (JSON): layout, normalisation, networks, primitive, constraint."""
        return self.root / self.SPEC

    @property
    def metrics(self) -> Path:
        """One JSON line per epoch: epoch, train_loss, val_loss, lr, seconds."""
        return self.root / self.METRICS

    @property
    def summary(self) -> Path:
        """The run's summary (JSON): best epoch and losses, split, seed, run key, data hash."""
        return self.root / self.SUMMARY

    @property
    def selection(self) -> Path:
        """The model selection's candidates and the chosen one (JSON; with candidates only)."""
        return self.root / self.SELECTION

    @property
    def checkpoint(self) -> Path:
        """An interrupted run's resumable state (a finished run has none)."""
        return self.root / self.CHECKPOINT

    def is_trained(self) -> bool:
        """Whether the folder holds a finished run (its field spec is there)."""
        return self.spec.is_file()
