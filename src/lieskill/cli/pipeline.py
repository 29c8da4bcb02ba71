"""`lieskill` commands of the pipeline area: init, schema, run, prepare, segment, train, sweep, demo.

``run`` and ``train`` take ``--executor local|ray`` and ``--ray-address``
(:mod:`lieskill.pipeline.executor`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated

import typer

from lieskill.cli.app import app, command_line
from lieskill.errors import ConfigError

__all__ = ["app"]

Workspace_ = Annotated[Path, typer.Argument(help="Workspace folder.")]
Force = Annotated[bool, typer.Option("--force", help="Rerun even if up to date (training starts fresh).")]
Wait = Annotated[
    bool,
    typer.Option(
        "--wait", help="If another lieskill process is writing the workspace, wait for it instead of failing."
    ),
]


def _echo(msg: str) -> None:
    typer.echo(msg)


Executor_ = Annotated[
    str | None,
    typer.Option(
        "--executor",
        help="Where the train and report stages run: local (this process) or ray (Ray tasks; "
        "needs `pip install 'lieskill[ray]'`). Default: run.executor of lieskill.yaml (local).",
    ),
]
RayAddress = Annotated[
    str | None,
    typer.Option(
        "--ray-address",
        help="The Ray cluster to join (else RAY_ADDRESS, else run.ray.address; none: a local Ray "
        "instance for this run). The workspace must be at the same path on every node.",
    ),
]


def _run(
    workspace: Path,
    only: set[str] | None,
    force: bool,
    prefix: str | None = None,
    wait: bool = False,
    executor: str | None = None,
    ray_address: str | None = None,
) -> None:
    """Run the workspace's stages holding its lock (``only``/``prefix``: ``--stage`` values)."""
    from lieskill.pipeline import Workspace
    from lieskill.pipeline.wslock import workspace_lock

    ws = Workspace.open(workspace)  # the one-line "no workspace config here" error
    with workspace_lock(ws.root, wait=wait, command=command_line(), echo=_echo):
        _run_locked(workspace, only, force, prefix, executor, ray_address)


def _run_locked(
    workspace: Path,
    only: set[str] | None,
    force: bool,
    prefix: str | None,
    executor: str | None = None,
    ray_address: str | None = None,
) -> None:
    from lieskill.pipeline import Workspace, build_stages, run_stages
    from lieskill.pipeline.executor import make_executor
    from lieskill.pipeline.stages import select_stages

    ws = Workspace.open(workspace)
    cfg = ws.config()
    stages = build_stages(ws, cfg, _echo, resume=not force)
    requested = [prefix] if prefix is not None else sorted(only) if only else []
    selected = select_stages(stages, requested, cfg) if requested else None
    t0 = time.perf_counter()
    with make_executor(executor, ray_address, cfg.run, _echo) as ex:
        outcomes = run_stages(stages, ws.lock_path, _echo, force=force, only=selected, executor=ex)
    ran = sum(o.ran for o in outcomes)
    took = time.perf_counter() - t0
    _echo(f"{ran} of {len(outcomes)} stages ran in {took:.1f} s; lock: {ws.lock_path}")


@app.command("init")
def init_command(
    directory: Annotated[Path, typer.Argument(help="Workspace folder to create.")],
    example: Annotated[str | None, typer.Option("--example", help="Embedded example: swipe or door.")] = None,
    demos: Annotated[int | None, typer.Option("--demos", min=1, help="Example demos.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Overwrite lieskill.yaml.")] = False,
    wait: Wait = False,
) -> None:
    """Create a workspace: lieskill.yaml (and the example's demo files in sources/)."""
    from lieskill.pipeline.examples import init_workspace
    from lieskill.pipeline.wslock import workspace_lock

    _make_root(directory)
    with workspace_lock(directory, wait=wait, command=command_line(), echo=_echo):
        path = init_workspace(directory, example, demos, overwrite=force)
    extra = f" and the {example} demos in {directory / 'sources'}" if example else ""
    _echo(f"wrote {path}{extra}")


@app.command("schema")
def schema_command() -> None:
    """Print the JSON schema of lieskill.yaml (for editors)."""
    from lieskill.schemas.config import config_schema

    typer.echo(json.dumps(config_schema(), indent=2))


