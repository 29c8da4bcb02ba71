"""The train stage's output folder (``skills/<name>/``): its file names and its summary, in one place.

Everything that reads a trained skill (the report, the package stage, ``lieskill
verify``, ``lieskill report``) finds the files through :class:`TrainedSkillDir` and
reads the run's summary as a :class:`TrainSummary` (never as a loose dict);
:func:`~lieskill.stages.train.load_trained` reads the field back.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from lieskill import atomic
from lieskill.errors import InputError

__all__ = ["CandidateRecord", "RampRecord", "TrainSummary", "TrainedSkillDir", "summary_text"]


class _Record(BaseModel):
    # files written by other versions may carry keys this one does not know: they are ignored
    model_config = ConfigDict(extra="ignore")


class RampRecord(_Record):
    """The start ramp of a run (``train_summary.json`` ``start_ramp``).

    Attributes:
        tau_s: τ (s) the skill executes with (0: none).
        fitted: whether training fitted it (``model.start_ramp: auto``) or it was given.
        error: the fit's median index-aligned RMS distance at τ (normalised chart units).
        error_without: the same without a ramp.
        grid: every τ tried, with its error.
        why: why no ramp was fitted (limit cycles).
    """

    tau_s: float = 0.0
    fitted: bool = False
    error: float | None = None
    error_without: float | None = None
    grid: list[list[float]] | None = None
    why: str | None = None


class CandidateRecord(_Record):
    """One candidate of model selection (``train_summary.json`` ``candidates``).

    Attributes:
        index: 0 for the base configuration, k for ``train.candidates[k − 1]``.
        overrides: the candidate's overrides of the training configuration.
        score: the figures its validation verdict fails (``select.verdict_score`` of
            ``figures``, plus 1 when ``converged`` < 1; lower is better; older files: the sum
            of ``ratios``).
        ratios: per block, the median ratio of its rollouts' DTW to the demos' spread.
        train_seconds: its training time.
        best_val_loss: its best validation loss (of its own objective).
        figures: per block, every fidelity figure's ratio to the demos' spread (``dtw``,
            ``frechet``, ``end``, ``duration``; empty in older files).
        dtw_score: the sum of ``ratios``, the tie-break (``None`` in older files).
        converged: the share of random workspace starts that converged within twice the
            longest demo (``select.box_convergence``; below 1: one failed figure more in
            ``score``; ``None`` in older files).
    """

    index: int
    overrides: dict[str, float | int | str] = Field(default_factory=dict)
    score: float
    ratios: dict[str, float] = Field(default_factory=dict)
    train_seconds: float = 0.0
    best_val_loss: float = math.nan
    figures: dict[str, dict[str, float]] = Field(default_factory=dict)
    dtw_score: float | None = None
    converged: float | None = None


_ABSENT_WHEN_UNSET = ("train_demos", "val_demos", "selected_candidate", "candidates")


class TrainSummary(_Record):
    """A finished training run (``train_summary.json``), what the report, packaging and verify read.

    Keys a file of an earlier version lacks take the defaults below (unknown: ``None``).

    Attributes:
        skill: the skill's name.
        start_ramp: the run's start ramp.
        best_epoch: the epoch whose weights were kept (best validation loss).
        best_train_loss / best_val_loss: that epoch's losses.
        initial_val_loss: the validation loss before training.
        epochs_run: epochs trained; ``train_seconds``: their wall time.
        stop_reason: ``epochs``, ``plateau`` or ``max_seconds``.
        resumed_from_epoch: the checkpoint's epoch when the run was resumed.
        n_train_demos / n_val_demos / val_is_train: the demo split.
        n_train_samples / n_val_samples / samples_per_epoch: sample counts.
        param_count: trainable parameters.
        seed / run_key / data_sha256 / lieskill_version: what reproduces the run.
        warnings: what the user should know (few demos, target off the cycle centre).
        train_demos / val_demos: the split's demo indices, when recorded.
        selected_candidate / candidates: model selection, when it ran.
    """

    skill: str = ""
    start_ramp: RampRecord = Field(default_factory=RampRecord)
    best_epoch: int = 0
    best_train_loss: float | None = None
    best_val_loss: float | None = None
    initial_val_loss: float | None = None
    epochs_run: int = 0
    train_seconds: float = 0.0
    stop_reason: str | None = None
    resumed_from_epoch: int | None = None
    n_train_demos: int = 0
    n_val_demos: int = 0
    val_is_train: bool = False
    n_train_samples: int = 0
    n_val_samples: int = 0
    samples_per_epoch: int = 0
    param_count: int = 0
    seed: int | None = None
    run_key: str | None = None
    data_sha256: str | None = None
    lieskill_version: str | None = None
    warnings: list[str] = Field(default_factory=list)
    train_demos: list[int] | None = None
    val_demos: list[int] | None = None
    selected_candidate: int | None = None
    candidates: list[CandidateRecord] | None = None

    def to_json(self) -> dict[str, Any]:
        """The file's JSON object, as earlier versions wrote it.

        The keys a run without them never wrote (model selection's, the recorded split,
        the ramp fit's details) are left out when unset; the others are always there
        (``null`` when unknown, e.g. ``resumed_from_epoch``).
        """
        out = self.model_dump(mode="python")
        for key in _ABSENT_WHEN_UNSET:
            if out[key] is None:
                del out[key]
        out["start_ramp"] = {k: v for k, v in out["start_ramp"].items() if v is not None}
        return out

    def headline(self, keys: tuple[str, ...]) -> dict[str, float | int | str | None]:
        """The values of ``keys`` that the run recorded (the artifact's headline metrics)."""
        d = self.to_json()
        return {k: d[k] for k in keys if k in d}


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

    def read_summary(self) -> TrainSummary:
        """The run's :class:`TrainSummary`.

        Raises:
            InputError: the file is missing or not a train summary (naming it and the fix).
        """
        try:
            raw = json.loads(self.summary.read_text())
            return TrainSummary.model_validate(raw)
        except (OSError, ValueError, ValidationError) as exc:
            first = str(exc).splitlines()[0]
            raise InputError(
                f"{self.summary}: cannot read the train summary ({first}); re-run `lieskill train`"
            ) from None

    def write_summary(self, summary: TrainSummary) -> None:
        """Write ``summary`` atomically (temp file, then rename)."""
        atomic.write_text(self.summary, summary_text(summary))

    def is_trained(self) -> bool:
        """Whether the folder holds a finished run (its field spec is there)."""
        return self.spec.is_file()


def summary_text(summary: TrainSummary) -> str:
    """``train_summary.json``'s text: sorted keys, two-space indent."""
    return json.dumps(summary.to_json(), indent=2, sort_keys=True)
