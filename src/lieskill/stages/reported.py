"""The report stage's output folder (``reports/<skill>/``): its file names and its report, in one place.

Everything that reads a skill's report (packaging's headline metrics, a task's index,
``lieskill report``, the pipeline, ``lieskill sweep``) finds its files through
:class:`SkillReportDir` and reads ``metrics.json`` as a :class:`SkillReport` (never as a
loose dict); :func:`~lieskill.reports.report.report_skill` writes it and returns the
same :class:`SkillReport`. :class:`TaskReportDir` names the files of a task's index.

The module sits with the stages (not in :mod:`lieskill.reports`) so that the package
stage, which may not import the reports (see ``tests/test_layering.py``), reads a
report folder through it too.

``metrics.json`` keeps its layout (other tools read it): the keys every version of the
report wrote (``skill``, ``group``, ``chart``, ``primitive``, ``n_demos``, ``verdict``
with ``ok``, ``text``, ``failures`` and ``warnings``, ``metrics``, ``files``) are
required; those added later (the verdict's ``status``, ``stable`` and ``faithful``,
issue 12) are filled or left unknown when a file of an earlier version lacks them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import BaseModel, ConfigDict, PrivateAttr, ValidationError, field_validator, model_validator

from lieskill import atomic
from lieskill.errors import InputError
from lieskill.fidelity.judge import Status

__all__ = [
    "ReportFiles",
    "Scalar",
    "SkillReport",
    "SkillReportDir",
    "TaskReportDir",
    "VerdictRecord",
    "VerdictStatus",
    "parse_report",
    "report_text",
]

Scalar = float | int | str | bool | None
"""A headline metric's value (``metrics.json`` ``metrics``)."""

VerdictStatus = Literal["PASS", "WARN", "FAIL"]
"""A skill's verdict in one word: stable and faithful, stable with a borderline figure, or failed."""

_SCALARS = (bool, int, float, str)


class _Record(BaseModel):
    # files written by other versions may carry keys this one does not know: they are ignored
    model_config = ConfigDict(extra="ignore")


class VerdictRecord(_Record):
    """The judgement of a skill (``metrics.json`` ``verdict``; issue 12).

    Attributes:
        ok: no failure (stable from every tested start, det J > 0, every fidelity figure
            within ``Thresholds.fail`` × the demos' spread).
        status: ``PASS``, ``WARN`` (stable, a borderline figure) or ``FAIL``; a file of an
            earlier version, without it, reads ``PASS`` when ``ok`` and ``FAIL`` otherwise.
        stable: the stability judgement alone (``None``: a file of an earlier version).
        faithful: the fidelity judgement alone, ``good``, ``warn`` or ``fail`` (``None``:
            a file of an earlier version).
        text: the verdict in plain language.
        failures: what failed.
        warnings: what a reviewer should look at.
    """

    ok: bool
    status: VerdictStatus
    stable: bool | None = None
    faithful: Status | None = None
    text: str
    failures: list[str]
    warnings: list[str]

    @model_validator(mode="before")
    @classmethod
    def _status_of_earlier_files(cls, data: Any) -> Any:
        if isinstance(data, dict) and "status" not in data and isinstance(data.get("ok"), bool):
            return {**data, "status": "PASS" if data["ok"] else "FAIL"}
        return data

    def to_json(self) -> dict[str, Any]:
        """The ``verdict`` section as the report writes it (every key, in its order)."""
        return self.model_dump(mode="json")


class ReportFiles(_Record):
    """The files of a report folder, relative to it (``metrics.json`` ``files``).

    Attributes:
        html: the page (``index.html``).
        metrics: this document (``metrics.json``).
        rerun: the rerun recording (``None``: it could not be written).
        figures: the PNG figures, in the page's order.
        sim: the simulated arm's document (``report.sim`` only).
    """

    html: str
    metrics: str
    rerun: str | None
    figures: list[str]
    sim: str | None = None

    def to_json(self) -> dict[str, Any]:
        """The ``files`` section as the report writes it (``sim`` only when there is one)."""
        out = self.model_dump(mode="json")
        if out["sim"] is None:
            del out["sim"]
        return out


