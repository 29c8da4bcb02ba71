"""``lieskill sim ARTIFACT``: execute a skill or task on a simulated Franka Panda (PyBullet, headless).

Needs the optional extra ``lieskill[sim]`` (PyBullet); without it the command says in
one line how to install it. The defaults of the pushes and of the perturbed start are
the artifact's report's (its ``report/metrics.json``): a push of 15 % of the demos'
extent and 0.2 rad at the report's push time.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from lieskill.cli.app import app
from lieskill.errors import SimError

__all__ = ["app", "report_defaults"]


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


def _report_json(files: dict[str, bytes], prefix: str) -> dict[str, Any] | None:
    raw = files.get(f"{prefix}report/metrics.json")
    if raw is None:
        return None
    try:
        rep = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    return rep if isinstance(rep, dict) else None


def _num(d: Any, *path: str) -> float | None:
    for k in path:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d):
        return None
    return float(d)


def report_defaults(files: dict[str, bytes], manifest: dict[str, Any]) -> dict[str, float]:
    """The push and perturbation sizes and the push time of an artifact's report (those it has).

    For a task, its first skill's report. Keys: ``push_m``, ``push_rad``, ``push_s``,
    ``perturb_m``, ``perturb_rad``.
    """
    prefix = ""
    if manifest.get("kind") == "task":
        skills = manifest.get("skills")
        first = skills[0] if isinstance(skills, list) and skills else None
        name = first.get("name") if isinstance(first, dict) else None
        if not isinstance(name, str):
            return {}
        prefix = f"skills/{name}/"
    rep = _report_json(files, prefix)
    if rep is None:
        return {}
    out: dict[str, float] = {}
    extent = _num(rep, "checks", "pos_extent_m")
    for key, frac in (("push_m", "push_pos_frac"), ("perturb_m", "perturb_pos_frac")):
        f = _num(rep, "settings", frac)
        if extent is not None and f is not None and extent * f > 0:
            out[key] = extent * f
    for key, name in (("push_rad", "push_rot_rad"), ("perturb_rad", "perturb_rot_rad")):
        v = _num(rep, "settings", name)
        if v is not None and v > 0:
            out[key] = v
    step, dt = _num(rep, "checks", "push_step"), _num(rep, "provenance", "dt")
    if step is not None and dt is not None and step * dt > 0:
        out["push_s"] = step * dt
    return out


@app.command("sim")
def sim_command(
    artifact: Annotated[Path, typer.Argument(help="A skill or task artifact (folder or .lieskill zip).")],
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Output folder (default sim-<name>; replaced if a simulation's)."),
    ] = None,
    robot: Annotated[str, typer.Option("--robot", help="The simulated arm.")] = "panda",
    start: Annotated[
        str | None,
        typer.Option(
            "--start", help="Start pose x,y,z,qx,qy,qz,qw (default: 20 cm back from the first target)."
        ),
    ] = None,
    start_gripper: Annotated[
        float | None,
        typer.Option("--start-gripper", help="Start gripper opening (m; default: the last target's)."),
    ] = None,
    perturb: Annotated[
        bool,
        typer.Option(
            "--perturb",
            help="Perturb the start pose (the report's size) and the posture (toward a joint limit).",
        ),
    ] = False,
    pushes: Annotated[int, typer.Option("--pushes", min=0, max=100, help="Pushes on the end effector.")] = 1,
    push_at: Annotated[
        float | None,
        typer.Option("--push-at", min=0.0, help="First push (s; default: the report's push time)."),
    ] = None,
    push_every: Annotated[
        float, typer.Option("--push-every", min=0.01, help="Seconds between pushes.")
    ] = 4.0,
    push_duration: Annotated[
        float, typer.Option("--push-duration", min=0.001, help="Each push's length (s).")
    ] = 0.2,
    push_force: Annotated[
        float | None,
        typer.Option("--push-force", min=0.0, help="Force (N; default: the report's push size)."),
    ] = None,
    push_torque: Annotated[
        float | None,
        typer.Option("--push-torque", min=0.0, help="Torque (N m; default: the report's 0.2 rad)."),
    ] = None,
    push_direction: Annotated[
        str | None,
        typer.Option("--push-direction", help="Force direction x,y,z (default: random, not downward)."),
    ] = None,
    seed: Annotated[
        int, typer.Option("--seed", min=0, max=2**32 - 1, help="Seed of every random choice.")
    ] = 0,
    duration: Annotated[
        float | None,
        typer.Option("--duration", help="Simulated seconds (default: cycle 20 s; else until arrival)."),
    ] = None,
    rate: Annotated[float, typer.Option("--rate", help="Control rate (Hz).")] = 100.0,
    nullspace: Annotated[
        bool,
        typer.Option(
            "--nullspace/--no-nullspace", help="The nullspace posture term (off: see why it is there)."
        ),
    ] = True,
    base: Annotated[
        str | None, typer.Option("--base", help="The arm's base x,y,z,yaw (default: searched).")
    ] = None,
    scene: Annotated[str, typer.Option("--scene", help="auto, none, table or door.")] = "auto",
    frames: Annotated[
        int, typer.Option("--frames", min=0, max=1000, help="Animation frames (0: none).")
    ] = 60,
    key: Annotated[
        list[Path] | None,
        typer.Option("--key", help="Trusted public key: load only an artifact signed by it."),
    ] = None,
) -> None:
    """Execute a skill or a task on a simulated Franka Panda and measure it (sim.json, CSV, MCAP, GIF)."""
    from lieskill.sim.bullet import available, bullet

    if not available():
        bullet()  # raises the one-line SimError saying how to install it
    from lieskill.runtime import load, read_artifact
    from lieskill.sim.metrics import summarize
    from lieskill.sim.options import PushSpec, SimOptions
    from lieskill.sim.outputs import write_outputs
    from lieskill.sim.run import simulate

    art = read_artifact(artifact, key)
    defaults = report_defaults(art.files, art.manifest)
    direction = _numbers(push_direction, 3, "--push-direction")
    spec = PushSpec(
        count=pushes,
        first_s=push_at,
        default_s=defaults.get("push_s"),
        every_s=push_every,
        duration_s=push_duration,
        force_n=push_force,
        torque_nm=push_torque,
        direction=(direction[0], direction[1], direction[2]) if direction else None,
        push_m=defaults.get("push_m", PushSpec.push_m),
        push_rad=defaults.get("push_rad", PushSpec.push_rad),
    )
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
        perturb_m=defaults.get("perturb_m", SimOptions.perturb_m),
        perturb_rad=defaults.get("perturb_rad", SimOptions.perturb_rad),
        pushes=spec,
        base=(base_v[0], base_v[1], base_v[2], base_v[3]) if base_v else None,
        scene=scene,  # type: ignore[arg-type]  # checked by SimOptions
        frames=frames,
    )
    policy = load(artifact, trusted_keys=key)
    folder = out if out is not None else Path(f"sim-{policy.name}")
    run = simulate(policy, options, progress=lambda m: typer.echo(f"  sim: {m}"))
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
