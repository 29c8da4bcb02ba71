"""The workspace layout: one folder per workspace, one subfolder per stage's output.

```
WORKSPACE/
  lieskill.yaml      the configuration (lieskill.schemas.config)
  sources/           demonstration files (an example's generated files)
  store/             demo store (ingest; LeRobotDataset v3.0 layout)
  prepared/          filtered demos (prepare)
  segments/          cuts, proposals and per-skill training data (segment)
  skills/<name>/     trained skill (train)
  reports/           report stage
  artifacts/         package stage
  lieskill.lock      stage keys and hashes of the last run (JSON)
```
"""

from __future__ import annotations

import errno
import glob
import os
from dataclasses import dataclass
from pathlib import Path

from lieskill.errors import ConfigError, InputError
from lieskill.schemas.config import WorkspaceConfig, load_config

__all__ = ["CONFIG_FILE", "LOCK_FILE", "Workspace"]

CONFIG_FILE = "lieskill.yaml"
LOCK_FILE = "lieskill.lock"


@dataclass(frozen=True)
class Workspace:
    """Paths of one workspace.

    Attributes:
        root: The workspace folder.
    """

    root: Path

    @classmethod
    def open(cls, root: Path) -> Workspace:
        """Return the workspace at ``root``.

        Raises:
            ConfigError: ``root`` has no ``lieskill.yaml``.
        """
        ws = cls(Path(root).resolve())
        if not ws.config_path.is_file():
            raise ConfigError(
                f"{ws.config_path}: no workspace config here; create one with `lieskill init {root}`"
            )
        return ws

    @property
    def config_path(self) -> Path:
        """``lieskill.yaml``."""
        return self.root / CONFIG_FILE

    @property
    def lock_path(self) -> Path:
        """``lieskill.lock``."""
        return self.root / LOCK_FILE

    @property
    def sources(self) -> Path:
        """``sources/``."""
        return self.root / "sources"

    @property
    def store(self) -> Path:
        """``store/`` (demo store)."""
        return self.root / "store"

    @property
    def prepared(self) -> Path:
        """``prepared/`` (filtered demos)."""
        return self.root / "prepared"

    @property
    def segments(self) -> Path:
        """``segments/`` (cuts, proposals, skill data)."""
        return self.root / "segments"

    def skill_data(self, name: str) -> Path:
        """``segments/skills/<name>/`` (the skill's :class:`SkillData`)."""
        return self.segments / "skills" / name

    def skill(self, name: str) -> Path:
        """``skills/<name>/`` (the trained skill)."""
        return self.root / "skills" / name

    @property
    def reports(self) -> Path:
        """``reports/``."""
        return self.root / "reports"

    @property
    def artifacts(self) -> Path:
        """``artifacts/``."""
        return self.root / "artifacts"

    def config(self) -> WorkspaceConfig:
        """Load and validate ``lieskill.yaml``."""
        return load_config(self.config_path)

    def resolve(self, rel: str) -> Path:
        """A config path, relative to the workspace unless absolute."""
        p = Path(rel).expanduser()
        return p if p.is_absolute() else self.root / p

    def source_paths(self, cfg: WorkspaceConfig) -> list[Path]:
        """Expand ``sources.paths`` (globs allowed) into the sorted source files/folders.

        ``ground_truth.json`` files and hidden files are skipped.

        Raises:
            InputError: A pattern matches nothing, or a match is a symlink loop or
                a dangling symlink.
        """
        out: list[Path] = []
        for pattern in cfg.sources.paths:
            full = self.resolve(pattern)
            if glob.has_magic(str(full)):
                found = [Path(p) for p in sorted(glob.glob(str(full)))]
            else:
                found = [full] if os.path.lexists(full) else []
            found = [p for p in found if p.name != "ground_truth.json" and not p.name.startswith(".")]
            if not found:
                raise InputError(
                    f"sources.paths: {pattern!r} matches no file under {self.root}; "
                    "put demonstration files there or fix the pattern"
                )
            for p in found:
                _check_link(p, pattern)
            out.extend(p for p in found if p not in out)
        return out


def _check_link(path: Path, pattern: str) -> None:
    """Refuse a source that is a symlink loop or points nowhere (one line, not a traceback)."""
    try:
        os.stat(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputError(
                f"sources.paths: {pattern!r}: {path} is a symbolic link loop "
                f"({path.name} → {os.readlink(path)} → …); "
                "remove the link or point it at a demonstration file"
            ) from None
        if path.is_symlink() and exc.errno == errno.ENOENT:
            raise InputError(
                f"sources.paths: {pattern!r}: {path} is a symbolic link to {os.readlink(path)}, "
                "which does not exist; remove the link or restore its target"
            ) from None
        raise
