"""``lieskill sim ARTIFACT``: execute a skill or task on a simulated Franka Panda (PyBullet, headless).

Needs the optional extra ``lieskill[sim]`` (PyBullet); without it the command says in
one line how to install it. The defaults of the pushes and of the perturbed start are
the artifact's report's (its ``report/metrics.json``): a push of 15 % of the demos'
extent and 0.2 rad at the report's push time.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from lieskill.cli.app import app
from lieskill.errors import SimError

if TYPE_CHECKING:
    from lieskill.sim.options import PushSpec

__all__ = ["app"]

Artifact_ = Annotated[Path, typer.Argument(help="A skill or task artifact (folder or .lieskill zip).")]
Out_ = Annotated[
    Path | None,
    typer.Option("--out", help="Output folder (default sim-<name>; replaced if a simulation's)."),
]
Robot_ = Annotated[str, typer.Option("--robot", help="The simulated arm.")]
Start_ = Annotated[
    str | None,
    typer.Option("--start", help="Start pose x,y,z,qx,qy,qz,qw (default: 20 cm back from the first target)."),
]
StartGripper_ = Annotated[
    float | None,
    typer.Option("--start-gripper", help="Start gripper opening (m; default: the last target's)."),
]
Perturb_ = Annotated[
    bool,
    typer.Option(
        "--perturb",
        help="Perturb the start pose (the report's size) and the posture (toward a joint limit).",
    ),
]
Pushes_ = Annotated[int, typer.Option("--pushes", min=0, max=100, help="Pushes on the end effector.")]
PushAt_ = Annotated[
    float | None,
    typer.Option("--push-at", min=0.0, help="First push (s; default: the report's push time)."),
]
PushEvery_ = Annotated[float, typer.Option("--push-every", min=0.01, help="Seconds between pushes.")]
PushDuration_ = Annotated[float, typer.Option("--push-duration", min=0.001, help="Each push's length (s).")]
PushForce_ = Annotated[
    float | None,
    typer.Option("--push-force", min=0.0, help="Force (N; default: the report's push size)."),
]
PushTorque_ = Annotated[
    float | None,
    typer.Option("--push-torque", min=0.0, help="Torque (N m; default: the report's 0.2 rad)."),
]
PushDirection_ = Annotated[
    str | None,
    typer.Option("--push-direction", help="Force direction x,y,z (default: random, not downward)."),
]
Seed_ = Annotated[int, typer.Option("--seed", min=0, max=2**32 - 1, help="Seed of every random choice.")]
Duration_ = Annotated[
    float | None,
    typer.Option("--duration", help="Simulated seconds (default: cycle 20 s; else until arrival)."),
]
Rate_ = Annotated[float, typer.Option("--rate", help="Control rate (Hz).")]
Nullspace_ = Annotated[
    bool,
    typer.Option("--nullspace/--no-nullspace", help="The nullspace posture term (off: see why it is there)."),
]
Base_ = Annotated[str | None, typer.Option("--base", help="The arm's base x,y,z,yaw (default: searched).")]
Scene_ = Annotated[str, typer.Option("--scene", help="auto, none, table or door.")]
Frames_ = Annotated[int, typer.Option("--frames", min=0, max=1000, help="Animation frames (0: none).")]
Key_ = Annotated[
    list[Path] | None,
    typer.Option("--key", help="Trusted public key: load only an artifact signed by it."),
]


def _numbers(text: str | None, n: int, option: str) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise SimError(f"{option} {text!r}: needs {n} comma-separated numbers") from None
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise SimError(f"{option} {text!r}: needs {n} finite comma-separated numbers, got {len(vals)}")
    return vals


def _push_spec(
    count: int,
    first_s: float | None,
    every_s: float,
    duration_s: float,
    force_n: float | None,
    torque_nm: float | None,
    direction: str | None,
) -> PushSpec:
    """The pushes asked for (``--push-*``); their default time and size come from the report."""
    from lieskill.sim.options import PushSpec

    d = _numbers(direction, 3, "--push-direction")
    return PushSpec(
        count=count,
        first_s=first_s,
        every_s=every_s,
        duration_s=duration_s,
        force_n=force_n,
        torque_nm=torque_nm,
        direction=(d[0], d[1], d[2]) if d else None,
    )


@app.command("sim")
def sim_command(
    artifact: Artifact_,
    out: Out_ = None,
    robot: Robot_ = "panda",
    start: Start_ = None,
    start_gripper: StartGripper_ = None,
    perturb: Perturb_ = False,
    pushes: Pushes_ = 1,
    push_at: PushAt_ = None,
    push_every: PushEvery_ = 4.0,
    push_duration: PushDuration_ = 0.2,
    push_force: PushForce_ = None,
    push_torque: PushTorque_ = None,
    push_direction: PushDirection_ = None,
    seed: Seed_ = 0,
    duration: Duration_ = None,
    rate: Rate_ = 100.0,
    nullspace: Nullspace_ = True,
    base: Base_ = None,
    scene: Scene_ = "auto",
    frames: Frames_ = 60,
    key: Key_ = None,
) -> None:
    """Execute a skill or a task on a simulated Franka Panda and measure it (sim.json, CSV, MCAP, GIF)."""
    from lieskill.sim.bullet import available, bullet

    if not available():
        bullet()  # raises the one-line SimError saying how to install it
    from lieskill.runtime import load, read_artifact
    from lieskill.sim.defaults import report_defaults, with_report_defaults
    from lieskill.sim.metrics import summarize
    from lieskill.sim.options import SimOptions
    from lieskill.sim.outputs import write_outputs
    from lieskill.sim.run import simulate

    art = read_artifact(artifact, key)
    defaults = report_defaults(art.files, art.manifest)
    spec = _push_spec(pushes, push_at, push_every, push_duration, push_force, push_torque, push_direction)
    base_v = _numbers(base, 4, "--base")
    options = SimOptions(
        robot=robot,
        duration_s=duration,
        rate_hz=rate,
        physics_hz=max(500.0, rate),
        seed=seed,
        nullspace=nullspace,
        start=_numbers(start, 7, "--start"),
        start_gripper=start_gripper,
        perturb=perturb,
        pushes=spec,
        base=(base_v[0], base_v[1], base_v[2], base_v[3]) if base_v else None,
        scene=scene,  # type: ignore[arg-type]  # checked by SimOptions
        frames=frames,
    )
    policy = load(artifact, trusted_keys=key)
    folder = out if out is not None else Path(f"sim-{policy.name}")
    run = simulate(
        policy, with_report_defaults(options, defaults), progress=lambda m: typer.echo(f"  sim: {m}")
    )
    summary = summarize(run)
    write_outputs(run, summary, folder)
    _print_summary(summary)
    typer.echo(f"wrote {folder}")


def _f(v: Any, unit: str = "", scale: float = 1.0, digits: int = 1) -> str:
    return "—" if v is None else f"{scale * float(v):.{digits}f}{unit}"


def _print_summary(s: dict[str, Any]) -> None:
    tr, jl = s["tracking"], s["joint_limits"]
    typer.echo(
        f"{'PASS' if s['success'] else 'FAIL'}: {s['policy']['name']} on the {s['robot']['name']} "
        f"({s['run']['simulated_s']:.1f} s simulated, {s['run']['scene']} scene, nullspace "
        f"{'on' if s['run']['nullspace'] else 'off'})"
    )
    typer.echo(
        f"  tracking: path {_f(tr['path_position_m']['max'], ' mm', 1000)} max, "
        f"{_f(tr['path_position_m']['rms'], ' mm', 1000)} rms; time-aligned "
        f"{_f(tr['time_aligned_position_m']['max'], ' mm', 1000)} max "
        f"until {tr['time_aligned_until_s']:.1f} s"
    )
    typer.echo(
        f"  joints: min limit margin {jl['min_margin_rad']:.3f} rad ({jl['min_margin_joint']} at "
        f"{jl['min_margin_at_s']:.1f} s); peak speed "
        f"{100 * s['joint_velocity']['max_fraction_of_limit']:.0f} % "
        f"of its limit; {s['contacts']['collisions']} collisions"
    )
    for i, p in enumerate(s["pushes"], start=1):
        rec = f"recovered in {p['recovery_s']:.2f} s" if p["recovered"] else "not recovered"
        typer.echo(
            f"  push {i} at {p['start_s']:.2f} s ({p['force_norm_n']:.1f} N, {p['torque_norm_nm']:.2f} N m): "
            f"{_f(p['peak_deviation_m'], ' mm', 1000)} off the motion, {rec}"
        )
    if s["cycle"]:
        c = s["cycle"]
        typer.echo(
            f"  cycle: {c['laps']:.1f} laps, {_f(c['plane_deviation_max_m'], ' mm', 1000)} "
            "from the demos' plane "
            f"(commanded {_f(c['commanded_plane_deviation_max_m'], ' mm', 1000)})"
        )
    if s["door"]:
        d = s["door"]
        typer.echo(
            f"  door: opened {d['final_deg']:.1f}° of the demonstrated "
            f"{d['demonstrated_open_deg']:.1f}°, lever "
            f"turned up to {d['handle_max_deg']:.1f}°"
        )
    for f in s["failures"]:
        typer.echo(f"  - {f}")
    for w in s["warnings"]:
        typer.echo(f"  warning: {w}")
