"""Functions for Ray workers in the executor tests (a module they import by name)."""

from __future__ import annotations

import os

from lieskill.errors import TrainingError


def threads_and_square(x: int) -> tuple[int, int, str]:
    """The worker's torch threads, x², and the environment variable the test set."""
    import torch

    return torch.get_num_threads(), x * x, os.environ.get("LIESKILL_TEST_MARK", "")


def refuse(x: int) -> int:
    """A task's own error."""
    raise TrainingError(f"item {x}: the loss is not finite")
