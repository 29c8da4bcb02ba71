"""The report's "On a simulated arm" section (``report.sim: true`` in ``lieskill.yaml``).

:func:`simulate_into` executes the skill (or the task) on the simulated Franka Panda
(:mod:`lieskill.sim`, the optional extra ``lieskill[sim]``) twice — from the default start
with the report's push, and from the report's perturbed start with the posture moved
toward a joint limit — and writes ``sim/sim.json`` (both runs' figures, without the
wall-clock timing, so the report stays reproducible), ``sim/still.png`` and
``sim/animation.gif`` into the report folder. :func:`section_html` renders the section.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

from lieskill.runtime import Skill, Task
from lieskill.stages.reported import SkillReportDir

__all__ = ["SIM_DIR", "section_html", "simulate_into"]

SIM_DIR = SkillReportDir.SIM  # the report folder's name for it (lieskill.stages.reported)
RUNS = ("pushed", "perturbed")


def simulate_into(
    policy: Skill | Task,
    sim_dir: Path,
    defaults: dict[str, float],
    seed: int = 0,
    progress: Any = None,
) -> dict[str, Any]:
    """Run the two simulations and write their files into ``sim_dir`` (the report's ``sim/``).

    Args:
        policy: the skill (or task) as the artifact will run it.
        sim_dir: the folder to write (created if missing).
        defaults: the report's push and perturbation (``push_m``, ``push_s``, ``perturb_m``,
            ``perturb_rad``; missing ones take the simulator's defaults).
        seed: the report's seed.
        progress: called with a short line before each run.

    Returns:
        The content of ``sim/sim.json``.

    Raises:
        SimError: PyBullet is not installed (``report.sim: true`` needs ``lieskill[sim]``),
            or the arm cannot reach the skill's motion.
    """
    from lieskill.sim.bullet import bullet
    from lieskill.sim.metrics import summarize
    from lieskill.sim.options import PushSpec, SimOptions
    from lieskill.sim.outputs import write_images
    from lieskill.sim.run import simulate

    bullet()
    say = progress or (lambda _m: None)
    push = PushSpec(
        count=1,
        default_s=defaults.get("push_s"),
        push_m=defaults.get("push_m", PushSpec.push_m),
    )
    out = sim_dir
    out.mkdir(parents=True, exist_ok=True)
    doc: dict[str, Any] = {}
    say("simulated arm: from the default start, with the report's push")
    run = simulate(policy, SimOptions(seed=seed, pushes=push, frames=40))
    doc["pushed"] = summarize(run)
    write_images(run, out)
    say("simulated arm: from the perturbed start")
    run = simulate(policy, SimOptions(
        seed=seed,
        perturb=True,
        frames=0,
        perturb_m=defaults.get("perturb_m", SimOptions.perturb_m),
        perturb_rad=defaults.get("perturb_rad", SimOptions.perturb_rad),
    ))
    doc["perturbed"] = summarize(run)
    for s in doc.values():
        s.pop("timing", None)
    from lieskill.sim.outputs import json_ready

    ready: dict[str, Any] = json_ready(doc)
    (out / "sim.json").write_text(json.dumps(ready, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return ready


def _e(x: object) -> str:
    return html.escape(str(x))


def _mm(v: Any) -> str:
    return "—" if v is None else f"{1000 * float(v):.1f} mm"


def _rows(s: dict[str, Any]) -> list[tuple[str, str]]:
    tr, jl, jv = s["tracking"], s["joint_limits"], s["joint_velocity"]
    rows = [
        ("result", "PASS" if s["success"] else "FAIL: " + "; ".join(s["failures"])),
        ("start", "perturbed (pose and posture)" if s["run"]["perturbed_start"] else "default"),
        (
            "simulated",
            f"{s['run']['simulated_s']:.1f} s at {s['run']['control_hz']:.0f} Hz, {s['run']['scene']} scene",
        ),
        (
            "distance from the commanded path",
            f"{_mm(tr['path_position_m']['max'])} max, {_mm(tr['path_position_m']['rms'])} rms",
        ),
        (
            "time-aligned with the commanded motion",
            f"{_mm(tr['time_aligned_position_m']['max'])} max until {tr['time_aligned_until_s']:.1f} s",
        ),
        (
            "joint-limit margin (min)",
            f"{jl['min_margin_rad']:.3f} rad ({_e(jl['min_margin_joint'])}; the start's "
            f"{s['run']['start_margin_rad']:.3f} rad){' — limit reached' if jl['reached'] else ''}",
        ),
        (
            "peak joint speed",
            f"{100 * jv['max_fraction_of_limit']:.0f} % of its limit (commanded "
            f"{100 * jv['commanded_max_fraction_of_limit']:.0f} %)",
        ),
        ("collisions", f"{s['contacts']['collisions']} (self: {s['contacts']['self_collisions']})"),
    ]
    for i, p in enumerate(s["pushes"], start=1):
        rec = (
            f"back within {_mm(p['tolerance_m'])} in {p['recovery_s']:.2f} s"
            if p["recovered"]
            else "not back"
        )
        own = "" if p["skill_recovery_s"] is None else f" (the skill itself: {p['skill_recovery_s']:.2f} s)"
        rows.append(
            (
                f"push {i}",
                f"{p['force_norm_n']:.0f} N for {p['duration_s']} s at {p['start_s']:.2f} s: "
                f"{_mm(p['peak_deviation_m'])} off the motion, {rec}{own}",
            )
        )
    if s.get("cycle"):
        c = s["cycle"]
        rows.append(
            (
                "cycle",
                f"{c['laps']:.1f} laps; {_mm(c['plane_deviation_max_m'])} from the demos' plane "
                f"(commanded {_mm(c['commanded_plane_deviation_max_m'])})",
            )
        )
    if s.get("door"):
        d = s["door"]
        rows.append(
            (
                "door",
                f"opened {d['final_deg']:.1f}° of the demonstrated {d['demonstrated_open_deg']:.1f}°; "
                f"lever turned up to {d['handle_max_deg']:.1f}°",
            )
        )
    return rows


def section_html(doc: dict[str, Any], sim_dir: Path) -> str:
    """The "On a simulated arm" section of ``index.html`` (the still frame in ``sim_dir`` embedded)."""
    parts = ["<h2 id='simulated-arm'>On a simulated arm</h2>"]
    parts.append(
        "<p>The artifact's skill executed on a simulated Franka Emika Panda (PyBullet, "
        "damped-least-squares differential kinematics with a nullspace posture term, joint "
        "velocity and torque limits). Figures against the runtime's own rollout from the same "
        f"start; all of them in <code>{SIM_DIR}/sim.json</code>.</p>"
    )
    still = sim_dir / "still.png"
    if still.is_file():
        uri = "data:image/png;base64," + base64.b64encode(still.read_bytes()).decode("ascii")
        parts.append(
            f"<figure><img src='{uri}' alt='the simulated arm'><figcaption>A frame of the pushed run "
            f"(<code>{SIM_DIR}/animation.gif</code> has the animation).</figcaption></figure>"
        )
    for name in RUNS:
        s = doc.get(name)
        if not isinstance(s, dict):
            continue
        body = "".join(f"<tr><td class='l'>{_e(k)}</td><td class='l'>{_e(v)}</td></tr>" for k, v in _rows(s))
        parts.append(f"<h3>{_e(name)} run</h3><table>{body}</table>")
    return "\n".join(parts)
