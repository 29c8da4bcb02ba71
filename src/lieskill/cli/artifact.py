"""`lieskill` commands of the artifact area: package, package-task, info, rollout, verify."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from lieskill.cli.app import app
from lieskill.errors import ConfigError, InputError, ModelError

__all__ = ["app", "parse_pose", "write_csv", "write_mcap"]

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


def _state_sizes(skill: Any) -> tuple[tuple[int, ...], str]:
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
def _workspace_of(train_dir: Path) -> Path | None:
    """The workspace a ``skills/<name>/`` folder belongs to, if any."""
    root = train_dir.resolve().parent.parent
    return (
        root if (root / "lieskill.yaml").is_file() and train_dir.resolve().parent.name == "skills" else None
    )


def _workspace_inputs(root: Path) -> tuple[dict[str, Any], dict[str, Path], str | None, tuple[str, str]]:
    """(config dump, recorded inputs, segments key, frame ids), as the package stage records them."""
    from lieskill.pipeline import Workspace

    ws = Workspace.open(root)
    cfg = ws.config()
    sources: dict[str, Path] = {}
    for p in ws.source_paths(cfg):
        sources[_rel(p, ws.root)] = p
    seg_key = cfg.segment.segments_file
    if seg_key:
        sources[seg_key] = ws.resolve(seg_key)
    frames = (cfg.package.frame_id, cfg.package.child_frame_id)
    return cfg.model_dump(mode="json"), sources, seg_key, frames


def _rel(p: Path, root: Path) -> str:
    try:
        return Path(p).resolve().relative_to(root).as_posix()
    except ValueError:
        return str(p)


@app.command("package")
def package_command(
    train_dir: Annotated[
        Path,
        typer.Argument(
            help="A workspace (runs the package stages of `lieskill run`) "
            "or a trained skill folder (skills/<name>/)."
        ),
    ] = Path("."),
    data: Annotated[
        Path | None,
        typer.Option("--data", help="Its skill data (segments/skills/<name>/); default: the workspace's."),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Artifacts folder; default: WORKSPACE/artifacts.")
    ] = None,
    report: Annotated[Path | None, typer.Option("--report", help="Report folder to bundle.")] = None,
    workspace: Annotated[
        Path | None,
        typer.Option("--workspace", help="Workspace whose config and sources to record (default: detected)."),
    ] = None,
    tasks: Annotated[
        bool, typer.Option("--tasks/--no-tasks", help="Also package the workspace's tasks that are complete.")
    ] = True,
    force: Annotated[bool, typer.Option("--force", help="Workspace: rerun even if up to date.")] = False,
    sign: Annotated[
        Path | None,
        typer.Option("--sign", help="Sign the artifacts with this Ed25519 private key (lieskill keygen)."),
    ] = None,
) -> None:
    """Package skills as artifacts/<name>/ and <name>.lieskill (manifest, weights, config, report).

    Given a workspace, runs its package stages (skills and tasks, cached like `lieskill run`);
    given a train folder, packages that skill (recording its workspace's config and inputs
    when it lies in one, so that `lieskill verify` can re-run it). With --sign KEY the
    manifests are signed (for a workspace: as if package.sign_key were KEY for this run).
    """
    from lieskill.pipeline.workspace import CONFIG_FILE
    from lieskill.stages.package import package_skill
    from lieskill.stages.skilldata import SkillData

    if sign is not None:
        from lieskill.runtime.signing import load_private_key

        load_private_key(sign)  # a bad key fails before anything runs
        sign = sign.resolve()
    if (train_dir / CONFIG_FILE).is_file():
        from lieskill.cli.pipeline import _run

        if sign is None:
            _run(train_dir, None, force, "package")
        else:
            _run_signed(train_dir, force, sign)
        return
    if not (train_dir / "field_spec.json").is_file():
        raise InputError(
            f"{train_dir}: neither a workspace ({CONFIG_FILE}) nor a train output folder (field_spec.json); "
            "run `lieskill train` first"
        )

    root = workspace.resolve() if workspace is not None else _workspace_of(train_dir)
    name = train_dir.resolve().name
    if data is None:
        if root is None:
            raise InputError(f"{train_dir}: not inside a workspace; pass --data SKILLDATA_DIR")
        data = root / "segments" / "skills" / name
    if out is None:
        if root is None:
            raise InputError(f"{train_dir}: not inside a workspace; pass --out DIR")
        out = root / "artifacts"
    kw: dict[str, Any] = {"sign_key": sign}
    if root is not None:
        cfg, sources, seg_key, frames = _workspace_inputs(root)
        kw |= {"config": cfg, "sources": sources, "segments_key": seg_key}
        kw |= {"frame_id": frames[0], "child_frame_id": frames[1]}
        kw["limits"] = cfg.get("package", {}).get("velocity_limits")
        key = cfg.get("package", {}).get("sign_key")
        if sign is None and key:
            kw["sign_key"] = Path(key) if Path(key).is_absolute() else root / key
    if report is None and root is not None and (root / "reports" / name / "index.html").is_file():
        report = root / "reports" / name
    folder = package_skill(train_dir, SkillData.load(data), out, report_dir=report, **kw)
    _echo(f"packaged {folder} and {folder.with_name(folder.name + '.lieskill')}")
    if root is None:
        _echo("note: no workspace recorded; `lieskill verify` cannot re-run this artifact")
    elif tasks:
        _package_workspace_tasks(root, out, name, kw["sign_key"])


def _run_signed(root: Path, force: bool, key: Path) -> None:
    """The workspace's package stages with ``package.sign_key`` set to ``key`` for this run."""
    from lieskill.pipeline import Workspace, build_stages, run_stages

    ws = Workspace.open(root)
    cfg = ws.config()
    cfg = cfg.model_copy(update={"package": cfg.package.model_copy(update={"sign_key": str(key)})})
    stages = build_stages(ws, cfg, _echo)
    only = {s.name for s in stages if s.name == "package" or s.name.startswith("package:")}
    outcomes = run_stages(stages, ws.lock_path, _echo, force=force, only=only)
    _echo(f"{sum(o.ran for o in outcomes)} of {len(outcomes)} stages ran; signed with {key}")


