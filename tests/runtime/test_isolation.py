"""The runtime loads and runs a skill with the training, ingest, pipeline and report stacks blocked."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

BLOCKED = [
    "lieskill.stages",
    "lieskill.datasets",
    "lieskill.reports",
    "lieskill.pipeline",
    "lieskill.schemas",
    "lieskill.cli",
    "pandas",
    "scipy",
    "matplotlib",
    "rosbags",
    "mcap",
    "pydantic",
    "yaml",
    "rerun",
    "pyarrow",
    "cryptography",  # only signed artifacts need it
]

# the checkout under test (a worktree's PYTHONPATH), not whatever is installed
_ENV = {"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"} | (
    {"PYTHONPATH": os.environ["PYTHONPATH"]} if "PYTHONPATH" in os.environ else {}
)

SCRIPT = textwrap.dedent(
    """
    import json, sys
    BLOCKED = json.loads(sys.argv[1])

    class Block:
        def find_spec(self, name, path=None, target=None):
            if any(name == b or name.startswith(b + ".") for b in BLOCKED):
                raise ImportError(f"blocked import of {name}")
            return None

    sys.meta_path.insert(0, Block())
    from lieskill.runtime import load, load_skill, load_task
    skill = load_skill(sys.argv[2])
    twist, grip = skill.velocity([0.6, 0.0, 0.35, 0.0, 0.0, 0.0, 1.0])
    path = skill.rollout([0.6, 0.0, 0.35, 0.0, 0.0, 0.0, 1.0], 0.05, 20, mode="reactive")
    moved = skill.retarget([0.1, 0.2, 0.3])
    task = load_task(sys.argv[3])
    r = task.rollout([0.6, 0.0, 0.35, 0.0, 0.0, 0.0, 1.0, 0.0], 0.05, 5)
    leaked = sorted(m for m in sys.modules if any(m == b or m.startswith(b + ".") for b in BLOCKED))
    print(json.dumps({"twist": twist.tolist(), "steps": len(path.desired), "leaked": leaked,
                      "task": [s.name for s in task.skills], "active": r.active.tolist()}))
    """
)


def test_runtime_imports_nothing_of_the_training_stack(skill_artifact: Path, task_artifact: Path) -> None:
    zipped = skill_artifact.with_name(skill_artifact.name + ".lieskill")
    task_zip = task_artifact.with_name(task_artifact.name + ".lieskill")
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(BLOCKED), str(zipped), str(task_zip)],
        capture_output=True,
        text=True,
        timeout=120,
        env=_ENV,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["leaked"] == []
    assert len(out["twist"]) == 6 and out["steps"] == 21
    assert out["task"] == ["approach", "pull"]


SIGNED = textwrap.dedent(
    """
    import json, sys
    BLOCKED = json.loads(sys.argv[1])

    class Block:
        def find_spec(self, name, path=None, target=None):
            if any(name == b or name.startswith(b + ".") for b in BLOCKED):
                raise ImportError(f"blocked import of {name}")
            return None

    sys.meta_path.insert(0, Block())
    from lieskill.runtime import load_skill
    skill = load_skill(sys.argv[2], trusted_keys=[sys.argv[3]])
    leaked = sorted(m for m in sys.modules if any(m == b or m.startswith(b + ".") for b in BLOCKED))
    print(json.dumps({"name": skill.name, "leaked": leaked}))
    """
)


def test_signed_artifact_loads_with_the_runtime_plus_cryptography(tmp_path: Path) -> None:
    from artifact_factory import se3_skill_data, trained

    from lieskill.runtime.signing import generate_keypair
    from lieskill.stages.package import package_skill

    priv, pub = generate_keypair(tmp_path / "keys")
    data = se3_skill_data()
    art = package_skill(trained(tmp_path, data), data, tmp_path / "artifacts", sign_key=priv)
    blocked = [b for b in BLOCKED if b != "cryptography"]
    proc = subprocess.run(
        [sys.executable, "-c", SIGNED, json.dumps(blocked), str(art.with_name("reach.lieskill")), str(pub)],
        capture_output=True,
        text=True,
        timeout=120,
        env=_ENV,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out == {"name": "reach", "leaked": []}
