"""`lieskill` commands of the report area (registered on the root app).

``lieskill report [WORKSPACE]`` runs the report stages of the workspace's pipeline;
``lieskill report TRAIN_DIR --data SKILLDATA_DIR --out DIR`` regenerates one skill's
report from a trained run. Neither retrains.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lieskill.cli.app import app
from lieskill.errors import InputError
from lieskill.stages.reported import SkillReportDir
from lieskill.stages.trained import TrainedSkillDir

__all__ = ["app"]


@app.command("report")
def report_command(
    path: Annotated[
        Path,
        typer.Argument(
            help="A workspace (runs the report stages of `lieskill run`) or a skill's train output folder."
        ),
    ] = Path("."),
    data: Annotated[
        Path | None,
        typer.Option("--data", help="With a train folder: the skill's data (segments/skills/<skill>)."),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="With a train folder: report folder to write (replaced atomically)."),
    ] = None,
    n_random: Annotated[
        int, typer.Option("--n-random", min=1, help="Random starts for the convergence rate.")
    ] = 1000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the evaluation's random draws.")] = 0,
    force: Annotated[bool, typer.Option("--force", help="Workspace: rerun even if up to date.")] = False,
) -> None:
    """Write skill reports: index.html, PNG figures, metrics.json and rollouts.rrd (no retraining)."""
    from lieskill.pipeline.workspace import CONFIG_FILE

    if (path / CONFIG_FILE).is_file():
        from lieskill.cli.pipeline import _run

        _run(path, None, force, "report")
        return
    from lieskill.reports.report import report_skill
    from lieskill.stages.skilldata import SkillData

    if not TrainedSkillDir(path).is_trained():
        raise InputError(
            f"{path}: neither a workspace ({CONFIG_FILE}) nor a train output folder "
            f"({TrainedSkillDir.SPEC}); run `lieskill train` first"
        )
    if data is None or out is None:
        raise InputError(f"{path}: a train folder needs --data SKILLDATA_DIR and --out DIR")
    from lieskill.runtime import VelocityLimits
    from lieskill.stages.package import velocity_limits

    skill = SkillData.load(data)
    lim = velocity_limits(skill)  # the package stage's defaults: what an artifact of it records
    limits = VelocityLimits(linear=lim.linear, angular=lim.angular, gripper=lim.gripper)
    rep = report_skill(
        path, skill, out, n_random=n_random, seed=seed, progress=typer.echo, velocity_limits=limits
    )
    v = rep.verdict
    typer.echo(f"{v.status}: {v.text}")
    for w in v.failures + v.warnings:
        typer.echo(f"  - {w}")
    typer.echo(f"wrote {SkillReportDir(out).html}")
