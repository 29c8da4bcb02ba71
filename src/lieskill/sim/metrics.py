"""The figures of ``sim.json``: what happened on the arm, measured against the runtime's commanded motion.

* **Tracking.** The commanded motion is the runtime's reactive rollout from the same
  start at the control rate. *Time-aligned*: ‖p_exec(t) − p_cmd(t)‖ and the rotation angle
  between them, up to the first push (a limit cycle's phase is neutral, so a lag of the
  arm becomes a growing time-aligned difference over many laps: the path figure is the one
  to read for cycles). *Path*: each executed position's distance from the commanded path
  (densified 4×), outside the pushes and their recoveries.
* **Pushes.** For each push: the force and torque, the largest distance from the
  commanded path until the next push, and the recovery time — from the push's end until
  the hand is back within ``tolerance_m`` of the commanded path for good.
* **Joints.** The joint-limit margin ``min(q − q_min, q_max − q)``, its minimum over the
  run (which joint, when), whether a limit was reached (a margin below
  ``LIMIT_REACHED``), how long the controller's joint-limit safety bound acted; peak joint
  speeds and torques against their limits, time at the torque limits.
* **Contacts.** Every contact of the arm as an event (grasp, self, collision).
* **Cycle.** The executed and commanded distance from the demos' cycle plane once on the
  cycle, the laps completed, the executed period.
* **Door.** The door's final and largest angle against the demonstrated one, the
  lever's largest turn, when the latch released.
* **Success.** No refusal by the runtime, no collision, no joint limit reached, every push
  recovered from; a cycle completes ≥ ``MIN_LAPS`` laps; a door opens by ≥ 90 % of the
  demonstrated angle; a point skill ends within 1 cm of its target. ``failures`` says why not.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from lieskill.sim.bullet import version as bullet_version
from lieskill.sim.run import SimRun

__all__ = ["LIMIT_REACHED", "MIN_LAPS", "SCHEMA", "path_distance", "summarize"]

Array = NDArray[np.float64]

SCHEMA = "lieskill.sim"
LIMIT_REACHED = 0.05  # rad: a joint this close to its limit has reached it (the safety bound stops at 0.03)
MIN_LAPS = 2
DOOR_SUCCESS = 0.9
ON_CYCLE_M = 0.002


def _stats(e: Array) -> dict[str, float | None]:
    if e.size == 0:
        return {"max": None, "rms": None, "final": None}
    return {"max": float(e.max()), "rms": float(np.sqrt(np.mean(e**2))), "final": float(e[-1])}


def path_distance(points: Array, path: Array, densify: int = 4) -> Array:
    """Each point's distance from a path (its samples linearly densified ``densify``×)."""
    if len(path) > 1 and densify > 1:
        s = np.linspace(0.0, 1.0, densify, endpoint=False)
        seg = path[:-1, None, :] + s[None, :, None] * (path[1:] - path[:-1])[:, None, :]
        path = np.concatenate([seg.reshape(-1, path.shape[1]), path[-1:]])
    d, _ = cKDTree(path).query(points)
    out: Array = np.asarray(d, dtype=np.float64)
    return out


def _angle(qa: Array, qb: Array) -> Array:
    r = Rotation.from_quat(qa) * Rotation.from_quat(qb).inv()
    out: Array = np.linalg.norm(r.as_rotvec(), axis=-1)
    return out


def _pushes(run: SimRun, tol: float) -> tuple[list[dict[str, Any]], NDArray[np.bool_]]:
    """Each push's figures, and the steps inside a push or its recovery.

    The distance is from the commanded path from the push's onset on (the motion still to
    come: for a cycle the cycle, for a point skill the rest of the way to its target). A
    push is recovered from when the hand is back within ``tol`` of it for good before the
    next push or before the task moves on to its next skill (whose contact with a door
    bends the hand's path away from the free rollout: that is tracking, not recovery).
    """
    t = run.t
    out: list[dict[str, Any]] = []
    excluded = np.zeros(len(t), dtype=bool)
    for i, p in enumerate(run.pushes):
        nxt = run.pushes[i + 1].start_s if i + 1 < len(run.pushes) else math.inf
        k0 = int(np.searchsorted(t, p.start_s - 1e-9))
        moved_on = np.flatnonzero(run.active[k0:] != run.active[min(k0, len(t) - 1)])
        if len(moved_on):
            nxt = min(nxt, float(t[k0 + moved_on[0]]))
        win = (t >= p.start_s) & (t < nxt)
        dist = np.zeros(len(t))
        dist[win] = path_distance(run.state[win, :3], run.commanded[t >= p.start_s - 1e-9, :3])
        after = np.flatnonzero((t >= p.end_s) & (t < nxt))
        recovered_at = None
        if len(after):
            bad = np.flatnonzero(dist[after] > tol)
            if len(bad) == 0:
                recovered_at = float(t[after[0]])
            elif bad[-1] + 1 < len(after):
                recovered_at = float(t[after[bad[-1] + 1]])
        skill_rec = _skill_recovery(run, i, tol)
        end = recovered_at if recovered_at is not None else (nxt if math.isfinite(nxt) else float(t[-1]))
        excluded |= (t >= p.start_s) & (t <= end)
        out.append(
            {
                "start_s": round(p.start_s, 4),
                "duration_s": p.duration_s,
                "force_n": [round(float(v), 4) for v in p.force],
                "force_norm_n": round(float(np.linalg.norm(p.force)), 4),
                "torque_nm": [round(float(v), 4) for v in p.torque],
                "torque_norm_nm": round(float(np.linalg.norm(p.torque)), 4),
                "peak_deviation_m": float(dist[win].max()) if win.any() else None,
                "recovered": recovered_at is not None,
                "recovery_s": None if recovered_at is None else round(recovered_at - p.end_s, 4),
                "skill_recovery_s": skill_rec,
                "tolerance_m": tol,
            }
        )
    return out, excluded


