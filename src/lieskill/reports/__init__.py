"""lieskill.reports: metrics, figures, HTML pages and rerun recordings of trained skills (issue 4).

Entry points (imported lazily, so that ``import lieskill.reports`` stays cheap):

- :func:`report_skill` (``lieskill.reports.report``): one skill's ``index.html``, PNGs,
  ``metrics.json`` and ``rollouts.rrd``, written atomically; returns the report as a
  :class:`~lieskill.stages.reported.SkillReport` (the folder: ``SkillReportDir``).
- :func:`report_task`: a task's index page linking its skills, with the timeline.

The metric definitions are in :mod:`lieskill.fidelity.metrics`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["report_skill", "report_task"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from lieskill.reports import report

        return getattr(report, name)
    raise AttributeError(f"module 'lieskill.reports' has no attribute {name!r}")
