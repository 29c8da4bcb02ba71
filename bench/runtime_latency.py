"""Velocity-query latency through a LOADED artifact (lieskill.runtime), next to the matrix-product floor.

Packages an untrained field of the thesis swipe configuration (SE3, decoupled
chart, ψ 2×512, K = 5, tanh primitive) with the real package stage, loads the
``.lieskill`` zip with :func:`lieskill.runtime.load_skill` (hash verification
included) and times, on one thread:

* ``Skill.velocity(pose)`` for one pose [x, y, z, qx, qy, qz, qw] (chart, field,
  Jacobian solve, body twist; NumPy in and out),
* the compiled field alone on the same chart point (what the runtime adds is the
  difference),
* the floor: the bare K × 3 matrix products of that query (``bench/query_latency.py``'s),
* batched queries (1000 poses) in states/s.

    python bench/runtime_latency.py [--repeat 1000]
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

sys.path.insert(0, str(Path(__file__).resolve().parent))

from lieskill.runtime import load_skill
from lieskill.skill import StableVectorField
from lieskill.stages.package import package_skill
from lieskill.stages.skilldata import SkillData
from query_latency import _time, floor, thesis_spec  # type: ignore[import-not-found]


def build(tmp: Path, constraint: str) -> Path:
    """A packaged swipe-sized skill (random weights) in ``tmp``; returns the zip."""
    spec = thesis_spec([["pos", 3], ["rot", 3]], [0.1, 0.1, 0.1, 1.0, 1.0, 1.0], constraint)
    torch.manual_seed(0)
    prev = torch.get_default_dtype()
    torch.set_default_dtype(torch.float32)
    model = StableVectorField(spec)
    torch.set_default_dtype(prev)
    train = tmp / f"train_{constraint}"
    train.mkdir()
    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(train / "model.safetensors"))
    (train / "field_spec.json").write_text(json.dumps(spec.to_dict()))
    (train / "train_summary.json").write_text(json.dumps({"seed": 0}))
    n = 8
    data = SkillData(
        name=f"swipe_{constraint}",
        group="se3",
        chart="decoupled",
        target=np.array([0.5, 0.0, 0.3, 0.0, 0.0, 0.0, 1.0]),
        states=np.zeros((n, 6)),
        velocities=np.zeros((n, 6)),
        poses=np.zeros((n, 7)),
        gripper=np.zeros((n, 0)),
        demo_index=np.zeros(n, dtype=np.int64),
        frame_index=np.arange(n, dtype=np.int64),
        demo_names=["d"],
        dt=0.01,
    )
    folder = package_skill(train, data, tmp / "artifacts")
    return folder.with_name(folder.name + ".lieskill")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1000)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"machine: {platform.machine()} {platform.processor() or ''}, torch {torch.__version__}, 1 thread")
    print(
        f"{'loaded artifact (SE3, ψ 2×512, K=5)':38s} {'velocity µs':>11s} {'field µs':>9s} {'floor µs':>9s} "
        f"{'ratio':>6s}  {'batch st/s':>11s} {'load ms':>8s}"
    )
    rng = np.random.default_rng(0)
    pose = np.array([0.55, 0.05, 0.32, 0.0, 0.0, np.sin(0.2), np.cos(0.2)])
    poses = np.concatenate(
        [0.5 + 0.05 * rng.standard_normal((1000, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (1000, 1))], axis=1
    )
    poses[:, 3:6] += 0.1 * rng.standard_normal((1000, 3))
    with tempfile.TemporaryDirectory() as td:
        for constraint in ("lieflows", "poly"):
            z = build(Path(td), constraint)
            t0 = time.perf_counter()
            skill = load_skill(z)
            load_ms = (time.perf_counter() - t0) * 1e3
            y1 = skill.chart(pose)
            if constraint == "lieflows":
                print(f"  single-query evaluator: {skill.compiled.backend}")
            q = _time(lambda: skill.velocity(pose), args.repeat)  # noqa: B023
            c = _time(lambda: skill.compiled.velocity1(y1), args.repeat)  # noqa: B023
            f1 = floor(skill.model, 1, args.repeat)
            qb = _time(lambda: skill.velocity(poses), max(5, args.repeat // 200))  # noqa: B023
            name = f"  {constraint}"
            print(
                f"{name:38s} {q * 1e6:11.0f} {c * 1e6:9.0f} {f1 * 1e6:9.0f} {q / f1:6.2f}  "
                f"{1000 / qb:11.0f} {load_ms:8.1f}"
            )


if __name__ == "__main__":
    main()
