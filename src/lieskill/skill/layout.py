"""Block layout of chart coordinates: which tangent dims are positions, rotations or extras.

The flow constraint (thesis eq. 4.4–4.5) and the normalisation act blockwise, so
every model needs to know how its chart vector ``ŷ ∈ R^m`` splits:

- ``pos``: Cartesian positions (SE3's translation part, or all of Rⁿ), metres;
- ``rot``: a rotation vector ω (SO3, SE3's rotation part), radians, first cover ‖ω‖ < π;
- ``lin``: extra Euclidean dimensions such as a gripper opening (SE3 × Rᵏ).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from lieskill.errors import ModelError

BlockKind = Literal["pos", "rot", "lin"]

__all__ = ["Block", "BlockKind", "ChartLayout", "layout_for_group"]


@dataclass(frozen=True)
class Block:
    """A contiguous run of chart dimensions of one kind."""

    kind: BlockKind
    start: int
    size: int

    @property
    def stop(self) -> int:
        """One past the last index of the block."""
        return self.start + self.size

    @property
    def slice(self) -> slice:
        """The block's index range as a slice."""
        return slice(self.start, self.stop)


@dataclass(frozen=True)
class ChartLayout:
    """The ordered blocks of a chart vector; they tile ``0..dim`` without gaps."""

    blocks: tuple[Block, ...]

    def __post_init__(self) -> None:
        pos = 0
        for b in self.blocks:
            if b.start != pos or b.size <= 0:
                raise ModelError(f"chart layout blocks must tile the chart without gaps: {self.blocks}")
            if b.kind == "rot" and b.size != 3:
                raise ModelError(f"a rotation block has 3 dims, got {b.size}")
            pos = b.stop

    @property
    def dim(self) -> int:
        """Total chart dimension m."""
        return self.blocks[-1].stop if self.blocks else 0

    @classmethod
    def from_kinds(cls, kinds: list[tuple[BlockKind, int]]) -> ChartLayout:
        """Build a layout from ``[(kind, size), ...]`` in chart order."""
        blocks, start = [], 0
        for kind, size in kinds:
            blocks.append(Block(kind, start, size))
            start += size
        return cls(tuple(blocks))

    def to_list(self) -> list[list[object]]:
        """Serialisable form ``[[kind, size], ...]`` (inverse of :meth:`from_kinds`)."""
        return [[b.kind, b.size] for b in self.blocks]

    def first(self, kind: BlockKind) -> Block | None:
        """The first block of a kind, or ``None``."""
        return next((b for b in self.blocks if b.kind == kind), None)

    def dims(self, kind: BlockKind) -> list[int]:
        """The chart coordinates of every block of a kind, in chart order."""
        return [b.start + k for b in self.blocks if b.kind == kind for k in range(b.size)]


def layout_for_group(group: object) -> ChartLayout:
    """The chart layout of a :mod:`lieskill.lie` group.

    Rⁿ → ``[pos n]`` (a stand-alone Rⁿ is a position space, e.g. LASA's R²);
    SO3 → ``[rot 3]``; SE3 → ``[pos 3, rot 3]``; a product group concatenates its
    factors, Rᵏ factors after the first becoming ``lin`` blocks (gripper dims).
    """
    from lieskill.lie import SE3, SO3, ProductGroup, Rn

    def one(g: object, first: bool) -> list[tuple[BlockKind, int]]:
        if isinstance(g, SE3):
            return [("pos", 3), ("rot", 3)]
        if isinstance(g, SO3):
            return [("rot", 3)]
        if isinstance(g, Rn):
            return [("pos" if first else "lin", g.dim)]
        raise ModelError(f"no chart layout for group {g!r}")

    if isinstance(group, ProductGroup):
        kinds: list[tuple[BlockKind, int]] = []
        for i, f in enumerate(group.factors):
            kinds += one(f, i == 0)
        return ChartLayout.from_kinds(kinds)
    return ChartLayout.from_kinds(one(group, True))
