"""bench/lasa.py runs its shapes through the pipeline's executor: as Ray tasks, the same rows as here."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench"
sys.path.insert(0, str(BENCH))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from test_bench_smoke import fake_shape  # noqa: E402

import lasa  # noqa: E402

ray = pytest.importorskip("ray", reason="the Ray executor needs `pip install 'lieskill[ray]'`")


def _rows(payload: dict[str, Any]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("train_s", "eval_s")} for r in payload["shapes"]]


@pytest.mark.slow
@pytest.mark.xdist_group("ray")
def test_lasa_shapes_as_ray_tasks_equal_the_local_run(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    shapes = {"A": fake_shape(0), "B": fake_shape(1)}
    # epoch-bounded (no time cap), so where a shape trains cannot change its weights
    train = lasa.train_config(None).model_copy(update={"epochs": 2, "epoch_samples": 256, "candidates": []})
    local = lasa.run(shapes, "r2", train, quick=True, executor="local")
    out = capsys.readouterr().out
    assert "ray:" not in out
    remote = lasa.run(shapes, "r2", train, quick=True, jobs=2)  # --jobs 2: a local Ray instance of 2 CPUs
    out = capsys.readouterr().out
    assert "ray: started a local Ray instance (2 CPUs)" in out
    assert _rows(remote) == _rows(local) and [r["shape"] for r in remote["shapes"]] == ["A", "B"]
    assert not ray.is_initialized()