def _skill_recovery(run: SimRun, i: int, tol: float) -> float | None:
    """The runtime's own recovery from push ``i``: its rollout from the hand's state at the push's end.

    The time until that rollout is back within ``tol`` of the commanded path for good: what
    the skill itself needs, so that the arm's figure can be read against it.
    """
    if i >= len(run.after_push):
        return None
    p = run.pushes[i]
    ref = run.after_push[i][:, :3]
    d = path_distance(ref, run.commanded[run.t >= p.start_s - 1e-9, :3])
    bad = np.flatnonzero(d > tol)
    if len(bad) == 0:
        return 0.0
    if bad[-1] + 1 >= len(d):
        return None
    return round(float((bad[-1] + 1) * run.dt), 4)


def _push_windows(run: SimRun, after_s: float = 1.0) -> NDArray[np.bool_]:
    """Steps during a push and ``after_s`` after it (while the push's energy is still in the arm)."""
    out = np.zeros(len(run.t), dtype=bool)
    for p in run.pushes:
        out |= (run.t >= p.start_s) & (run.t <= p.end_s + after_s)
    return out


def _cycle(run: SimRun, excluded: NDArray[np.bool_]) -> dict[str, Any] | None:
    if run.plane is None:
        return None
    pl = run.plane
    p, c = run.state[:, :3], run.commanded[:, :3]
    n = len(c)
    final = c[int(0.75 * n) :]
    dist_final = path_distance(c, final)
    off = np.flatnonzero(dist_final > ON_CYCLE_M)
    i_on = int(off[-1] + 1) if len(off) else 0
    i_on = min(n - 1, i_on + round(0.5 / run.dt))
    on = np.arange(n) >= i_on
    keep = on & ~excluded
    dev_exec = np.abs((p - pl.centre) @ pl.normal)
    dev_cmd = np.abs((c - pl.centre) @ pl.normal)

    def laps(x: Array) -> tuple[float, float | None]:
        uv = (x[i_on:] - pl.centre) @ pl.axes.T
        theta = np.unwrap(np.arctan2(uv[:, 1], uv[:, 0]))
        if len(theta) < 2:
            return 0.0, None
        turn = float(abs(theta[-1] - theta[0]))
        span = (len(theta) - 1) * run.dt
        return turn / (2 * math.pi), (2 * math.pi * span / turn if turn > 1e-6 else None)

    lap_exec, period_exec = laps(p)
    lap_cmd, period_cmd = laps(c)
    return {
        "plane_source": pl.source,
        "plane_centre": pl.centre.tolist(),
        "plane_normal": pl.normal.tolist(),
        "on_cycle_from_s": round(float(run.t[i_on]), 4),
        "plane_deviation_max_m": float(dev_exec[keep].max()) if keep.any() else None,
        "plane_deviation_rms_m": float(np.sqrt(np.mean(dev_exec[keep] ** 2))) if keep.any() else None,
        "commanded_plane_deviation_max_m": float(dev_cmd[on].max()) if on.any() else None,
        "laps": round(lap_exec, 3),
        "commanded_laps": round(lap_cmd, 3),
        "period_s": period_exec,
        "commanded_period_s": period_cmd,
        "table_clearance_m": run.table.clearance if run.table is not None else None,
    }