@app.command("run")
def run_command(
    workspace: Workspace_ = Path("."),
    force: Annotated[bool, typer.Option("--force", help="Rerun every stage.")] = False,
    stage: Annotated[
        list[str] | None,
        typer.Option(
            "--stage",
            help="Only these stages (repeatable): a stage name (train:NAME, report:NAME, …) "
            "or a group (ingest, prepare, segment, train, report, package).",
        ),
    ] = None,
    wait: Wait = False,
    executor: Executor_ = None,
    ray_address: RayAddress = None,
) -> None:
    """Run the stale stages in order; say for each why it runs or that it is up to date."""
    only = set(stage) if stage else None
    _run(workspace, only, force, wait=wait, executor=executor, ray_address=ray_address)


@app.command("prepare")
def prepare_command(workspace: Workspace_ = Path("."), force: Force = False, wait: Wait = False) -> None:
    """Savitzky-Golay smoothing and velocities of the demo store (prepared/)."""
    _run(workspace, None, force, "prepare", wait=wait)


@app.command("segment")
def segment_command(workspace: Workspace_ = Path("."), force: Force = False, wait: Wait = False) -> None:
    """Cut the prepared demos into skills; write proposals and skill data (segments/)."""
    _run(workspace, None, force, "segment", wait=wait)


@app.command("train")
def train_command(
    workspace: Workspace_ = Path("."),
    skill: Annotated[str | None, typer.Option("--skill", help="Only this skill.")] = None,
    force: Force = False,
    wait: Wait = False,
    executor: Executor_ = None,
    ray_address: RayAddress = None,
) -> None:
    """Train the workspace's skills (skills/<name>/): one after another, or as Ray tasks at once."""
    if skill is not None:
        _run(workspace, {f"train:{skill}"}, force, wait=wait, executor=executor, ray_address=ray_address)
    else:
        _run(workspace, None, force, "train", wait=wait, executor=executor, ray_address=ray_address)


@app.command("sweep")
def sweep_command(
    workspace: Workspace_ = Path("."),
    grid: Annotated[
        Path,
        typer.Option(
            "--grid",
            help="The sweep file: skill, search (grid|random), samples, seed, metric and params "
            "(model.*/train.* key → list of values or {uniform|loguniform|randint: [low, high]}).",
        ),
    ] = Path("sweep.yaml"),
    skill: Annotated[
        str | None, typer.Option("--skill", help="The skill swept (else the file's skill).")
    ] = None,
    ray_address: RayAddress = None,
    wait: Wait = False,
) -> None:
    """Train and report one skill under many configurations (Ray Tune); table, plot, a suggestion.

    Writes sweeps/<skill>/ (trials.csv, trials.png, trial-NNN/, suggestion.yaml); lieskill.yaml
    is never changed.
    """
    from lieskill.pipeline import Workspace
    from lieskill.pipeline.wslock import workspace_lock

    ws = Workspace.open(workspace)
    with workspace_lock(ws.root, wait=wait, command=command_line(), echo=_echo):
        _sweep_locked(ws.root, grid, skill, ray_address)