def _package_workspace_tasks(root: Path, out: Path, skill: str, sign_key: Path | None = None) -> None:
    """Package the workspace's tasks that use ``skill`` once all their skills are packaged.

    Switching tolerances come from ``package.switch_tolerance`` in ``lieskill.yaml``: one
    number for every skill, or a mapping skill → number (default 0.01).
    """
    from lieskill.schemas.config import load_config
    from lieskill.stages.package import package_task

    cfg = load_config(root / "lieskill.yaml")
    for task in cfg.tasks:
        if skill not in task.skills:
            continue
        missing = [s for s in task.skills if not (out / s / "manifest.json").is_file()]
        if missing:
            _echo(f"task {task.name}: waiting for {', '.join(missing)} to be packaged")
            continue
        tols = [cfg.package.tolerance(s) for s in task.skills]
        if task.name in {s.name for s in cfg.skills}:
            _echo(f"task {task.name}: same name as a skill; not packaged (rename the task)")
            continue
        folder = package_task(
            task.name, [out / s for s in task.skills], out, tolerances=tols, sign_key=sign_key
        )
        _echo(f"packaged task {folder} and {folder.with_name(folder.name + '.lieskill')}")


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
def _fmt(v: Any, digits: int = 4) -> str:
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x, digits) for x in v) + "]"
    return str(v)


def _evaluator() -> str:
    """Which velocity evaluator a loaded skill uses on this machine."""
    import torch

    from lieskill.skill.native import kernel

    k = kernel(torch.float32)
    if k is None:
        return "torch (native kernel unavailable: no C compiler, or LIESKILL_NATIVE=0)"
    return f"native kernel ({'PyTorch BLAS' if k.gemm else 'own loops'}), {k.path}"