def _door(run: SimRun) -> dict[str, Any] | None:
    if run.door is None:
        return None
    d = run.door
    ang = np.degrees(run.door_angle)
    hnd = np.degrees(run.handle_angle)
    released = np.flatnonzero(~run.latched)
    return {
        **d.to_dict(),
        "final_deg": float(ang[-1]),
        "max_deg": float(np.nanmax(ang)),
        "min_deg": float(np.nanmin(ang)),
        "handle_max_deg": float(np.nanmax(hnd)),
        "latch_released_s": float(run.t[released[0]]) if len(released) else None,
        "opened_fraction": float(ang[-1] / math.degrees(d.open_angle)),
        "opened": bool(ang[-1] >= DOOR_SUCCESS * math.degrees(d.open_angle)),
    }


def summarize(run: SimRun, tolerance_m: float = 0.01) -> dict[str, Any]:
    """The content of ``sim.json`` for a run (the module doc says what each figure is).

    Args:
        run: the recorded run.
        tolerance_m: how close to the commanded path counts as recovered (m).

    Returns:
        A JSON-ready dict.
    """
    pushes, excluded = _pushes(run, tolerance_m)
    figures = {
        "tracking": _tracking(run, ~excluded),
        "pushes": pushes,
        "joint_limits": _joint_limits(run),
        "joint_velocity": _joint_velocity(run),
        "torque": _torque(run),
        "contacts": _contacts(run),
        "cycle": _cycle(run, excluded),
        "door": _door(run),
    }
    failures = _failures(run, figures, tolerance_m)
    sim_s = float(run.t[-1])
    return {
        "schema": SCHEMA,
        "schema_version": 1,
        "policy": {"name": run.name, "kind": run.kind, "skills": run.skills, "cycle": run.is_cycle},
        "robot": _robot(run),
        "run": _run_settings(run),
        **figures,
        "task": {"switches": [{"skill": s, "at_s": round(a, 4)} for s, a in run.switches]},
        "success": not failures,
        "failures": failures,
        "warnings": run.warnings,
        "timing": {
            "wall_s": run.wall_s,
            "simulated_s": sim_s,
            "realtime_factor": sim_s / run.wall_s if run.wall_s > 0 else None,
        },
    }


def _tracking(run: SimRun, keep: NDArray[np.bool_]) -> dict[str, Any]:
    """Time-aligned errors to the first push, path distances at ``keep``, the end's offset to the target."""
    t = run.t
    p, c = run.state[:, :3], run.commanded[:, :3]
    first_push = run.pushes[0].start_s if run.pushes else math.inf
    pre = t < first_push
    e_pos = np.linalg.norm(p - c, axis=1)
    e_rot = _angle(run.state[:, 3:7], run.commanded[:, 3:7])
    dist = path_distance(p, c)
    last = run.targets[-1]
    return {
        "time_aligned_until_s": float(t[pre][-1]) if pre.any() else 0.0,
        "time_aligned_position_m": _stats(e_pos[pre]),
        "time_aligned_rotation_rad": _stats(e_rot[pre]),
        "path_position_m": _stats(dist[keep]),
        "final_position_to_target_m": float(np.linalg.norm(p[-1] - last[:3])),
        "final_rotation_to_target_rad": float(_angle(run.state[-1:, 3:7], last[None, 3:7])[0]),
    }


def _joint_limits(run: SimRun) -> dict[str, Any]:
    """Joint-limit margins: the smallest (which joint, when), each joint's; the safety bound's time."""
    margins = np.minimum(run.q - run.lower, run.upper - run.q)
    k_min, j_min = np.unravel_index(int(np.argmin(margins)), margins.shape)
    min_margin = float(margins[k_min, j_min])
    rng = run.upper - run.lower
    return {
        "min_margin_rad": min_margin,
        "min_margin_joint": run.joint_names[j_min],
        "min_margin_at_s": float(run.t[k_min]),
        "min_margin_fraction_of_range": float(margins[k_min, j_min] / rng[j_min]),
        "per_joint_min_margin_rad": margins.min(axis=0).tolist(),
        "reached": bool(min_margin < LIMIT_REACHED),
        "reached_below_rad": LIMIT_REACHED,
        "safety_bound_active_s": float(run.limited.sum() * run.dt),
    }


def _joint_velocity(run: SimRun) -> dict[str, Any]:
    """Peak measured and commanded joint speeds against their limits (also outside the pushes)."""
    qd_peak = np.abs(run.qd).max(axis=0)
    qd_cmd_peak = np.abs(run.qd_cmd).max(axis=0)
    calm = ~_push_windows(run)
    return {
        "peak_rad_s": qd_peak.tolist(),
        "peak_fraction_of_limit": (qd_peak / run.velocity_max).tolist(),
        "max_fraction_of_limit": float((qd_peak / run.velocity_max).max()),
        "commanded_peak_rad_s": qd_cmd_peak.tolist(),
        "commanded_max_fraction_of_limit": float((qd_cmd_peak / run.velocity_max).max()),
        "commanded_within_limits": bool(np.all(qd_cmd_peak <= run.velocity_max * (1 + 1e-9))),
        "outside_pushes_max_fraction_of_limit": float(
            (np.abs(run.qd[calm]).max(axis=0) / run.velocity_max).max()
        )
        if calm.any()
        else None,
    }