class SkillReport(_Record):
    """A skill's report (``metrics.json``): the verdict, the headline metrics and every other section.

    Build one with :meth:`from_document` (the report stage) or read one with
    :meth:`SkillReportDir.read`; :attr:`document` is the whole JSON object, for the
    sections that have no type here (fidelity figures, per demo, checks, settings,
    split, configuration, provenance).

    Attributes:
        skill: the skill's name.
        group: its Lie group (``se3``, ``se3xr1``, ``so3``, ``r2``, …).
        chart: its SE(3) chart (``decoupled`` or ``se3``).
        primitive: its latent primitive (``linear``, ``tanh``, ``cycle``, …).
        n_demos: the demonstrations it was judged on.
        verdict: the judgement.
        metrics: the flat headline metrics (``metrics.json`` ``metrics``, repeated at its
            top level): scalars only; a value of another kind, from a later version, is
            left out.
        files: the files written into the folder.
    """

    skill: str
    group: str
    chart: str | None
    primitive: str | None
    n_demos: int
    verdict: VerdictRecord
    metrics: dict[str, Scalar]
    files: ReportFiles
    _document: dict[str, Any] = PrivateAttr(default_factory=dict)

    @field_validator("metrics", mode="before")
    @classmethod
    def _scalars_only(cls, value: Any) -> Any:
        if isinstance(value, dict):
            return {k: v for k, v in value.items() if v is None or isinstance(v, _SCALARS)}
        return value

    @classmethod
    def from_document(cls, document: Mapping[str, Any]) -> SkillReport:
        """The report of a ``metrics.json`` object (JSON-safe: no NaN, no NumPy values).

        Raises:
            pydantic.ValidationError: a key every version wrote is missing or of the wrong type.
        """
        report = cls.model_validate(document)
        report._document = dict(document)
        return report

    @property
    def document(self) -> dict[str, Any]:
        """The whole ``metrics.json`` object, every key in the file's order."""
        return self._document


def report_text(report: SkillReport) -> str:
    """``metrics.json``'s text: the document's key order, two-space indent, no NaN."""
    return json.dumps(report.document, indent=2, sort_keys=False, allow_nan=False)


def parse_report(text: str | bytes, where: Path | str) -> SkillReport:
    """The :class:`SkillReport` of a ``metrics.json`` text (a file's, or a bundled copy's).

    Args:
        text: the file's content.
        where: the file, for the message.

    Raises:
        InputError: the text is not a report (naming ``where``, the bad key and the fix).
    """
    try:
        raw = json.loads(text)
        if not isinstance(raw, dict):
            raise ValueError(f"a JSON {type(raw).__name__}, not an object")
        return SkillReport.from_document(raw)
    except ValueError as exc:  # JSON errors and pydantic's ValidationError are ValueErrors
        raise InputError(
            f"{where}: cannot read the report ({_reason(exc)}); re-run `lieskill report`"
        ) from None


def _reason(exc: Exception) -> str:
    """One line on why a file is not a report: the first bad key, or the parser's first line."""
    if isinstance(exc, ValidationError):
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "the document"
        return f"{where}: {err['msg']}"
    if isinstance(exc, FileNotFoundError):
        return "no such file"
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


@dataclass(frozen=True)
class SkillReportDir:
    """A skill's report folder and the paths of its files.

    Attributes:
        root: the folder (``WORKSPACE/reports/<skill>``, a sweep trial's ``report`` or a
            ``lieskill report --out``).
    """

    METRICS: ClassVar[str] = "metrics.json"
    HTML: ClassVar[str] = "index.html"
    RERUN: ClassVar[str] = "rollouts.rrd"
    SIM: ClassVar[str] = "sim"
    SIM_DOC: ClassVar[str] = "sim/sim.json"

    root: Path

    @property
    def metrics(self) -> Path:
        """The report as JSON (:class:`SkillReport`)."""
        return self.root / self.METRICS

    @property
    def html(self) -> Path:
        """The self-contained page (figures embedded)."""
        return self.root / self.HTML

    @property
    def rerun(self) -> Path:
        """The rerun recording of the rollouts."""
        return self.root / self.RERUN

    @property
    def sim(self) -> Path:
        """The simulated arm's folder (``report.sim`` only)."""
        return self.root / self.SIM

    def figure(self, name: str) -> Path:
        """A figure of :attr:`ReportFiles.figures`."""
        return self.root / name

    def read(self) -> SkillReport:
        """The folder's :class:`SkillReport`.

        Raises:
            InputError: ``metrics.json`` is missing or not a report (naming it, the bad key and the fix).
        """
        try:
            text = self.metrics.read_bytes()
        except OSError as exc:
            raise InputError(
                f"{self.metrics}: cannot read the report ({_reason(exc)}); re-run `lieskill report`"
            ) from None
        return parse_report(text, self.metrics)

    def write(self, report: SkillReport) -> None:
        """Write ``metrics.json`` atomically (temp file, then rename)."""
        atomic.write_text(self.metrics, report_text(report))

    def is_reported(self) -> bool:
        """Whether the folder holds a report (its ``metrics.json`` is there)."""
        return self.metrics.is_file()


@dataclass(frozen=True)
class TaskReportDir:
    """A task's report folder (``reports/task-<name>/``): its index page linking its skills' reports.

    Attributes:
        root: the folder.
    """

    HTML: ClassVar[str] = SkillReportDir.HTML
    TIMELINE: ClassVar[str] = "timeline.png"
    SIM: ClassVar[str] = SkillReportDir.SIM

    root: Path

    @property
    def html(self) -> Path:
        """The index page (the skills' verdicts, the timeline, the simulated arm)."""
        return self.root / self.HTML

    @property
    def timeline(self) -> Path:
        """The task timeline figure (every demo's skill segments, gripper signal and events)."""
        return self.root / self.TIMELINE

    @property
    def sim(self) -> Path:
        """The simulated arm's folder (``report.sim`` only)."""
        return self.root / self.SIM