def plain(value: object) -> str:
    """Artifact text made inert for the terminal: non-printable characters (ANSI escapes) shown escaped.

    Printed as a :class:`rich.text.Text`, it is never read as rich markup either.
    """
    text = value if isinstance(value, str) else _fmt(value)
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

    from lieskill.runtime import read_artifact

    art = read_artifact(artifact, key)  # every hash, the signature, the types of the fields read below
    m = art.manifest
    con = Console()
    t = Table(
        title=Text(f"lieskill {plain(m['kind'])} {plain(repr(m['name']))}"),
        show_header=False,
        title_justify="left",
    )
    t.add_column(style="bold cyan")
    t.add_column()

    def row(label: object, value: object) -> None:
        t.add_row(Text(plain(label)), Text(plain(value)))

    row("artifact", f"{artifact}  (schema v{m['schema_version']}, lieskill {m.get('lieskill_version')})")
    row("integrity", f"ok: manifest and {len(m['files'])} files match their sha256")
    if art.signer is None:
        row("signature", "unsigned (anyone could have written it; sign with `lieskill package --sign KEY`)")
    else:
        trust = "a key given with --key" if key else "not checked against a trusted key (give --key PUB)"
        row("signature", f"valid, ed25519 key {art.signer[:16]}…; signer: {trust}")
    row("group / chart", f"{m['group']} / {m.get('chart')}")
    if m["kind"] == "skill":
        net = m["network"]
        fs = net["field_spec"]
        c = m.get("constraint") or {}
        row("primitive", str(m.get("primitive")))
        row("constraint", f"{c.get('kind')} (δ {c.get('delta')}, box {c.get('box')})")
        hidden = fs.get("hidden")
        hid = "×".join(map(str, hidden)) if isinstance(hidden, list) else hidden
        row(
            "network",
            f"ψ {hid} {fs.get('activation')}, K = {fs.get('steps')} Euler steps, "
            f"κ {fs.get('kappa')}; primitive net {fs.get('prim_hidden')}; "
            f"{net.get('param_count')} parameters",
        )
        tg = m["target"]
        frames = f"in {tg.get('frame_id', 'world')} → {tg.get('child_frame_id', 'end_effector')}"
        row("target x_H", f"{_fmt(tg['pose'])}  {frames}")
        if tg.get("gripper"):
            row("target gripper", _fmt(tg["gripper"]))
        if isinstance(m.get("normalisation"), dict):
            row("normalisation", f"scale {_fmt(m['normalisation'].get('scale'), 3)}")
        lim = m.get("limits")
        if isinstance(lim, dict):
            parts = [f"{k} {_fmt(lim.get(k))}" for k in ("linear", "angular", "gripper") if lim.get(k)]
            how = f"{_fmt(lim.get('margin'))} × the demos' peaks"
            if lim.get("configured"):
                how += f"; configured: {', '.join(map(str, lim['configured']))}"
            row("velocity limits", f"{', '.join(parts) or 'none'} (m/s, rad/s, units/s; {how})")
        else:
            row("velocity limits", "not recorded (an older artifact): the runtime's defaults")
        row("evaluator here", _evaluator())
        tr = m.get("training") or {}
        row("training", f"seed {tr.get('seed')}; train config {json.dumps(tr.get('train'))}")
        ds = m.get("dataset")
        if isinstance(ds, dict):
            fp = ds.get("fingerprint")
            row(
                "dataset",
                f"fingerprint {str(fp)[:16]}…, {ds.get('n_samples')} samples, "
                f"{ds.get('n_demos')} demos, dt {_fmt(ds.get('dt'))} s",
            )
            for s in ds.get("sources", []):
                row(f"  {s.get('role', 'source')}", f"{s['path']}  sha256 {s['sha256'][:16]}…")
    else:
        for i, s in enumerate(m["skills"], start=1):
            row(f"skill {i}", f"{s['name']}  (switch at ‖Log‖ ≤ {s['switch_tolerance']})")
    for k, v in (m.get("metrics") or {}).items():
        row(f"metric {k}", _fmt(v))
    files = [k for k in m["files"] if not k.startswith("report/")]
    n_rep = len(m["files"]) - len(files)
    size = sum(len(b) for b in art.files.values())
    row("files", ", ".join(files) + (f", report/ ({n_rep} files)" if n_rep else "") + f"; {size} bytes")
    con.print(t)


