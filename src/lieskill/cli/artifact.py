"""`lieskill` commands of the artifact area: package, package-task, keygen, info, rollout, verify.

The commands parse their options, call :mod:`lieskill.artifacts` and print what it returns.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal, cast

import numpy as np
import typer

from lieskill.cli.app import app
from lieskill.errors import ConfigError, ModelError

if TYPE_CHECKING:
    from lieskill.runtime import Skill, Task

__all__ = ["app", "parse_pose", "plain"]

Artifact_ = Annotated[
    Path, typer.Argument(help="Artifact folder (artifacts/<name>/) or <name>.lieskill file.")
]


def _echo(msg: str) -> None:
    typer.echo(msg)


def parse_pose(
    text: str, option: str, sizes: tuple[int, ...] = (7,), what: str = "x,y,z,qx,qy,qz,qw"
) -> list[float]:
    """Parse ``"x,y,z,qx,qy,qz,qw"`` (comma or space separated) into floats.

    Args:
        text: the option's value.
        option: the option's name (for the message).
        sizes: the accepted counts.
        what: what the numbers are (for the message).

    Raises:
        ConfigError: wrong count or not numbers.
    """
    parts = [p for p in text.replace(",", " ").split() if p]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ConfigError(f"{option}: {text!r} is not a list of numbers ({what})") from None
    if len(vals) not in sizes or not all(np.isfinite(vals)):
        want = " or ".join(str(s) for s in sizes)
        raise ConfigError(f"{option}: needs {want} finite numbers ({what}), got {len(vals)}: {text!r}")
    return vals


def _state_sizes(skill: Skill) -> tuple[tuple[int, ...], str]:
    """The ``--start`` counts a skill accepts and what they are, from its own state size."""
    name = skill.group.name
    if name.startswith("se3"):
        k = skill.gripper_dims
        if k:
            return (7, 7 + k), f"x,y,z,qx,qy,qz,qw (+ {k} gripper values) for this {name} skill"
        return (7,), f"x,y,z,qx,qy,qz,qw for this {name} skill"
    if name == "so3":
        return (4,), "qx,qy,qz,qw for this so3 (orientation-only) skill"
    return (skill.state_dim,), f"the {skill.state_dim} coordinates of this {name} skill"


# ---------------------------------------------------------------------- package
Train_ = Annotated[
    Path,
    typer.Argument(
        help="A workspace (runs the package stages of `lieskill run`) "
        "or a trained skill folder (skills/<name>/)."
    ),
]
Data_ = Annotated[
    Path | None,
    typer.Option("--data", help="Its skill data (segments/skills/<name>/); default: the workspace's."),
]
Out_ = Annotated[Path | None, typer.Option("--out", help="Artifacts folder; default: WORKSPACE/artifacts.")]
Report_ = Annotated[Path | None, typer.Option("--report", help="Report folder to bundle.")]
Workspace_ = Annotated[
    Path | None,
    typer.Option("--workspace", help="Workspace whose config and sources to record (default: detected)."),
]
Tasks_ = Annotated[
    bool, typer.Option("--tasks/--no-tasks", help="Also package the workspace's tasks that are complete.")
]
Force_ = Annotated[bool, typer.Option("--force", help="Workspace: rerun even if up to date.")]
Sign_ = Annotated[
    Path | None,
    typer.Option("--sign", help="Sign the artifacts with this Ed25519 private key (lieskill keygen)."),
]


@app.command("package")
def package_command(
    train_dir: Train_ = Path("."),
    data: Data_ = None,
    out: Out_ = None,
    report: Report_ = None,
    workspace: Workspace_ = None,
    tasks: Tasks_ = True,
    force: Force_ = False,
    sign: Sign_ = None,
) -> None:
    """Package skills as artifacts/<name>/ and <name>.lieskill (manifest, weights, config, report).

    Given a workspace, runs its package stages (skills and tasks, cached like `lieskill run`);
    given a train folder, packages that skill (recording its workspace's config and inputs
    when it lies in one, so that `lieskill verify` can re-run it). With --sign KEY the
    manifests are signed (for a workspace: as if package.sign_key were KEY for this run).
    """
    from lieskill.artifacts.packaging import package_tasks_of, plan_package, run_package_stages
    from lieskill.pipeline.workspace import CONFIG_FILE

    if sign is not None:
        from lieskill.runtime.signing import load_private_key

        load_private_key(sign)  # a bad key fails before anything runs
        sign = sign.resolve()
    if (train_dir / CONFIG_FILE).is_file():
        from lieskill.cli.pipeline import _run

        if sign is None:
            _run(train_dir, None, force, "package")
        else:
            run_package_stages(train_dir, force, sign, _echo)
        return
    job = plan_package(train_dir, data=data, out=out, report=report, workspace=workspace, sign_key=sign)
    folder = job.run()
    _echo(f"packaged {folder} and {folder.with_name(folder.name + '.lieskill')}")
    if job.workspace is None:
        _echo("note: no workspace recorded; `lieskill verify` cannot re-run this artifact")
    elif tasks:
        package_tasks_of(job.workspace, job.out, train_dir.resolve().name, _echo, job.sign_key)


@app.command("keygen")
def keygen_command(
    out: Annotated[Path, typer.Option("--out", help="Folder for the key pair.")],
    name: Annotated[str, typer.Option("--name", help="File name of the private key.")] = "lieskill_ed25519",
) -> None:
    """Create an Ed25519 key pair for signing artifacts: NAME (private, mode 0600) and NAME.pub."""
    from lieskill.runtime.signing import fingerprint, generate_keypair, public_key_bytes

    priv, pub = generate_keypair(out, name)
    _echo(f"wrote {priv} (private, mode 600: keep it secret) and {pub} (give it to who loads your skills)")
    _echo(f"fingerprint {fingerprint(public_key_bytes(pub))}")


@app.command("package-task")
def package_task_command(
    name: Annotated[str, typer.Argument(help="Task name.")],
    skills: Annotated[list[Path], typer.Argument(help="Skill artifact folders, in execution order.")],
    out: Annotated[Path, typer.Option("--out", help="Artifacts folder.")],
    tolerance: Annotated[
        list[float] | None, typer.Option("--tolerance", help="Switching tolerance (one, or one per skill).")
    ] = None,
    sign: Annotated[
        Path | None, typer.Option("--sign", help="Sign the task with this Ed25519 private key.")
    ] = None,
) -> None:
    """Package skill artifacts as one task (skills in order, each with its switching tolerance)."""
    from lieskill.stages.package import package_task

    tols: float | list[float] = 0.01 if not tolerance else tolerance[0] if len(tolerance) == 1 else tolerance
    folder = package_task(name, skills, out, tolerances=tols, sign_key=sign)
    _echo(f"packaged task {folder} and {folder.with_name(folder.name + '.lieskill')}")


# ---------------------------------------------------------------------- info
def plain(value: object) -> str:
    """Artifact text made inert for the terminal: non-printable characters (ANSI escapes) shown escaped.

    Printed as a :class:`rich.text.Text`, it is never read as rich markup either.
    """
    from lieskill.artifacts.summary import fmt

    text = value if isinstance(value, str) else fmt(value)
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


Keys_ = Annotated[
    list[Path] | None,
    typer.Option("--key", help="Trusted Ed25519 public key (.pub); repeat for several. Unsigned is refused."),
]


@app.command("info")
def info_command(artifact: Artifact_, key: Keys_ = None) -> None:
    """Print an artifact's manifest as a readable summary (after verifying every hash and its signature)."""
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    from lieskill.artifacts.summary import summarize
    from lieskill.runtime import read_artifact

    art = read_artifact(artifact, key)  # every hash, the signature, the types of the fields read below
    summary = summarize(art, artifact, trusted=bool(key))
    t = Table(title=Text(plain(summary.title)), show_header=False, title_justify="left")
    t.add_column(style="bold cyan")
    t.add_column()
    for label, value in summary.rows:
        t.add_row(Text(plain(label)), Text(plain(value)))
    Console().print(t)


