"""A TF tree built from streamed transforms, and the pose of one frame in another.

Each edge ``parent → child`` holds the transform ``T_parent_child`` over time
(static edges hold one). :meth:`TfTree.resolve` finds the path between two
frames (up and down the tree, several hops), interpolates every dynamic edge at
the sample times (lerp for translation, slerp for rotation) and composes the
transforms. The sample times are the stamps of the path's densest dynamic edge
inside the interval that every dynamic edge covers.
"""

from __future__ import annotations

import array
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import torch
from numpy.typing import NDArray

from lieskill.errors import DataError, IngestError
from lieskill.lie.quaternion import quat_conjugate, quat_multiply, quat_rotate, quat_slerp

__all__ = ["TfTree", "normalise_frame"]


def normalise_frame(name: str) -> str:
    """Frame name without the leading ``/`` that ROS1 tf sometimes carries."""
    return name.strip().lstrip("/")


@dataclass
class _Edge:
    static: bool
    t: array.array[int] = field(default_factory=lambda: array.array("q"))
    v: array.array[float] = field(default_factory=lambda: array.array("d"))
    rows: array.array[int] = field(default_factory=lambda: array.array("q"))


@dataclass
class _EdgeData:
    t: NDArray[np.int64]
    v: NDArray[np.float64]  # (N, 7) translation + xyzw
    rows: NDArray[np.int64]
    static: bool