# ---------------------------------------------------------------------- rollout
def write_csv(
    path: Path, t: np.ndarray, states: np.ndarray, columns: list[str], extra: dict[str, Any]
) -> None:
    """Write a trajectory as CSV: ``t`` then one column per state entry (then ``extra`` columns)."""
    from lieskill.atomic import write_text

    cols = ["t", *columns, *extra]
    rows = [",".join(cols)]
    for i in range(len(t)):
        vals = [f"{t[i]:.6f}", *(f"{v:.9g}" for v in states[i]), *(str(e[i]) for e in extra.values())]
        rows.append(",".join(vals))
    write_text(path, "\n".join(rows) + "\n")


def write_mcap(path: Path, t: np.ndarray, states: np.ndarray, frame_id: str, topic: str, n_grip: int) -> None:
    """Write a trajectory as ROS 2 ``geometry_msgs/msg/PoseStamped`` (and gripper ``std_msgs/msg/Float64``).

    ``path`` ending in ``.mcap``: one MCAP file (Foxglove opens it); otherwise a
    rosbag2 folder with MCAP storage (``ros2 bag play`` plays it).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    tmp = Path(tempfile.mkdtemp(prefix=".lieskill-rollout-", dir=path.parent))
    bag = tmp / "bag"
    t0 = 1_700_000_000_000_000_000
    try:
        w = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
        w.open()
        conn = w.add_connection(topic, "geometry_msgs/msg/PoseStamped", typestore=ts)
        gconns = [
            w.add_connection(f"{topic.rsplit('/', 1)[0]}/gripper_{j}", "std_msgs/msg/Float64", typestore=ts)
            for j in range(n_grip)
        ]
        for i in range(len(t)):
            ns = t0 + round(float(t[i]) * 1e9)
            s = states[i]
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            header = T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=float(s[0]), y=float(s[1]), z=float(s[2])),
                orientation=T["geometry_msgs/msg/Quaternion"](
                    x=float(s[3]), y=float(s[4]), z=float(s[5]), w=float(s[6])
                ),
            )
            msg = T["geometry_msgs/msg/PoseStamped"](header=header, pose=pose)
            w.write(conn, ns, ts.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))
            for j, gc in enumerate(gconns):
                g = T["std_msgs/msg/Float64"](data=float(s[7 + j]))
                w.write(gc, ns, ts.serialize_cdr(g, "std_msgs/msg/Float64"))
        w.close()
        if path.suffix == ".mcap":
            (mc,) = bag.glob("*.mcap")
            mc.replace(path)
        else:
            from lieskill.atomic import commit_directory

            commit_directory(bag, path)  # replaces an older rosbag2 folder in one step
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@app.command("rollout")
def rollout_command(
    artifact: Artifact_,
    start: Annotated[
        str,
        typer.Option(
            "--start", help="Start state: x,y,z,qx,qy,qz,qw (SE3), qx,qy,qz,qw (SO3), or n numbers (Rⁿ)."
        ),
    ],
    out: Annotated[Path, typer.Option("--out", help="Output: .csv, .mcap, or a folder (rosbag2, MCAP).")],
    gripper: Annotated[
        str | None, typer.Option("--gripper", help="Start gripper value(s), comma separated.")
    ] = None,
    target: Annotated[
        str | None, typer.Option("--target", help="Retarget: new x_H as x,y,z,qx,qy,qz,qw (or x,y,z).")
    ] = None,
    dt: Annotated[float, typer.Option("--dt", min=1e-6, help="Step (s).")] = 0.01,
    steps: Annotated[int, typer.Option("--steps", min=0, help="Number of steps.")] = 1000,
    mode: Annotated[str, typer.Option("--mode", help="open_loop or reactive.")] = "open_loop",
) -> None:
    """Execute a skill or task from a start pose and write the trajectory (CSV or ROS 2 MCAP)."""
    from lieskill.runtime import Skill, load

    if mode not in ("open_loop", "reactive"):
        raise ConfigError(f"--mode: got {mode!r}; allowed: open_loop, reactive")
    if out.suffix not in (".csv", ".mcap", "") and not out.is_dir():
        raise ConfigError(f"--out: {out} must end in .csv or .mcap, or be a folder (rosbag2)")
    bag_out = out.suffix not in (".csv", ".mcap")
    if bag_out and out.is_dir() and any(out.iterdir()) and not (out / "metadata.yaml").is_file():
        raise ConfigError(
            f"--out: {out} is a folder that is not a rosbag2 recording; rollout replaces only its own "
            "outputs; give a new folder, a .csv or a .mcap"
        )
    obj = load(artifact)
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
    active: np.ndarray | None = None
    if isinstance(obj, Skill):
        states = obj.rollout(x0, dt, steps, mode=mode, gripper=grip).desired  # type: ignore[arg-type]
    else:
        r = obj.rollout(x0, dt, steps, mode=mode, gripper=grip)  # type: ignore[arg-type]
        states, active = r.desired, r.active
    if not np.isfinite(states).all():
        raise ModelError(f"the rollout from {start!r} left the finite numbers; nothing was written to {out}")
    t = np.arange(steps + 1) * dt
    n_grip = first.gripper_dims
    cols = ["x", "y", "z", "qx", "qy", "qz", "qw"] + [f"gripper_{j}" for j in range(n_grip)]
    if first.state_dim < 7:
        cols = [f"s{j}" for j in range(first.state_dim)]
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".csv":
        extra: dict[str, Any] = {} if active is None else {"skill": [obj.skills[a].name for a in active]}  # type: ignore[union-attr]
        write_csv(out, t, states, cols, extra)
    else:
        if first.state_dim < 7:
            raise ConfigError(
                f"--out: MCAP poses need an SE(3) skill; {first.group.name} rolls out to CSV only"
            )
        frame = str(first.manifest.get("target", {}).get("frame_id", "world"))
        write_mcap(out, t, states, frame, f"/lieskill/{first.manifest['name']}/pose", n_grip)
    d = float(first.distance(states[-1])) if isinstance(obj, Skill) else float("nan")
    tail = f", final distance to x_H {d:.4g}" if isinstance(obj, Skill) else ""
    _echo(f"wrote {steps + 1} states ({steps * dt:.3g} s) to {out}{tail}")


# ---------------------------------------------------------------------- verify
@app.command("verify")
def verify_command(
    artifact: Artifact_,
    workspace: Annotated[
        Path | None,
        typer.Option(
            "--workspace", help="Where to find the recorded inputs (by sha256); default: the recorded one."
        ),
    ] = None,
    tolerant: Annotated[
        bool,
        typer.Option("--tolerant", help="Compare metrics within the recorded tolerances, not weight hashes."),
    ] = False,
    keep: Annotated[
        Path | None, typer.Option("--keep", help="Re-run in this folder (new or empty) and keep it.")
    ] = None,
    key: Keys_ = None,
) -> None:
    """Re-run the recorded pipeline from the recorded inputs and compare; exit 1 when anything differs."""
    from lieskill.artifacts.verify import verify_artifact

    result = verify_artifact(
        artifact, workspace, tolerant=tolerant, keep=keep, echo=_echo, trusted_keys=key
    )
    for line in result.lines:
        _echo(line)
    if not result.ok:
        _echo(f"verify: NOT reproduced: {result.cause}")
        raise typer.Exit(1)
    _echo("verify: reproduced")