# ---------------------------------------------------------------------- rollout
Start_ = Annotated[
    str,
    typer.Option(
        "--start", help="Start state: x,y,z,qx,qy,qz,qw (SE3), qx,qy,qz,qw (SO3), or n numbers (Rⁿ)."
    ),
]
RolloutOut_ = Annotated[Path, typer.Option("--out", help="Output: .csv, .mcap, or a folder (rosbag2, MCAP).")]
Gripper_ = Annotated[str | None, typer.Option("--gripper", help="Start gripper value(s), comma separated.")]
Target_ = Annotated[
    str | None, typer.Option("--target", help="Retarget: new x_H as x,y,z,qx,qy,qz,qw (or x,y,z).")
]
Dt_ = Annotated[float, typer.Option("--dt", min=1e-6, help="Step (s).")]
Steps_ = Annotated[int, typer.Option("--steps", min=0, help="Number of steps.")]
Mode_ = Annotated[str, typer.Option("--mode", help="open_loop or reactive.")]


def _check_rollout_out(out: Path) -> None:
    """Refuse an ``--out`` rollout cannot write, or a folder it did not write (it would replace it)."""
    if out.suffix not in (".csv", ".mcap", "") and not out.is_dir():
        raise ConfigError(f"--out: {out} must end in .csv or .mcap, or be a folder (rosbag2)")
    bag_out = out.suffix not in (".csv", ".mcap")
    if bag_out and out.is_dir() and any(out.iterdir()) and not (out / "metadata.yaml").is_file():
        raise ConfigError(
            f"--out: {out} is a folder that is not a rosbag2 recording; rollout replaces only its own "
            "outputs; give a new folder, a .csv or a .mcap"
        )


