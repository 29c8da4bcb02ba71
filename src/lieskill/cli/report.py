"""`lieskill` commands of the report area (registered on the root app).

``lieskill report TRAIN_DIR --data SKILLDATA_DIR --out DIR`` regenerates one
skill's report from a trained run, without retraining.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from lieskill.cli.app import app
from lieskill.errors import InputError

__all__ = ["app"]


@app.command("report")
def report_command(
    train_dir: Annotated[
        Path, typer.Argument(help="The skill's train output folder (model.safetensors, ...).")
    ],
    data: Annotated[Path, typer.Option("--data", help="The skill's data folder (segments/skills/<skill>).")],
    out: Annotated[Path, typer.Option("--out", help="Report folder to write (replaced atomically).")],
    n_random: Annotated[
        int, typer.Option("--n-random", min=1, help="Random starts for the convergence rate.")
    ] = 1000,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the evaluation's random draws.")] = 0,
) -> None:
    """Write a skill's report: index.html, PNG figures, metrics.json and rollouts.rrd."""
    from lieskill.reports.report import report_skill
    from lieskill.stages.skilldata import SkillData

    if not (train_dir / "field_spec.json").is_file():
        raise InputError(f"{train_dir}: not a train output folder (no field_spec.json); run `lieskill train`")
    skill = SkillData.load(data)
    rep = report_skill(train_dir, skill, out, n_random=n_random, seed=seed, progress=typer.echo)
    v = rep["verdict"]
    typer.echo(f"{'PASS' if v['ok'] else 'FAIL'}: {v['text']}")
    for w in v["failures"] + v["warnings"]:
        typer.echo(f"  - {w}")
    typer.echo(f"wrote {out / 'index.html'}")
