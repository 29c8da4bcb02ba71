"""A torch intra-op thread count for a block of work, restored afterwards."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch

__all__ = ["torch_threads"]


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the block with ``n`` torch threads and restore the previous count, also on an exception.

    The same thread count wherever a computation runs (a local process, a Ray worker)
    makes its float reductions split the same way, hence bit-equal results.
    """
    prev = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(prev)