def _start_state(
    obj: Skill | Task, start: str, gripper: str | None, target: str | None
) -> tuple[Skill | Task, list[float], list[float] | None]:
    """(the artifact retargeted by ``--target``, the ``--start`` state, the ``--gripper`` values), checked."""
    from lieskill.runtime import Skill

    first = obj if isinstance(obj, Skill) else obj.skills[0]
    sizes, what = _state_sizes(first)
    x0 = parse_pose(start, "--start", sizes, what)
    grip = parse_pose(gripper, "--gripper", tuple(range(1, 17)), "gripper values") if gripper else None
    if grip is not None and first.gripper_dims != len(grip):
        raise ConfigError(
            f"--gripper: this artifact has {first.gripper_dims} gripper dims, got {len(grip)} values"
        )
    if target is not None:
        if not isinstance(obj, Skill):
            raise ConfigError("--target: retargeting applies to a skill, not a task")
        tsizes = (3, 7) if first.state_dim >= 7 else sizes
        obj = obj.retarget(parse_pose(target, "--target", tsizes, "x,y,z or " + what))
    try:
        first.state(x0, grip)  # every input is checked before anything is written
    except ModelError as exc:
        raise ConfigError(f"--start: {exc}") from None
    return obj, x0, grip


@app.command("rollout")
def rollout_command(
    artifact: Artifact_,
    start: Start_,
    out: RolloutOut_,
    gripper: Gripper_ = None,
    target: Target_ = None,
    dt: Dt_ = 0.01,
    steps: Steps_ = 1000,
    mode: Mode_ = "open_loop",
) -> None:
    """Execute a skill or task from a start pose and write the trajectory (CSV or ROS 2 MCAP)."""
    from lieskill.artifacts.export import roll_out, write_trajectory
    from lieskill.runtime import load

    if mode not in ("open_loop", "reactive"):
        raise ConfigError(f"--mode: got {mode!r}; allowed: open_loop, reactive")
    _check_rollout_out(out)
    obj, x0, grip = _start_state(load(artifact), start, gripper, target)
    traj = roll_out(obj, x0, grip, dt, steps, cast(Literal["open_loop", "reactive"], mode))
    if not traj.finite:
        raise ModelError(f"the rollout from {start!r} left the finite numbers; nothing was written to {out}")
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix != ".csv" and not traj.has_poses:
        raise ConfigError(f"--out: MCAP poses need an SE(3) skill; {traj.group} rolls out to CSV only")
    write_trajectory(out, traj)
    d = traj.final_distance
    tail = "" if d is None else f", final distance to x_H {d:.4g}"
    _echo(f"wrote {steps + 1} states ({steps * dt:.3g} s) to {out}{tail}")


# ---------------------------------------------------------------------- verify
VerifyWorkspace_ = Annotated[
    Path | None,
    typer.Option(
        "--workspace", help="Where to find the recorded inputs (by sha256); default: the recorded one."
    ),
]
Tolerant_ = Annotated[
    bool,
    typer.Option("--tolerant", help="Compare metrics within the recorded tolerances, not weight hashes."),
]
Keep_ = Annotated[
    Path | None, typer.Option("--keep", help="Re-run in this folder (new or empty) and keep it.")
]


@app.command("verify")
def verify_command(
    artifact: Artifact_,
    workspace: VerifyWorkspace_ = None,
    tolerant: Tolerant_ = False,
    keep: Keep_ = None,
    key: Keys_ = None,
) -> None:
    """Re-run the recorded pipeline from the recorded inputs and compare; exit 1 when anything differs."""
    from lieskill.artifacts.verify import verify_artifact

    result = verify_artifact(artifact, workspace, tolerant=tolerant, keep=keep, echo=_echo, trusted_keys=key)
    for line in result.lines:
        _echo(line)
    if not result.ok:
        _echo(f"verify: NOT reproduced: {result.cause}")
        raise typer.Exit(1)
    _echo("verify: reproduced")