class TfTree:
    """Collects transforms while a source is streamed; resolves frame pairs afterwards.

    Args:
        source: Name of the source (for messages).
        quat_tolerance: Largest accepted deviation of a rotation's norm from 1.
    """

    def __init__(self, source: str, quat_tolerance: float = 1e-2) -> None:
        self.source = source
        self.quat_tolerance = quat_tolerance
        self._edges: dict[tuple[str, str], _Edge] = {}
        self._parent: dict[str, str] = {}
        self.conflicts: list[str] = []

    def add(
        self,
        parent: str,
        child: str,
        t_ns: int,
        values: tuple[float, float, float, float, float, float, float],
        *,
        static: bool,
        row: int,
    ) -> None:
        """Record ``T_parent_child`` (translation xyz, rotation xyzw) at ``t_ns``."""
        parent, child = normalise_frame(parent), normalise_frame(child)
        key = (parent, child)
        edge = self._edges.get(key)
        if edge is None:
            known = self._parent.get(child)
            if known is not None and known != parent:
                self.conflicts.append(f"{child!r} has parents {known!r} and {parent!r}")
                return
            edge = self._edges[key] = _Edge(static=static)
            self._parent[child] = parent
        edge.static = edge.static and static
        edge.t.append(t_ns)
        edge.v.extend(values)
        edge.rows.append(row)

    def mark_single_sample_edges_static(self) -> None:
        """Treat edges that were published once as static (foxglove has no tf_static)."""
        for edge in self._edges.values():
            if len(edge.t) == 1:
                edge.static = True

    @property
    def frames(self) -> list[str]:
        """All frame names, sorted."""
        names = {p for p, _ in self._edges} | {c for _, c in self._edges}
        return sorted(names)

    def edges(self) -> list[tuple[str, str, int, bool]]:
        """``(parent, child, sample count, static)`` of every edge, sorted."""
        return sorted((p, c, len(e.t), e.static) for (p, c), e in self._edges.items())

    def root_of(self, frame: str) -> str:
        """The root of the tree holding ``frame``."""
        seen = {frame}
        while frame in self._parent:
            frame = self._parent[frame]
            if frame in seen:
                break
            seen.add(frame)
        return frame

    def tree_lines(self) -> list[str]:
        """An indented text rendering of the forest, static edges marked."""
        children: dict[str, list[str]] = {}
        for p, c in self._edges:
            children.setdefault(p, []).append(c)
        roots = sorted({p for p, _ in self._edges} - set(self._parent))
        lines: list[str] = []

        def walk(node: str, depth: int) -> None:
            for c in sorted(children.get(node, [])):
                e = self._edges[(node, c)]
                kind = "static" if e.static else f"{len(e.t)} transforms"
                lines.append(f"{'  ' * depth}└─ {c}  ({kind})")
                if depth < 64:
                    walk(c, depth + 1)

        for r in roots:
            lines.append(r)
            walk(r, 1)
        return lines

    def _path(self, parent: str, child: str) -> list[tuple[str, str, bool]]:
        """Edges ``(a, b, forward)`` from parent to child; forward means stored as a→b."""
        adj: dict[str, list[tuple[str, str, str, bool]]] = {}
        for p, c in self._edges:
            adj.setdefault(p, []).append((c, p, c, True))
            adj.setdefault(c, []).append((p, p, c, False))
        prev: dict[str, tuple[str, tuple[str, str, bool]]] = {}
        queue = deque([parent])
        seen = {parent}
        while queue:
            node = queue.popleft()
            if node == child:
                break
            for nxt, p, c, fwd in adj.get(node, []):
                if nxt not in seen:
                    seen.add(nxt)
                    prev[nxt] = (node, (p, c, fwd))
                    queue.append(nxt)
        if child not in seen:
            ra, rb = self.root_of(parent), self.root_of(child)
            raise IngestError(
                f"{self.source}: no TF path from {parent!r} to {child!r}: {parent!r} is in the "
                f"tree rooted at {ra!r}, {child!r} in the tree rooted at {rb!r}; the link "
                f"between {ra!r} and {rb!r} is missing (was /tf_static recorded?)"
            )
        path: list[tuple[str, str, bool]] = []
        node = child
        while node != parent:
            node, edge = prev[node]
            path.append(edge)
        return path[::-1]

    def _edge_data(self, key: tuple[str, str]) -> _EdgeData:
        e = self._edges[key]
        t = np.array(e.t, dtype=np.int64)
        v = np.array(e.v, dtype=np.float64).reshape(-1, 7)
        rows = np.array(e.rows, dtype=np.int64)
        name = f"{self.source}: transform {key[0]}->{key[1]}"
        finite = np.isfinite(v).all(axis=1)
        if not finite.all():
            i = int(np.argmin(finite))
            raise DataError(f"{name}: message {int(rows[i])}: NaN or infinite values")
        norms = np.linalg.norm(v[:, 3:], axis=1)
        bad = np.flatnonzero(np.abs(norms - 1) > self.quat_tolerance)
        if bad.size:
            i = int(bad[0])
            raise DataError(f"{name}: message {int(rows[i])}: rotation norm {norms[i]:.6g} is not 1")
        v[:, 3:] /= norms[:, None]
        order = np.argsort(t, kind="stable")
        t, v, rows = t[order], v[order], rows[order]
        keep = np.concatenate([[True], t[1:] != t[:-1]])
        return _EdgeData(t[keep], v[keep], rows[keep], e.static)

    def resolve(
        self, parent: str, child: str
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64], list[str]]:
        """The pose of ``child`` in ``parent`` over time.

        Args:
            parent: Reference frame.
            child: Frame whose pose is wanted.

        Returns:
            ``(t_ns (N,), poses (N, 7), rows (N,), notes)``; ``rows`` are message
            numbers of the densest dynamic edge, ``notes`` describe dropped samples.

        Raises:
            IngestError: A frame is unknown, there is no path (the message names
                the two trees whose link is missing) or the path is all static.
        """
        parent, child = normalise_frame(parent), normalise_frame(child)
        frames = self.frames
        if not frames:
            raise IngestError(f"{self.source}: holds no TF transforms (no /tf or /tf_static)")
        for f in (parent, child):
            if f not in frames:
                raise IngestError(
                    f"{self.source}: frame {f!r} is not in the TF tree; frames: {', '.join(frames)}"
                )
        if parent == child:
            raise IngestError(f"{self.source}: --frame needs two different frames")
        path = self._path(parent, child)
        data = {(p, c): self._edge_data((p, c)) for p, c, _ in path}
        dynamic = [k for k, d in data.items() if not d.static]
        if not dynamic:
            raise IngestError(
                f"{self.source}: every link from {parent!r} to {child!r} is static; "
                "there is no motion to ingest"
            )
        ref = max(dynamic, key=lambda k: data[k].t.size)
        lo = max(int(data[k].t[0]) for k in dynamic)
        hi = min(int(data[k].t[-1]) for k in dynamic)
        rd = data[ref]
        keep = (rd.t >= lo) & (rd.t <= hi)
        notes = []
        if (~keep).any():
            notes.append(
                f"dropped {int((~keep).sum())} samples outside the time span covered by every "
                "dynamic transform on the path"
            )
        times, rows = rd.t[keep], rd.rows[keep]
        if times.size == 0:
            raise IngestError(
                f"{self.source}: the dynamic transforms from {parent!r} to {child!r} never overlap in time"
            )
        pos = torch.zeros((times.size, 3), dtype=torch.float64)
        rot = torch.zeros((times.size, 4), dtype=torch.float64)
        rot[:, 3] = 1.0
        for p, c, fwd in path:
            tr, q = _sample(data[(p, c)], times)
            if not fwd:  # T_c_p = T_p_c^{-1}
                q = quat_conjugate(q)
                tr = -quat_rotate(q, tr)
            pos = pos + quat_rotate(rot, tr)
            rot = quat_multiply(rot, q)
        poses = torch.cat([pos, rot], dim=-1).numpy()
        return times, poses, rows, notes


def _sample(edge: _EdgeData, times: NDArray[np.int64]) -> tuple[torch.Tensor, torch.Tensor]:
    """Translation and rotation of an edge at ``times`` (constant if static)."""
    v = edge.v
    if edge.static or v.shape[0] == 1:
        out = np.repeat(v[-1:], times.size, axis=0)
        return torch.from_numpy(out[:, :3].copy()), torch.from_numpy(out[:, 3:].copy())
    idx = np.clip(np.searchsorted(edge.t, times, side="right") - 1, 0, edge.t.size - 2)
    t0, t1 = edge.t[idx], edge.t[idx + 1]
    w = np.clip((times - t0) / (t1 - t0).astype(np.float64), 0.0, 1.0)
    a, b = v[idx], v[idx + 1]
    tr = a[:, :3] + w[:, None] * (b[:, :3] - a[:, :3])
    q = quat_slerp(torch.from_numpy(a[:, 3:]), torch.from_numpy(b[:, 3:]), torch.from_numpy(w))
    exact = torch.from_numpy(w == 0.0)
    q = torch.where(exact[:, None], torch.from_numpy(a[:, 3:]), q)
    return torch.from_numpy(tr), q
