"""``report.thresholds`` in lieskill.yaml: DESIGN's defaults, the user's say, one clear error."""

from __future__ import annotations

import dataclasses

import pytest

from lieskill.errors import ConfigError
from lieskill.fidelity.judge import Thresholds
from lieskill.schemas.config import ReportThresholds, parse_config


def test_config_defaults_are_the_fidelity_defaults() -> None:
    assert ReportThresholds().model_dump() == dataclasses.asdict(Thresholds())
    assert parse_config({"skills": [{"name": "a"}]}).report.thresholds == ReportThresholds()


def test_the_user_sets_thresholds_and_the_report_uses_them() -> None:
    cfg = parse_config(
        {"skills": [{"name": "a"}], "report": {"thresholds": {"fail": 3.0, "period_fail": 0.2}}}
    )
    th = Thresholds(**cfg.report.thresholds.model_dump())
    assert th.fail == 3.0 and th.period_fail == 0.2 and th.faithful == 1.0


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"faithful": 3.0, "fail": 2.0}, "faithful ≤ fail"),
        ({"period_good": 0.2}, "period_good ≤ period_fail"),
        ({"fail": -1.0}, r"report\.thresholds\.fail"),
        ({"ratio": 1.0}, r"report\.thresholds\.ratio: unknown key"),
    ],
)
def test_bad_thresholds_are_one_clear_config_error(bad: dict[str, float], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_config({"skills": [{"name": "a"}], "report": {"thresholds": bad}})
