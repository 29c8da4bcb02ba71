"""Speed of the fidelity measure (DESIGN "Fidelity") on demos of 1000 samples.

Times the demos' own spread (DTW per sample and Fréchet over every pair, batched)
and a whole point-to-point judgement, for 6 demos of 1000 samples (30 ordered pairs,
15 distinct ones: the DTW cost and the Fréchet distance are symmetric), and the
single-pair :func:`lieskill.fidelity.metrics.dtw_distance` for comparison.

    python bench/fidelity_speed.py
    python bench/fidelity_speed.py --demos 10 --samples 2000
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lieskill.fidelity import judge as FI
from lieskill.fidelity import metrics as M


def _demos(n: int, samples: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, samples)[:, None]
    return [
        np.exp(-4 * t) * rng.uniform(-0.3, 0.3, 3) + 0.01 * np.sin(9 * t + rng.uniform(0, 6))
        for _ in range(n)
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demos", type=int, default=6)
    ap.add_argument("--samples", type=int, default=1000)
    args = ap.parse_args()
    demos = _demos(args.demos, args.samples)
    rolls = [d + 0.002 for d in demos]
    t0 = time.perf_counter()
    FI.pairwise_path_distances(demos, "dtw")
    t1 = time.perf_counter()
    FI.pairwise_path_distances(demos, "frechet")
    t2 = time.perf_counter()
    FI.judge_paths(demos, rolls, target=np.zeros(3), dt=0.01)
    t3 = time.perf_counter()
    M.dtw_distance(demos[0], demos[1])
    t4 = time.perf_counter()
    n_pairs = args.demos * (args.demos - 1) // 2
    print(f"{args.demos} demos x {args.samples} samples ({n_pairs} distinct pairs)")
    print(f"  DTW spread, batched       {t1 - t0:7.3f} s")
    print(f"  Frechet spread, batched   {t2 - t1:7.3f} s")
    print(f"  judge_paths (all figures) {t3 - t2:7.3f} s")
    print(f"  one DTW pair, unbatched   {t4 - t3:7.3f} s (x {n_pairs} = {(t4 - t3) * n_pairs:.3f} s)")


if __name__ == "__main__":
    main()