def _torque(run: SimRun) -> dict[str, Any]:
    """Peak joint torques against their limits, and the time at the limits."""
    tau_peak = np.abs(run.tau).max(axis=0)
    return {
        "peak_nm": tau_peak.tolist(),
        "peak_fraction_of_limit": (tau_peak / run.torque_max).tolist(),
        "at_limit_s": float(run.torque_saturated.sum() * run.dt),
    }


def _contacts(run: SimRun) -> dict[str, Any]:
    """The contact events by kind (the first 200 listed)."""
    events = [e.to_dict() for e in run.contacts]
    return {
        "collisions": sum(1 for e in run.contacts if e.kind == "collision"),
        "self_collisions": sum(1 for e in run.contacts if e.kind == "self"),
        "grasp_contacts": sum(1 for e in run.contacts if e.kind == "grasp"),
        "events": events[:200],
        "events_total": len(events),
    }


def _robot(run: SimRun) -> dict[str, Any]:
    """The arm: where its base stands (and why), its joints' limits, its comfort posture."""
    return {
        "name": run.options.robot,
        "base_position": run.base.position.tolist(),
        "base_yaw_rad": run.base.yaw,
        "base_chosen_by": run.base.chosen_by,
        "base_candidates": run.base.candidates,
        "base_path_min_margin_rad": run.base.min_margin,
        "joint_names": run.joint_names,
        "lower_rad": run.lower.tolist(),
        "upper_rad": run.upper.tolist(),
        "velocity_limit_rad_s": run.velocity_max.tolist(),
        "torque_limit_nm": run.torque_max.tolist(),
        "comfort_posture_rad": run.comfort.tolist(),
    }


def _run_settings(run: SimRun) -> dict[str, Any]:
    """How the run ran: rates, seed, scene, its start."""
    return {
        "simulated_s": float(run.t[-1]),
        "control_hz": 1.0 / run.dt,
        "physics_hz": 1.0 / run.physics_dt,
        "seed": run.options.seed,
        "nullspace": run.options.nullspace,
        "scene": run.scene,
        "perturbed_start": run.options.perturb,
        "start_pose": run.start_pose.tolist(),
        "start_posture_rad": run.start_posture.tolist(),
        "start_margin_rad": float(
            np.minimum(run.start_posture - run.lower, run.upper - run.start_posture).min()
        ),
        "pybullet": bullet_version(),
    }


def _failures(run: SimRun, figures: dict[str, Any], tolerance_m: float) -> list[str]:
    """Why the run is no success (module doc), from its ``figures`` (the sections of ``sim.json``)."""
    failures: list[str] = []
    if run.refused:
        failures.append(run.refused)
    for e in run.contacts:
        if e.kind in ("collision", "self"):
            failures.append(
                f"{e.kind}: {e.robot_link} with {e.other} {e.other_link} at {e.start_s:.2f}–{e.end_s:.2f} s "
                f"(up to {e.peak_force_n:.1f} N)"
            )
    jl = figures["joint_limits"]
    if jl["reached"]:
        failures.append(
            f"joint limit reached: {jl['min_margin_joint']} {jl['min_margin_rad']:.3f} rad from its limit "
            f"at {jl['min_margin_at_s']:.2f} s"
        )
    for i, pu in enumerate(figures["pushes"]):
        if not pu["recovered"]:
            failures.append(
                f"push {i + 1} at {pu['start_s']:.2f} s: not back within {tolerance_m} m of the motion"
            )
    cycle, door = figures["cycle"], figures["door"]
    if cycle is not None and cycle["laps"] < MIN_LAPS:
        failures.append(f"the cycle: {cycle['laps']:.2f} laps on the cycle, fewer than {MIN_LAPS}")
    if door is not None and not door["opened"]:
        failures.append(
            f"the door opened by {door['final_deg']:.1f}° of the demonstrated "
            f"{door['demonstrated_open_deg']:.1f}° (needs {100 * DOOR_SUCCESS:.0f} %)"
        )
    final_pos = figures["tracking"]["final_position_to_target_m"]
    if cycle is None and door is None and final_pos > tolerance_m:
        failures.append(
            f"the hand ends {1000 * final_pos:.1f} mm from the target (> {1000 * tolerance_m:.0f} mm)"
        )
    return failures
