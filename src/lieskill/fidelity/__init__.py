"""lieskill.fidelity: how far a skill's motion is from its demos, against the demos' own spread.

DESIGN "Fidelity" in plain NumPy, with nothing of lieskill below it, so that the report,
model selection during training, the benchmarks and the tests share one definition:

- :mod:`lieskill.fidelity.metrics`: the per-demo distances (RMSE, DTW per sample, discrete
  Fréchet, end error, geodesic quaternion angle) and the limit-cycle figures, with the
  names ``metrics.json`` uses.
- :mod:`lieskill.fidelity.judge`: each figure against the demos' leave-one-out spread
  (:class:`~lieskill.fidelity.judge.Comparison`, :class:`~lieskill.fidelity.judge.Thresholds`,
  :func:`~lieskill.fidelity.judge.judge_paths`).
- :mod:`lieskill.fidelity.cycles`: the limit-cycle comparisons (period, radius, plane,
  one cycle's phase-free shape, the centre inside the demonstrated loop).
- :mod:`lieskill.fidelity.workspace`: the stability check's workspace box and when a start
  has arrived (the report's check and model selection's).
"""
