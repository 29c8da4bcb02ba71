"""Suite-wide settings: one torch/OpenMP thread per test process.

``make test`` runs two xdist workers on two cores. With torch's default (one
OpenMP thread per core) each worker's spinning threads fight the other's, and the
batched rollouts of the stability tests ran 6–13× slower than alone (740 s vs 119 s
for ``tests/skill/test_stability.py`` under ``-n 2``). Tests that check results
across thread counts set the count themselves (``train.threads``, the report's
``EvalSettings.threads``). Subprocesses inherit ``OMP_NUM_THREADS``.

Property tests draw the same examples on every run (hypothesis profile ``repro``,
derandomized): CI reproduces a result or a failure instead of finding a new rounding
case on one run in twenty. ``HYPOTHESIS_PROFILE=explore`` draws new examples each run
(with more of them) to hunt for counterexamples on purpose.
"""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("repro", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, max_examples=200, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repro"))


def pytest_configure(config: pytest.Config) -> None:
    """Pin this process (and its children) to one intra-op thread before any test runs."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(int(os.environ["OMP_NUM_THREADS"]))
