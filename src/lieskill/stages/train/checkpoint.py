"""Resumable training state without pickle: tensors in safetensors, the rest in JSON.

A checkpoint folder holds ``state.safetensors`` (model weights, best weights, the
optimiser's per-parameter state tensors, the torch RNG states) and ``state.json``
(the run key, epoch, best-so-far, metrics so far, the optimiser's param groups and
the layout of its state). It is written with the shared atomic writer
(:func:`lieskill.atomic.atomic_directory`: a temporary sibling, fsync, one atomic
exchange), so a kill leaves either the previous checkpoint or the new one, and a
failed write (a full disk) leaves no partial temporary behind.

A checkpoint belongs to one run: its key (:func:`~lieskill.stages.train.loop.run_key`)
covers the configuration including the stop criteria, and only interrupted runs
have one (a finished run's outputs do not keep it), so a finished run is never
continued.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save

from lieskill.atomic import atomic_directory

__all__ = ["TrainState", "load_checkpoint", "save_checkpoint"]

STATE_TENSORS = "state.safetensors"
STATE_JSON = "state.json"
FORMAT = "lieskill.train.checkpoint/1"


@dataclass
class TrainState:
    """Everything of a run that is not a tensor, plus the best weights."""

    epoch: int = 0
    best_val: float = float("inf")
    best_epoch: int = 0
    best_train: float = float("inf")
    last_improvement: int = 0
    seconds: float = 0.0
    initial_val: float = float("nan")
    metrics: list[dict[str, float]] = field(default_factory=list)
    best_weights: dict[str, torch.Tensor] = field(default_factory=dict)


def save_checkpoint(
    folder: Path,
    key: str,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    generator: torch.Generator,
    state: TrainState,
) -> None:
    """Write a checkpoint of the run after ``state.epoch`` epochs (atomically).

    Raises:
        OSError: The folder cannot be written (read-only, full disk); the previous
            checkpoint is then intact and no temporary is left.
    """
    tensors: dict[str, torch.Tensor] = {}
    for k, v in model.state_dict().items():
        tensors[f"model.{k}"] = v.detach().clone().contiguous()
    for k, v in state.best_weights.items():
        tensors[f"best.{k}"] = v.detach().clone().contiguous()
    osd = optimizer.state_dict()
    layout: dict[str, dict[str, str]] = {}
    for pid, pstate in osd["state"].items():
        layout[str(pid)] = {}
        for name, val in pstate.items():
            if isinstance(val, torch.Tensor):
                tensors[f"opt.{pid}.{name}"] = val.detach().clone().contiguous()
                layout[str(pid)][name] = "tensor"
            else:
                layout[str(pid)][name] = json.dumps(val)
    tensors["rng.torch"] = torch.get_rng_state()
    tensors["rng.generator"] = generator.get_state()
    meta = {
        "format": FORMAT,
        "key": key,
        "optimizer": {"param_groups": osd["param_groups"], "state": layout},
        **{k: v for k, v in asdict(state).items() if k != "best_weights"},
    }

    # serialised here and written by Python, so a full disk is an OSError (ENOSPC), not
    # safetensors' own error type
    blob = save(tensors)
    with atomic_directory(folder) as tmp:
        (tmp / STATE_TENSORS).write_bytes(blob)
        (tmp / STATE_JSON).write_text(json.dumps(meta, indent=1, sort_keys=True))


def load_checkpoint(
    folder: Path,
    key: str,
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    generator: torch.Generator,
) -> TrainState | None:
    """Restore a compatible checkpoint into model, optimiser and generator.

    Returns:
        The restored state, or ``None`` if there is no checkpoint or it belongs to
        other inputs or another configuration (its key differs) or is unreadable.
    """
    try:
        meta = json.loads((folder / STATE_JSON).read_text())
        if meta.get("format") != FORMAT or meta.get("key") != key:
            return None
        tensors = load_file(str(folder / STATE_TENSORS))
    except (OSError, ValueError, SafetensorError):
        return None
    model_sd = {k[6:]: v for k, v in tensors.items() if k.startswith("model.")}
    best = {k[5:]: v for k, v in tensors.items() if k.startswith("best.")}
    opt_state: dict[int, dict[str, Any]] = {}
    for pid, names in meta["optimizer"]["state"].items():
        opt_state[int(pid)] = {
            n: tensors[f"opt.{pid}.{n}"] if kind == "tensor" else json.loads(kind)
            for n, kind in names.items()
        }
    groups = meta["optimizer"]["param_groups"]
    for g in groups:
        if "betas" in g:
            g["betas"] = tuple(g["betas"])
    try:
        model.load_state_dict(model_sd, strict=True)
        optimizer.load_state_dict({"state": opt_state, "param_groups": groups})
    except (RuntimeError, KeyError, ValueError):
        return None
    torch.set_rng_state(tensors["rng.torch"])
    generator.set_state(tensors["rng.generator"])
    return TrainState(
        epoch=int(meta["epoch"]),
        best_val=float(meta["best_val"]),
        best_epoch=int(meta["best_epoch"]),
        best_train=float(meta["best_train"]),
        last_improvement=int(meta["last_improvement"]),
        seconds=float(meta["seconds"]),
        initial_val=float(meta["initial_val"]),
        metrics=list(meta["metrics"]),
        best_weights=best,
    )