def _sweep_locked(root: Path, grid: Path, skill: str | None, ray_address: str | None) -> None:
    from lieskill.pipeline import Workspace, build_stages, run_stages
    from lieskill.pipeline.executor import ray_address as resolve_address
    from lieskill.pipeline.executor import require_ray
    from lieskill.pipeline.sweep import format_table, plan_trials, run_sweep
    from lieskill.schemas.sweep import load_sweep

    ws = Workspace.open(root)
    cfg = ws.config()
    sweep = load_sweep(grid)
    names = [s.name for s in cfg.skills]
    name = skill or sweep.skill or (names[0] if len(names) == 1 else None)
    if name is None:
        raise ConfigError(
            f"{grid}: skill: the workspace has {len(names)} skills ({', '.join(names)}); name one"
        )
    if name not in names:
        src = "--skill" if skill else f"{grid}: skill"
        raise ConfigError(f"{src}: {name!r} is no skill of the workspace (its skills: {', '.join(names)})")
    require_ray("lieskill sweep")
    trials = plan_trials(sweep, cfg, name, str(grid))  # every trial valid before anything runs
    stages = build_stages(ws, cfg, _echo)
    by_name = {s.name: s for s in stages}
    need: set[str] = set()
    todo = list(by_name[f"train:{name}"].deps)
    while todo:  # the stages the skill's training reads, transitively
        dep = todo.pop()
        if dep not in need:
            need.add(dep)
            todo.extend(by_name[dep].deps)
    run_stages(stages, ws.lock_path, _echo, only=need)
    res = run_sweep(ws, cfg, sweep, name, str(grid), _echo, resolve_address(ray_address, cfg.run), trials)
    for line in format_table(res.rows, sweep.metric, res.best):
        _echo(line)
    failed = sum(bool(r.error) for r in res.rows)
    _echo(
        f"sweep: {len(res.rows)} trials in {res.seconds:.1f} s ({failed} failed); "
        f"table {res.out_dir / 'trials.csv'}, plot {res.out_dir / 'trials.png'}"
    )
    if res.best is None:
        _echo("sweep: no stable trial finished: no suggestion (lieskill.yaml unchanged)")
    else:
        _echo(
            f"sweep: suggestion (trial {res.best}, not applied; lieskill.yaml unchanged): "
            f"{res.out_dir / 'suggestion.yaml'}"
        )


@app.command("demo")
def demo_command(
    example: Annotated[str, typer.Option("--example", help="swipe or door.")] = "swipe",
    out: Annotated[
        Path | None, typer.Option("--out", help="Workspace folder (default ./lieskill-<example>).")
    ] = None,
    demos: Annotated[int | None, typer.Option("--demos", min=1, help="Number of demos.")] = None,
    budget: Annotated[
        float | None, typer.Option("--budget", min=1.0, help="Training seconds per skill.")
    ] = None,
    epochs: Annotated[int | None, typer.Option("--epochs", min=1, help="Epochs per skill.")] = None,
    random_starts: Annotated[
        int | None,
        typer.Option("--random-starts", min=1, help="Random starts of the report's stability check."),
    ] = None,
    sim: Annotated[
        bool,
        typer.Option("--sim", help="Reports also run the skills on a simulated Panda (report.sim)."),
    ] = False,
    wait: Wait = False,
) -> None:
    """Init + generate the example's demos + run every stage, with progress output."""
    from lieskill.pipeline.examples import EXAMPLE_NAMES, example_config, init_workspace
    from lieskill.pipeline.workspace import CONFIG_FILE

    if example not in EXAMPLE_NAMES:
        raise ConfigError(f"--example: got {example!r}; allowed: {list(EXAMPLE_NAMES)}")
    from lieskill.pipeline.wslock import workspace_lock

    if sim:
        from lieskill.sim.bullet import bullet

        bullet()  # without PyBullet: one line saying how to install it, before any training
    root = out or Path(f"lieskill-{example}")
    t0 = time.perf_counter()
    _make_root(root)
    with workspace_lock(root, wait=wait, command=command_line(), echo=_echo):
        if not (root / CONFIG_FILE).exists():
            _echo(f"demo: generating the {example} example in {root / 'sources'} ...")
            cfg = example_config(example, budget, epochs, random_starts)
            if sim:
                cfg = cfg.model_copy(update={"report": cfg.report.model_copy(update={"sim": True})})
            init_workspace(root, example, demos, config=cfg)
            _echo(f"demo: wrote {root / CONFIG_FILE} ({time.perf_counter() - t0:.1f} s)")
        else:
            _echo(f"demo: reusing the workspace {root}")
            if sim:
                _echo("demo: --sim applies to a new workspace; here set report.sim: true in lieskill.yaml")
        _run_locked(root, None, False, None)
    _echo(f"demo: done in {time.perf_counter() - t0:.1f} s; skills in {root / 'skills'}")


def _make_root(root: Path) -> None:
    """Create a new workspace folder (a file system refusal is one line)."""
    from lieskill.pipeline.storage import storage_error

    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        err = storage_error(exc)
        if err is None:
            raise
        raise err from None
