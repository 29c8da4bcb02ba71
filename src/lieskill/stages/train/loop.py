"""Training of one skill (thesis Algorithm 1): Adamax on ‖û̇ − svf(û)‖², best on validation.

The loss is the mean squared error of the chart velocity in *normalised*
coordinates, ``L = mean_i ‖(ẏ̂_i − svf(ŷ_i)) / scale‖²`` with svf the pullback
``J_f(û)⁻¹ g(f_θ(û))`` (thesis eq. 3.9; eq. 3.19 is this regression target), so
positions (in units of the length scale) and rotations (radians) weigh comparably.
The flow ψ and the primitive's β/ω/γ networks are one Module and train jointly.

Determinism: ``torch.manual_seed(seed)`` before the model is built, a
``torch.Generator`` seeded with ``seed`` for the shuffles, deterministic algorithms
and a fixed thread count while training; the demo split is a NumPy permutation of
``seed``. Same inputs, configuration and seed ⇒ bit-identical weights on one
machine. Resume: every ``checkpoint_every`` epochs the complete state (weights,
Adamax moments, RNG states, best-so-far, metrics) goes to ``out_dir/checkpoint/``;
a later call with the same run key (configuration including the stop criteria,
and data hash) continues from it and reaches the same weights as an
uninterrupted run. Only an interrupted run has a checkpoint: a finished run's
outputs do not keep one, so it is never continued (``resume=False`` ignores a
checkpoint too: ``--force`` starts fresh).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import shutil
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from rich.progress import Progress, TaskID
from safetensors.torch import load_file, save

from lieskill import __version__
from lieskill.atomic import atomic_directory
from lieskill.errors import ArtifactError, TrainingError
from lieskill.schemas.skill import ModelConfig, TrainConfig
from lieskill.skill import FieldSpec, StableVectorField
from lieskill.skill.threads import torch_threads
from lieskill.stages.skilldata import SkillData
from lieskill.stages.train.checkpoint import TrainState, load_checkpoint, save_checkpoint
from lieskill.stages.train.objective import Objective
from lieskill.stages.train.ramp import fit_start_ramp
from lieskill.stages.train.select import CandidateScore, replace_dir, validation_fidelity, write_selection
from lieskill.stages.train.spec import build_field_spec_with_warnings
from lieskill.stages.trained import (
    CandidateRecord,
    RampRecord,
    TrainedSkillDir,
    TrainSummary,
    summary_text,
)

__all__ = [
    "CandidateJob",
    "CandidateMap",
    "EpochMetrics",
    "TrainResult",
    "load_trained",
    "run_key",
    "scheduled_lr",
    "split_demos",
    "train_candidate",
    "train_skill",
]

log = logging.getLogger(__name__)

MODEL_FILE = TrainedSkillDir.MODEL
SPEC_FILE = TrainedSkillDir.SPEC
METRICS_FILE = TrainedSkillDir.METRICS
SUMMARY_FILE = TrainedSkillDir.SUMMARY
CHECKPOINT_DIR = TrainedSkillDir.CHECKPOINT

# The run key covers every TrainConfig key but checkpoint_every (when to save, not what is
# trained). The stop keys (epochs, patience, max_seconds, min_delta) are in it: a checkpoint
# resumes only the run it belongs to, never a longer or shorter one (issue 11.7).
# With a constant learning rate the schedule keys are left out (they do not act).
_CONSTANT_LR_SKIP = ("checkpoint_every", "lr_schedule", "lr_final_factor")
_SCHEDULE_SKIP = ("checkpoint_every",)

EpochMetrics = dict[str, float]
"""One line of ``metrics.jsonl``: epoch, train_loss, val_loss, lr, seconds."""


@dataclass
class TrainResult:
    """What :func:`train_skill` produced.

    Attributes:
        out_dir: the output folder (model, spec, metrics, summary, checkpoint).
        spec: the field spec.
        summary: the run's ``train_summary.json``.
        warnings: things the user should know (few demos, target off the cycle centre).
    """

    out_dir: Path
    spec: FieldSpec
    summary: TrainSummary
    warnings: list[str] = field(default_factory=list)


def run_key(data: SkillData, model: ModelConfig, train: TrainConfig) -> str:
    """The key a checkpoint must carry to be resumed: version, configs, data.

    Every training key is in it, the stop criteria (``epochs``, ``patience``,
    ``max_seconds``, ``min_delta``) included, so that a checkpoint resumes only
    the run it was written by (lowering ``epochs`` after a longer run starts a
    new run instead of returning the longer run's weights); ``checkpoint_every``
    is not (it decides when to save, not what is trained), nor, with a constant
    learning rate, the schedule keys, nor ``model.start_ramp`` (fitted or set after
    training, it changes no weight).
    """
    skip = _CONSTANT_LR_SKIP if train.lr_schedule == "constant" else _SCHEDULE_SKIP
    tcfg = {k: v for k, v in train.model_dump(mode="json").items() if k not in skip}
    payload = json.dumps(
        {
            "version": __version__,
            "model": model.model_dump(mode="json", exclude={"start_ramp"}),
            "train": tcfg,
            "data": data.fingerprint(),
        },
        sort_keys=True,
    )
    return hashlib.sha256(payload.encode()).hexdigest()


def split_demos(data: SkillData, train: TrainConfig) -> tuple[list[int], list[int], list[str]]:
    """Split the demos 2/3 train, 1/3 validation (``val_fraction``), deterministic from the seed.

    Returns:
        (train demo indices, validation demo indices, warnings). With fewer than 3
        demos or ``val_fraction == 0`` the validation set is the training set.
    """
    demos = [i for i, sl in enumerate(data.demo_slices()) if len(sl)]
    n = len(demos)
    if n == 0:
        raise TrainingError(f"skill {data.name!r} has no demonstrations with samples")
    if n < 3 or train.val_fraction == 0:
        why = f"only {n} demonstration(s)" if n < 3 else "val_fraction is 0"
        return (
            demos,
            demos,
            [f"skill {data.name!r}: {why}; validating on the training demos (no held-out set)"],
        )
    n_val = min(n - 1, max(1, round(n * train.val_fraction)))
    perm = np.random.default_rng(train.seed).permutation(n)
    val = sorted(demos[int(i)] for i in perm[:n_val])
    tr = sorted(demos[int(i)] for i in perm[n_val:])
    return tr, val, []


@contextlib.contextmanager
def _torch_settings(threads: int) -> Iterator[None]:
    prev_det = torch.are_deterministic_algorithms_enabled()
    prev_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    prev_dtype = torch.get_default_dtype()
    torch.use_deterministic_algorithms(True, warn_only=True)
    torch.set_default_dtype(torch.float32)
    try:
        with torch_threads(threads):
            yield
    finally:
        torch.use_deterministic_algorithms(prev_det, warn_only=prev_warn)
        torch.set_default_dtype(prev_dtype)


def _select(data: SkillData, demos: list[int]) -> NDArray[np.int64]:
    mask = np.isin(data.demo_index, np.asarray(demos, dtype=np.int64))
    return np.flatnonzero(mask).astype(np.int64)


def _objectives(
    net: StableVectorField,
    data: SkillData,
    spec: FieldSpec,
    train: TrainConfig,
    tr_idx: NDArray[np.int64],
    val_idx: NDArray[np.int64],
) -> tuple[Objective, Objective]:
    """The training and validation objectives (the validation one over all validation samples)."""
    # copies (float32): the arrays may be read-only (a Ray task's arguments are zero-copy views)
    states = torch.tensor(data.states, dtype=torch.float32)
    vels = torch.tensor(data.velocities, dtype=torch.float32)
    unit = 1.0 / spec.rate
    horizon = train.trajectory_horizon * (2 * math.pi * unit if spec.primitive == "limit_cycle" else unit)

    def make(idx: NDArray[np.int64]) -> Objective:
        return Objective(
            net,
            states,
            vels,
            idx,
            data.demo_index,
            float(data.dt),
            train.trajectory_weight,
            horizon,
            train.trajectory_targets,
            train.batch_size,
            train.trajectory_mode,
            spec.rate,
        )

    return make(tr_idx), make(val_idx)


def _val_limit(obj: Objective, train: TrainConfig) -> int | None:
    """Validation items: ``val_samples`` samples, or windows of about as many evaluations."""
    if train.val_samples is None:
        return None
    if obj.windows is None:
        return train.val_samples
    return max(1, train.val_samples // (1 + train.trajectory_targets))


def scheduled_lr(train: TrainConfig, epoch: int, seconds: float) -> float:
    """The learning rate of the epoch that starts after ``epoch`` epochs and ``seconds`` of training.

    ``constant``: ``lr``. ``cosine``: ``lr·(f + (1 − f)·(1 + cos πp)/2)`` with f =
    ``lr_final_factor`` and the progress p = max(epoch / epochs, seconds / max_seconds)
    clipped to [0, 1], so the rate reaches ``lr·f`` at whichever limit ends the run
    first. With a binding ``max_seconds`` the rates follow the wall clock (as the
    stopping epoch already does); with an epoch count they are deterministic.
    """
    if train.lr_schedule == "constant":
        return train.lr
    p = epoch / train.epochs
    if train.max_seconds is not None:
        p = max(p, seconds / train.max_seconds)
    p = min(1.0, max(0.0, p))
    f = train.lr_final_factor
    return train.lr * (f + (1.0 - f) * 0.5 * (1.0 + math.cos(math.pi * p)))


def _clone_weights(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in model.state_dict().items()}


def _write_outputs(
    out_dir: Path,
    spec: FieldSpec,
    best: dict[str, torch.Tensor],
    state: TrainState,
    summary: TrainSummary,
) -> None:
    """Write the finished run's outputs and swap them into place in one atomic step.

    The new folder (:func:`lieskill.atomic.atomic_directory`) holds the model,
    spec, metrics and summary; the interrupted-run checkpoint of the old folder is
    not carried over (a finished run has none) and goes with the old folder. A
    kill before the swap leaves the old folder with its checkpoint, after it the
    finished run.
    """
    weights = save({k: v.to(torch.float32).contiguous() for k, v in best.items()})
    with atomic_directory(out_dir) as tmp:
        (tmp / MODEL_FILE).write_bytes(weights)
        (tmp / SPEC_FILE).write_text(json.dumps(spec.to_dict(), indent=2, sort_keys=True))
        (tmp / METRICS_FILE).write_text(
            "".join(json.dumps(m, sort_keys=True) + "\n" for m in state.metrics)
        )
        (tmp / SUMMARY_FILE).write_text(summary_text(summary))


@dataclass(frozen=True)
class CandidateJob:
    """One candidate of model selection, as a unit of work another process can run.

    Attributes:
        data: the skill's training pairs.
        model: model configuration.
        train: the candidate's training configuration (its overrides applied, no candidates).
        out_dir: its own resumable folder (``.NAME.candidate-K`` next to the skill's).
        resume: continue an interrupted run of it.
    """

    data: SkillData
    model: ModelConfig
    train: TrainConfig
    out_dir: Path
    resume: bool = True


def train_candidate(job: CandidateJob) -> TrainResult:
    """Train one candidate (:func:`_train_one`, no progress display): what a Ray task runs."""
    return _train_one(job.data, job.model, job.train, job.out_dir, None, None, job.resume)


CandidateMap = Callable[[Callable[[CandidateJob], TrainResult], list[CandidateJob]], Iterable[TrainResult]]
"""``map(train_candidate, jobs)`` run elsewhere (e.g. one Ray task per job); results in order."""


def train_skill(
    data: SkillData,
    model: ModelConfig,
    train: TrainConfig,
    out_dir: Path,
    progress: Progress | None = None,
    callback: Callable[[EpochMetrics], None] | None = None,
    resume: bool = True,
    map_candidates: CandidateMap | None = None,
) -> TrainResult:
    """Train one skill (:func:`_train_one`), or select among ``train.candidates``.

    Without candidates this is :func:`_train_one`. With them, the base configuration
    and every candidate (its overrides applied) are trained, each into its own
    resumable folder ``.NAME.candidate-K`` next to ``out_dir``; each is scored by its
    validation-demo verdict (:func:`~lieskill.stages.train.select.validation_fidelity`),
    the best one's outputs become ``out_dir`` (atomically), with ``selection.json``
    listing every candidate, and the candidates' folders are removed.

    Args:
        data: as :func:`_train_one`.
        model: as :func:`_train_one`.
        train: as :func:`_train_one`; its ``candidates`` are the overrides tried.
        out_dir: as :func:`_train_one`.
        progress: as :func:`_train_one`.
        callback: as :func:`_train_one`.
        resume: as :func:`_train_one`.
        map_candidates: trains the candidates elsewhere, e.g. as Ray tasks side by side
            (:func:`train_candidate` over :class:`CandidateJob`); then without progress
            display or callback. ``None``: one after another in this process. The
            weights are the same either way (each candidate is seeded and deterministic).

    Returns:
        The selected candidate's :class:`TrainResult` (at ``out_dir``).
    """
    if not train.candidates:
        return _train_one(data, model, train, out_dir, progress, callback, resume)
    base = train.model_copy(update={"candidates": []})
    configs = [base] + [
        base.model_copy(update=c.model_dump(exclude_none=True)) for c in train.candidates
    ]
    _, val, _ = split_demos(data, base)
    scores: list[CandidateScore] = []
    works = [out_dir.with_name(f".{out_dir.name}.candidate-{k}") for k in range(len(configs))]
    if map_candidates is None:
        trained = [
            _train_one(data, model, cfg, work, progress, callback, resume)
            for cfg, work in zip(configs, works, strict=True)
        ]
    else:
        pairs = zip(configs, works, strict=True)
        jobs = [CandidateJob(data, model, cfg, work, resume) for cfg, work in pairs]
        trained = list(map_candidates(train_candidate, jobs))
    results: list[TrainResult] = []
    for k, (cfg, work, res) in enumerate(zip(configs, works, trained, strict=True)):
        _, net = load_trained(work)
        with _torch_settings(cfg.threads):  # the same threads wherever it runs (bit-equal scores)
            fit = validation_fidelity(net, data, val)
        over = {} if k == 0 else train.candidates[k - 1].model_dump(exclude_none=True)
        loss = _loss(res.summary.best_val_loss)
        scores.append(CandidateScore.of(k, over, fit, res.summary.train_seconds, loss))
        results.append(res)
        log.info("skill %r candidate %d %s: %s", data.name, k, over, fit)
    best = min(range(len(scores)), key=lambda i: scores[i].key())
    chosen = results[best]
    records = [CandidateRecord.model_validate(vars(c)) for c in scores]
    summary = chosen.summary.model_copy(update={"selected_candidate": best, "candidates": records})
    work = works[best]
    TrainedSkillDir(work).write_summary(summary)
    write_selection(work, scores, best)
    replace_dir(work, out_dir)
    for w in works:
        shutil.rmtree(w, ignore_errors=True)
    return TrainResult(out_dir=out_dir, spec=chosen.spec, summary=summary, warnings=chosen.warnings)


def _train_one(
    data: SkillData,
    model: ModelConfig,
    train: TrainConfig,
    out_dir: Path,
    progress: Progress | None = None,
    callback: Callable[[EpochMetrics], None] | None = None,
    resume: bool = True,
) -> TrainResult:
    """Train one skill's stable vector field and write its outputs atomically.

    Algorithm 1 of the thesis: minimise ``‖û̇ − svf(û)‖²`` (eq. 3.19, normalised
    coordinates) with Adamax over shuffled mini-batches of the training demos, the
    learning rate set per epoch by ``train.lr_schedule`` (:func:`scheduled_lr`); keep
    the weights of the best validation epoch; stop after ``epochs``, when the
    validation loss has not improved by ``min_delta`` (relative) for ``patience``
    epochs, or after ``max_seconds`` of training (checked at epoch ends; the
    seconds of an interrupted run count, so a resumed run keeps its budget).

    Args:
        data: the skill's training pairs (from the segment stage).
        model: model configuration.
        train: training configuration.
        out_dir: output folder; gets ``model.safetensors`` (best weights, float32),
            ``field_spec.json``, ``metrics.jsonl`` and ``train_summary.json``;
            while training, ``checkpoint/`` (an interrupted run of the same
            run key there is resumed).
        progress: a rich progress display to add a task to, or ``None``.
        callback: called after every epoch with its metrics (after the checkpoint,
            if one is due); an exception it raises aborts training (tests use it to
            simulate a kill).
        resume: continue an interrupted run's checkpoint of the same run key
            (``False``: start fresh, as ``--force`` does).

    Returns:
        The :class:`TrainResult`.

    Raises:
        ConfigError: the group or a configuration value does not fit the data.
        TrainingError: empty or non-finite data, or a loss that became non-finite.
    """
    spec, warnings = build_field_spec_with_warnings(data, model)
    tr_demos, val_demos, w = split_demos(data, train)
    warnings += w
    for msg in warnings:
        log.warning(msg)
    key = run_key(data, model, train)
    tr_idx, val_idx = _select(data, tr_demos), _select(data, val_demos)
    ck_dir = out_dir / CHECKPOINT_DIR

    with _torch_settings(train.threads):
        net, opt, gen, state, resumed_from = _start(spec, train, ck_dir, key, resume)
        run = _Epochs(data, train, net, opt, gen, *_objectives(net, data, spec, train, tr_idx, val_idx))
        if resumed_from is None:
            net.eval()
            state.initial_val = run.validate()
        run.show_on(progress, state)
        stop = _stop_reason(state, train)
        while stop is None:
            m = run.epoch(state)
            stop = _stop_reason(state, train)
            if stop is None and state.epoch % train.checkpoint_every == 0:
                save_checkpoint(ck_dir, key, net, opt, gen, state)
            if callback is not None:
                callback(m)

    spec, ramp = _with_ramp(spec, model, train, net, state, data, tr_demos)
    summary = TrainSummary(
        skill=data.name,
        start_ramp=ramp,
        **_state_summary(state, stop, resumed_from),
        **_split_summary(train, tr_demos, val_demos, len(tr_idx), len(val_idx)),
        samples_per_epoch=int(run.per_epoch),
        param_count=int(sum(p.numel() for p in net.parameters())),
        **_provenance(data, train, key),
        warnings=warnings,
    )
    _write_outputs(out_dir, spec, state.best_weights, state, summary)
    return TrainResult(out_dir=out_dir, spec=spec, summary=summary, warnings=warnings)


def _loss(v: float | None) -> float:
    return math.nan if v is None else float(v)


def _provenance(data: SkillData, train: TrainConfig, key: str) -> dict[str, Any]:
    """What reproduces the run: its seed, checkpoint run key, data fingerprint and lieskill version."""
    fingerprint = data.fingerprint()
    return {"seed": train.seed, "run_key": key, "data_sha256": fingerprint, "lieskill_version": __version__}


def _with_ramp(
    spec: FieldSpec,
    model: ModelConfig,
    train: TrainConfig,
    net: StableVectorField,
    state: TrainState,
    data: SkillData,
    tr_demos: list[int],
) -> tuple[FieldSpec, RampRecord]:
    """The spec with its start ramp (``model.start_ramp: auto``: fitted to the best weights), its record."""
    ramp = RampRecord(tau_s=spec.start_ramp, fitted=False)
    if model.start_ramp != "auto":
        return spec, ramp
    if spec.primitive == "limit_cycle":
        why = "not fitted for a limit cycle (its index-aligned error is mostly phase)"
        return spec, ramp.model_copy(update={"why": why})
    with _torch_settings(train.threads):
        net.load_state_dict(state.best_weights)
        net.eval()
        fit = fit_start_ramp(net, data, tr_demos)
    return replace(spec, start_ramp=fit.tau), RampRecord.model_validate({**fit.to_dict(), "fitted": True})


def _start(
    spec: FieldSpec, train: TrainConfig, ck_dir: Path, key: str, resume: bool
) -> tuple[StableVectorField, torch.optim.Optimizer, torch.Generator, TrainState, int | None]:
    """The seeded network, Adamax and shuffle generator, and the state: a checkpoint's, or a fresh one.

    Returns:
        (network, optimiser, generator, state, the epoch resumed from or ``None``).
    """
    torch.manual_seed(train.seed)
    net = StableVectorField(spec)
    opt = torch.optim.Adamax(net.parameters(), lr=train.lr, weight_decay=train.weight_decay)
    gen = torch.Generator().manual_seed(train.seed)
    state = load_checkpoint(ck_dir, key, net, opt, gen) if resume else None
    if state is not None:
        return net, opt, gen, state, state.epoch
    return net, opt, gen, TrainState(best_weights=_clone_weights(net)), None


def _split_summary(
    train: TrainConfig, tr_demos: list[int], val_demos: list[int], n_tr: int, n_val: int
) -> dict[str, Any]:
    """The demo split and sample counts in ``train_summary.json``."""
    return {
        "n_train_demos": len(tr_demos),
        "n_val_demos": len(val_demos),
        "val_is_train": tr_demos == val_demos,
        "n_train_samples": n_tr,
        "n_val_samples": n_val if train.val_samples is None else min(n_val, train.val_samples),
    }


def _state_summary(state: TrainState, stop: str | None, resumed_from: int | None) -> dict[str, Any]:
    """The run's outcome in ``train_summary.json``: best epoch and losses, epochs, seconds, why it stopped."""
    return {
        "best_epoch": state.best_epoch,
        "best_train_loss": state.best_train,
        "best_val_loss": state.best_val,
        "initial_val_loss": state.initial_val,
        "epochs_run": state.epoch,
        "train_seconds": state.seconds,
        "stop_reason": stop,
        "resumed_from_epoch": resumed_from,
    }


@dataclass
class _Epochs:
    """One training run's live objects and its epoch (Algorithm 1's inner loop)."""

    data: SkillData
    train: TrainConfig
    net: StableVectorField
    opt: torch.optim.Optimizer
    gen: torch.Generator
    obj_tr: Objective
    obj_val: Objective
    progress: Progress | None = None
    task: TaskID | None = None

    def __post_init__(self) -> None:
        self.per_epoch = self.obj_tr.epoch_items(self.train.epoch_samples)
        self.n_batches = max(1, math.ceil(self.per_epoch / self.obj_tr.batch))

    def show_on(self, progress: Progress | None, state: TrainState) -> None:
        """Add this run's task to a rich progress display (``None``: no display)."""
        if progress is not None:
            self.progress = progress
            self.task = progress.add_task(
                f"train {self.data.name}", total=self.train.epochs, completed=state.epoch
            )

    def validate(self) -> float:
        """The validation loss of the current weights (the network in eval mode)."""
        return self.obj_val.evaluate(self.net, _val_limit(self.obj_val, self.train))

    def epoch(self, state: TrainState) -> EpochMetrics:
        """Train one epoch at its scheduled rate, validate, and record it in ``state``.

        Raises:
            TrainingError: the training or validation loss became non-finite.
        """
        t0 = time.perf_counter()
        lr = scheduled_lr(self.train, state.epoch, state.seconds)
        for group in self.opt.param_groups:
            group["lr"] = lr
        train_loss = self._train_pass(state.epoch + 1)
        self.net.eval()
        val_loss = self.validate()
        if not math.isfinite(val_loss):
            raise TrainingError(
                f"skill {self.data.name!r}: the validation loss became {val_loss} "
                f"in epoch {state.epoch + 1}"
            )
        state.epoch += 1
        if val_loss < state.best_val:
            if val_loss < state.best_val * (1 - self.train.min_delta):
                state.last_improvement = state.epoch
            state.best_val, state.best_train, state.best_epoch = val_loss, train_loss, state.epoch
            state.best_weights = _clone_weights(self.net)
        seconds = time.perf_counter() - t0
        state.seconds += seconds
        m: EpochMetrics = {
            "epoch": state.epoch,
            "train_loss": train_loss,
            "val_loss": val_loss,
            "lr": float(self.opt.param_groups[0]["lr"]),
            "seconds": seconds,
        }
        state.metrics.append(m)
        if self.progress is not None and self.task is not None:
            self.progress.update(
                self.task,
                completed=state.epoch,
                description=(
                    f"train {self.data.name} epoch {state.epoch} loss {train_loss:.4g} val {val_loss:.4g}"
                ),
            )
        return m

    def _train_pass(self, epoch: int) -> float:
        """One pass of Adamax steps over the epoch's shuffled mini-batches; the mean training loss."""
        self.net.train()
        tot = 0.0
        for sel in self.obj_tr.batches(self.gen, self.per_epoch):
            loss = self.obj_tr.loss(self.net, sel)
            if not torch.isfinite(loss):
                raise TrainingError(
                    f"skill {self.data.name!r}: the training loss became {float(loss)} "
                    f"in epoch {epoch}; "
                    f"lower train.lr (now {self.train.lr}) or check the data"
                )
            self.opt.zero_grad(set_to_none=True)
            loss.backward()  # type: ignore[no-untyped-call]
            self.opt.step()
            tot += float(loss.detach()) * sel.shape[0]
            if self.progress is not None and self.task is not None:
                self.progress.advance(self.task, 1.0 / self.n_batches)
        return tot / self.per_epoch


def _stop_reason(state: TrainState, train: TrainConfig) -> str | None:
    """Why the run stops after ``state.epoch`` epochs (``None``: it goes on).

    The time budget counts the run's training seconds (``state.seconds``), those
    before an interruption included.
    """
    if state.epoch >= train.epochs:
        return "epochs"
    if state.epoch > 0 and state.epoch - state.last_improvement >= train.patience:
        return "plateau"
    if train.max_seconds is not None and state.seconds >= train.max_seconds:
        return "max_seconds"
    return None


def load_trained(out_dir: Path) -> tuple[FieldSpec, StableVectorField]:
    """Read a trained skill back: its :class:`FieldSpec` and the float32 field (eval mode).

    Raises:
        ArtifactError: missing or malformed files.
    """
    try:
        spec = FieldSpec.from_dict(json.loads((out_dir / SPEC_FILE).read_text()))
        weights = load_file(str(out_dir / MODEL_FILE))
    except (OSError, ValueError) as exc:
        raise ArtifactError(
            f"{out_dir}: cannot read the trained model ({exc}); re-run `lieskill train`"
        ) from exc
    prev = torch.get_default_dtype()
    torch.set_default_dtype(torch.float32)
    try:
        net = StableVectorField(spec)
    finally:
        torch.set_default_dtype(prev)
    try:
        net.load_state_dict(weights, strict=True)
    except RuntimeError as exc:
        raise ArtifactError(
            f"{out_dir / MODEL_FILE}: weights do not match {SPEC_FILE} ({exc})"
        ) from exc
    net.eval()
    return spec, net
