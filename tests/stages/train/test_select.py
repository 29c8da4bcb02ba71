"""Model selection's score: the validation verdict's excess (``lieskill.stages.train.select``)."""

from __future__ import annotations

import math

import pytest

from lieskill.stages.train.select import CandidateScore, verdict_excess


def test_excess_is_zero_within_the_spread_and_adds_logs_beyond() -> None:
    assert verdict_excess({"pos": {"dtw": 0.4, "end": 1.0}, "rot": {"dtw": 0.9}}) == 0.0
    two = verdict_excess({"pos": {"dtw": 2.0, "end": 0.1}, "rot": {"dtw": 4.0}})
    assert two == pytest.approx(math.log(2.0) + math.log(4.0))
    # scale-free: a block's figures count by their ratio, not by the block's unit
    assert verdict_excess({"pos": {"dtw": 8.0}}) == verdict_excess({"rot": {"frechet": 8.0}})


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_excess_of_a_figure_that_is_not_finite_is_infinite(bad: float) -> None:
    assert verdict_excess({"pos": {"dtw": 0.5, "duration": bad}}) == math.inf


def test_selection_keeps_the_candidate_nearest_a_pass_not_the_lowest_dtw() -> None:
    """The door grasp's case: a lower DTW sum that fails end and arrival loses to a whole verdict."""
    path_only = {"pos": {"dtw": 4.5, "frechet": 2.6, "end": 4.3, "duration": 3.2}, "lin": {"dtw": 13.7}}
    timed = {"pos": {"dtw": 5.9, "frechet": 6.3, "end": 0.2, "duration": 1.1}, "lin": {"dtw": 16.0}}
    cands = [
        CandidateScore(0, {}, verdict_excess(path_only), {"pos": 4.5, "lin": 13.7}, dtw_score=18.2),
        CandidateScore(1, {}, verdict_excess(timed), {"pos": 5.9, "lin": 16.0}, dtw_score=21.9),
    ]
    assert min(cands, key=CandidateScore.key).index == 1
    # a tie in the excess (both within the spread) goes to the lower DTW sum, then the index
    a = CandidateScore(0, {}, 0.0, dtw_score=1.5)
    b = CandidateScore(1, {}, 0.0, dtw_score=0.7)
    c = CandidateScore(2, {}, 0.0, dtw_score=math.nan)
    assert [s.index for s in sorted([c, a, b], key=CandidateScore.key)] == [1, 0, 2]
