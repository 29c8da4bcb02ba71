"""Execute a skill or a task on a simulated 7-DOF arm (PyBullet's Franka Emika Panda).

The optional extra ``lieskill[sim]`` installs PyBullet; without it importing this package
still works and every run raises one :class:`~lieskill.errors.SimError` line saying how
to install it. Layering: ``sim`` uses the runtime (the skills it executes are the
artifact's own code), ``lie``, ``skill``, ``atomic`` and ``errors``; the runtime never
imports it. ::

    from lieskill.runtime import load
    from lieskill.sim import SimOptions, simulate, summarize, write_outputs
    run = simulate(load("artifacts/swipe.lieskill"), SimOptions(seed=0))
    summary = summarize(run)                 # the figures of sim.json
    write_outputs(run, summary, "sim-out")   # CSV, MCAP, rerun, GIF, PNG, sim.json
"""

from __future__ import annotations

from lieskill.sim.bullet import INSTALL_HINT, available
from lieskill.sim.control import ControllerGains, dls_step
from lieskill.sim.options import Push, PushSpec, SimOptions
from lieskill.sim.run import SimRun, simulate

__all__ = [
    "INSTALL_HINT",
    "ControllerGains",
    "Push",
    "PushSpec",
    "SimOptions",
    "SimRun",
    "available",
    "dls_step",
    "simulate",
]
