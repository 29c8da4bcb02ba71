"""Velocity-query latency of the stable vector field, next to its matrix-product floor.

Prints µs per single-state query (Jacobian solve included, one thread) and
batched throughput (states/s, batch 1000) for the thesis swipe configuration
(SE3, 6-D, ψ 2×512, K = 5) and the door configuration (SE3 × R, 7-D), each with
the poly and the lieflows constraint, and, timed in the same run with the same
library, the floor: the bare matrix products that query needs (each of the K
steps multiplies [value | m tangents] rows of every ψ evaluation point by the
three weight matrices). Queries go through the runtime's evaluator (the fused
native kernel when it builds); the 'torch' columns time the torch path of the
same queries for comparison.

    python bench/query_latency.py [--repeat 2000]
"""

from __future__ import annotations

import argparse
import platform
import time

import torch

from lieskill.skill import FieldSpec, StableVectorField
from lieskill.skill.fast import CompiledField


def _time(fn, repeat: int) -> float:  # type: ignore[no-untyped-def]
    for _ in range(max(3, repeat // 20)):
        fn()
    best = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(repeat):
            fn()
        best = min(best, (time.perf_counter() - t) / repeat)
    return best


def thesis_spec(layout: list[list[object]], scale: list[float], constraint: str) -> FieldSpec:
    """A tanh field of the thesis' sizes (ψ 512 × 512, K = 5, β-net 100 × 100): the timed model."""
    return FieldSpec(
        layout=layout,  # type: ignore[arg-type]
        scale=scale,
        constraint={"kind": constraint, "delta": 5, "box": None},
        hidden=[512, 512],
        activation="relu",
        steps=5,
        kappa=0.95,
        lipschitz_share=0.8,
        primitive="tanh",
        prim_hidden=[100, 100],
        prim_activation="relu",
        omega_hidden=[200, 200],
        eps=0.05,
        plane=None,
        rate=1.0,
        speed_bound=3.0,
        start_ramp=0.0,
    )


def make(layout: list[list[object]], constraint: str) -> StableVectorField:
    m = sum(int(n) for _, n in layout)  # type: ignore[call-overload]
    spec = thesis_spec(layout, [0.1] * m, constraint)
    torch.manual_seed(0)
    model = StableVectorField(spec).eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


def floor(model: StableVectorField, n_states: int, repeat: int) -> float:
    """Seconds for the K × 3 matrix products of one call on ``n_states`` states.

    The same products in the same form as the query's (``torch.mm`` of contiguous
    [value | tangents] rows by the pre-transposed, contiguous weights), into
    preallocated outputs.
    """
    m = model.dim
    n_points = 1 + sum(model.flow.constraint.pinned(b) for b in model.layout.blocks)
    rows = n_states * n_points * (m + 1)
    wts = [w.t().contiguous() for w, _ in model.flow.psi.layer_weights()]
    xs = [torch.randn(rows, w.shape[0]) for w in wts]
    outs = [torch.empty(rows, w.shape[1]) for w in wts]
    steps = model.flow.steps

    def products() -> None:
        for _ in range(steps):
            for x, w, o in zip(xs, wts, outs, strict=True):
                torch.mm(x, w, out=o)

    return _time(products, repeat)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1000)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"machine: {platform.machine()} {platform.processor() or ''}, torch {torch.__version__}, 1 thread")
    probe = CompiledField(make([["pos", 3], ["rot", 3]], "lieflows"))
    print(f"evaluator: {probe.backend}; the 'torch' columns time the torch path of the same queries")
    print(
        f"{'config':34s} {'query µs':>9s} {'floor µs':>9s} {'ratio':>6s} {'torch µs':>9s}  "
        f"{'batch st/s':>11s} {'floor st/s':>11s} {'eff.':>5s} {'torch st/s':>11s}"
    )
    configs = {
        "swipe SE3 6-D": [["pos", 3], ["rot", 3]],
        "door SE3×R 7-D": [["pos", 3], ["rot", 3], ["lin", 1]],
    }
    with torch.no_grad():
        for cname, layout in configs.items():
            for constraint in ("poly", "lieflows"):
                model = make(layout, constraint)
                y1 = 0.05 * torch.randn(1, model.dim)
                yb = 0.05 * torch.randn(1000, model.dim)
                fast = CompiledField(model)
                traced = CompiledField(model, backend="torch")
                err = float((fast(yb) - model(yb)).abs().max() / model(yb).abs().max())
                assert err < 1e-5, f"compiled field differs from the module by {err:.1e}"
                y1n = y1[0].double().numpy()
                err1 = float(abs(fast.velocity1(y1n) - model(y1)[0].double().numpy()).max())
                assert err1 < 1e-5 * float(model(y1).abs().max()), f"single query differs by {err1:.1e}"
                q = _time(lambda f=fast, y=y1n: f.velocity1(y), args.repeat)
                qt = _time(lambda f=traced, y=y1: f(y), args.repeat)
                f1 = floor(model, 1, args.repeat)
                qb = _time(lambda f=fast, y=yb: f(y), max(5, args.repeat // 200))
                qbt = _time(lambda f=traced, y=yb: f(y), max(5, args.repeat // 200))
                fb = floor(model, 1000, max(5, args.repeat // 200))
                name = f"{cname}, {constraint}"
                print(
                    f"{name:34s} {q * 1e6:9.0f} {f1 * 1e6:9.0f} {q / f1:6.2f} {qt * 1e6:9.0f}  "
                    f"{1000 / qb:11.0f} {1000 / fb:11.0f} {fb / qb:5.0%} {1000 / qbt:11.0f}"
                )


if __name__ == "__main__":
    main()
