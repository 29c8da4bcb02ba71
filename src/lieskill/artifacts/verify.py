"""``lieskill verify``: re-run an artifact's recorded pipeline and compare (what CI runs).

1. Verify the artifact's hashes (:func:`lieskill.runtime.read_artifact`).
2. Find every recorded input (``manifest.dataset.sources``) by its sha256 under
   the search folder: first at its recorded relative path, then anywhere below
   with the same name.
3. Copy them into a temporary workspace at their recorded paths, write the
   recorded ``lieskill.yaml`` (``config.json``) and run ``ingest → prepare →
   segment → train:<skill>`` with the pipeline runner.
4. Compare the re-segmented training data's fingerprint, the weights' sha256
   (same machine) or, with ``tolerant``, the headline metrics within the
   manifest's relative tolerances (another machine).

A task artifact verifies each of its skills this way.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

from lieskill.digest import file_sha256
from lieskill.errors import ArtifactError, ConfigError, LieskillError
from lieskill.stages.trained import TrainedSkillDir

__all__ = ["VerifyResult", "check_keep", "find_input", "recorded_path", "verify_artifact"]

Echo = Callable[[str], None]


@dataclass
class VerifyResult:
    """Outcome of a verification.

    Attributes:
        ok: everything compared equal (within tolerance when tolerant).
        cause: the first difference, in words (empty when ok).
        lines: one line per comparison.
    """

    ok: bool
    cause: str = ""
    lines: list[str] = field(default_factory=list)


def recorded_path(root: Path, rel: object) -> Path:
    """``root / rel`` for a path recorded in a manifest, refused unless it stays inside ``root``.

    A recorded path comes from the artifact, so it is untrusted: it must be a
    non-empty relative POSIX path without ``..`` parts, backslashes or a drive,
    and it must still lie inside ``root`` once symbolic links are resolved
    (nothing outside the workspace is hashed, walked or copied).

    Raises:
        ArtifactError: the path is absolute, escapes ``root`` or is not a string.
    """
    if not isinstance(rel, str) or not rel or rel in (".", "./"):
        raise ArtifactError(
            f"manifest.json records the input path {rel!r}; an input path names a file or folder "
            "inside the workspace; refusing the artifact"
        )
    pp = PurePosixPath(rel)
    win = PureWindowsPath(rel)
    if pp.is_absolute() or win.is_absolute() or win.drive or "\\" in rel or ".." in pp.parts:
        raise ArtifactError(
            f"manifest.json records the input path {rel!r}, which is absolute or leaves its workspace; "
            "verify only re-runs inputs recorded inside the workspace (re-package the skill with its "
            "sources inside the workspace)"
        )
    base = root.resolve()
    full = root / rel
    if not full.resolve().is_relative_to(base) or full.resolve() == base:
        raise ArtifactError(
            f"{full}: the recorded input {rel!r} resolves (through a symbolic link) to "
            f"{full.resolve()}, outside the workspace {base}; refusing to read it"
        )
    return full


def _inside(p: Path, base: Path) -> bool:
    """Whether ``p`` (symbolic links resolved) is a file or folder strictly inside ``base``."""
    r = p.resolve()
    return r != base and r.is_relative_to(base)


def find_input(root: Path, rel: str, sha256: str) -> tuple[Path | None, str]:
    """Find a recorded input by content below ``root``.

    Only paths inside ``root`` are hashed (see :func:`recorded_path`); symbolic
    links found on the way are not followed out of it.

    Returns:
        (the path, "") when found; else (None, a sentence saying what was found instead).

    Raises:
        ArtifactError: ``rel`` is absolute or escapes ``root``.
    """
    from lieskill.stages.ingest.hashing import sha256_of

    first = recorded_path(root, rel)
    base = root.resolve()
    now = None
    if first.exists():
        now = sha256_of(first)
        if now == sha256:
            return first, ""
    name = PurePosixPath(rel).name
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        for cand in [*dirnames, *filenames]:
            p = Path(dirpath) / cand
            ok = cand == name and p != first and not p.is_symlink() and _inside(p, base)
            if ok and sha256_of(p) == sha256:
                return p, ""
    if now is not None:
        return (
            None,
            f"{rel} exists under {root} but its content changed "
            f"(sha256 {now[:12]}…, recorded {sha256[:12]}…)",
        )
    return None, f"no file with the recorded sha256 {sha256[:12]}… under {root} (looked for {rel})"


def _rel_diff(recorded: float, now: float) -> float:
    """|now − recorded| relative to the recorded value (the tolerances are stated that way)."""
    return abs(now - recorded) / max(abs(recorded), 1e-12)


def _compare(manifest: dict[str, Any], ws: Any, skill: str, tolerant: bool, res: VerifyResult) -> None:
    """Compare one re-trained skill in workspace ``ws`` with its manifest (appends to ``res``)."""
    from lieskill.stages.skilldata import SkillData

    name = str(manifest["name"])
    fp = SkillData.load(ws.skill_data(skill)).fingerprint()
    rec_fp = (manifest.get("dataset") or {}).get("fingerprint")
    same_data = fp == rec_fp
    res.lines.append(
        f"{name}: training data {'same' if same_data else 'DIFFERS'} "
        f"(fingerprint {fp[:12]}…, recorded {str(rec_fp)[:12]}…)"
    )

    def fail(cause: str) -> None:
        if res.ok:
            res.ok, res.cause = False, f"skill {name}: {cause}"

    if not same_data and not tolerant:
        fail("the re-segmented training data differs from the recorded one")
    wh = file_sha256(TrainedSkillDir(ws.skill(skill)).model)
    rec_wh = manifest["files"]["model.safetensors"]
    same_w = wh == rec_wh
    res.lines.append(
        f"{name}: weights {'same' if same_w else 'DIFFER'} (sha256 {wh[:12]}…, recorded {rec_wh[:12]}…)"
    )
    if not same_w and not tolerant:
        fail(f"the re-trained weights differ (sha256 {wh[:12]}… ≠ {rec_wh[:12]}…)")
    summary = TrainedSkillDir(ws.skill(skill)).read_summary().to_json()
    tols: dict[str, float] = manifest.get("tolerances", {})
    for k, rec in manifest.get("metrics", {}).items():
        if not isinstance(rec, (int, float)) or k == "train_seconds":
            continue
        tol = tols.get(k)
        if k not in summary:
            res.lines.append(f"{name}: metric {k} missing from the re-run (recorded {rec:.6g})")
            if tolerant and tol is not None:
                fail(f"metric {k} is missing from the re-run's training summary")
            continue
        now = summary[k]
        d = _rel_diff(float(rec), float(now))
        if tol is not None:
            within = d <= tol
            status = "ok" if within else "DIFFERS"
            label = f"± {tol:.0%}"
        else:  # no stated tolerance: exact on the same machine, informational across machines
            within = now == rec
            status = "same" if within else ("differs (not compared)" if tolerant else "DIFFERS")
            label = "exact" if not tolerant else "no tolerance"
        res.lines.append(f"{name}: metric {k} {now:.6g} (recorded {rec:.6g}, {label}) {status}")
        if tolerant and not within and tol is not None:
            fail(f"metric {k} {now:.6g} differs from the recorded {rec:.6g} by {d:.1%} > {tol:.0%}")


def _verify_group(
    entries: list[tuple[dict[str, Any], str]],
    workspace_cfg: dict[str, Any],
    root: Path,
    tolerant: bool,
    keep: Path | None,
    echo: Echo,
) -> VerifyResult:
    """Re-run one recorded workspace for its skills ``(manifest, skill name)`` and compare each."""
    from lieskill import __version__
    from lieskill.pipeline import Workspace, build_stages, run_stages
    from lieskill.schemas.config import dump_config, parse_config

    res = VerifyResult(ok=True)
    names = ", ".join(str(m["name"]) for m, _ in entries)
    for m, _ in entries:
        if m.get("lieskill_version") != __version__:
            res.lines.append(f"note: {m['name']} was packaged with lieskill {m.get('lieskill_version')}, "
                             f"verifying with {__version__}")  # fmt: skip
    cfg = parse_config(workspace_cfg, f"{names}: config.json")
    sources: dict[str, str] = {}
    for m, _ in entries:
        for s in (m.get("dataset") or {}).get("sources", []):
            sources[str(s["path"])] = str(s["sha256"])
    if not sources:
        return VerifyResult(False, f"skill {names}: the artifact records no input files")
    for rel in sources:
        recorded_path(root, rel)  # every recorded path stays inside the workspace, before any is read
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)  # checked by check_keep: new, or an empty folder
    tmp = keep if keep is not None else Path(tempfile.mkdtemp(prefix="lieskill-verify-"))
    try:
        for rel, digest in sorted(sources.items()):
            found, why = find_input(root, rel, digest)
            if found is None:
                return VerifyResult(False, f"skill {names}: input {rel} not found: {why}", res.lines)
            res.lines.append(f"input {rel}: found {found} (sha256 {digest[:12]}…)")
            dst = tmp / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            if found.is_dir():
                shutil.copytree(found, dst)
            else:
                shutil.copy2(found, dst)
        (tmp / "lieskill.yaml").write_text(dump_config(cfg))
        ws = Workspace.open(tmp)
        stages = build_stages(ws, cfg, echo)
        only = {"ingest", "prepare", "segment"} | {f"train:{sk}" for _, sk in entries}
        try:
            run_stages(stages, ws.lock_path, echo, only=only)
        except LieskillError as exc:
            return VerifyResult(False, f"skill {names}: the re-run failed: {exc}", res.lines)
        for m, sk in entries:
            _compare(m, ws, sk, tolerant, res)
        return res
    finally:
        if keep is None:
            shutil.rmtree(tmp, ignore_errors=True)


def check_keep(keep: Path, workspace: Path) -> None:
    """Refuse a ``--keep`` folder that verify would have to empty or that holds the workspace.

    verify never deletes what it did not create: the folder must not exist yet, or be
    an empty folder, and it must neither be the workspace nor contain it.

    Raises:
        ConfigError: ``keep`` is a file, a non-empty folder, the workspace or one of its parents.
    """
    k, ws = keep.resolve(), workspace.resolve()
    if ws == k or ws.is_relative_to(k):
        raise ConfigError(
            f"--keep {keep}: this is the workspace {ws} or a folder containing it; verify re-runs "
            "into its own folder and never touches the workspace; give a new or empty folder elsewhere"
        )
    if keep.exists() or keep.is_symlink():
        if not keep.is_dir():
            raise ConfigError(f"--keep {keep}: exists and is not a folder; give a new or empty folder")
        if any(keep.iterdir()):
            raise ConfigError(
                f"--keep {keep}: the folder exists and is not empty; verify never deletes what it did "
                "not create; give a new or empty folder (or remove this one yourself)"
            )


def verify_artifact(
    artifact: Path,
    workspace: Path | None = None,
    *,
    tolerant: bool = False,
    keep: Path | None = None,
    echo: Echo = print,
    trusted_keys: list[Path] | None = None,
) -> VerifyResult:
    """Re-run an artifact's recorded pipeline and compare (see the module docstring).

    Args:
        artifact: the artifact folder or zip.
        workspace: the folder to search for the recorded inputs (default: the current folder).
        tolerant: compare metrics within tolerance instead of weight hashes.
        keep: re-run into this folder and keep it (default: a temporary folder, removed);
            it must be new or empty and must not hold the workspace (:func:`check_keep`).
        echo: progress lines of the re-run.
        trusted_keys: Ed25519 public key files; when given, the artifact must be signed
            by one of them (checked before anything is re-run).

    Returns:
        The :class:`VerifyResult`.

    Raises:
        ArtifactError: the artifact itself is damaged, or records an input path outside
            its workspace (nothing is re-run then).
        ConfigError: an unusable ``keep`` folder (nothing is touched then).
    """
    from lieskill.runtime import read_artifact

    root = (workspace or Path.cwd()).resolve()
    if keep is not None:
        check_keep(keep, root)
    art = read_artifact(artifact, trusted_keys)
    subs = [art] if art.manifest.get("kind") != "task" else [
        art.sub(f"skills/{e['name']}") for e in art.manifest.get("skills", [])
    ]  # fmt: skip
    groups: dict[str, tuple[dict[str, Any], list[tuple[dict[str, Any], str]]]] = {}
    for sub in subs:
        name = str(sub.manifest["name"])
        try:
            doc = json.loads(sub.files["config.json"])
        except (KeyError, UnicodeDecodeError, ValueError, RecursionError):
            doc = None
        if not isinstance(doc, dict) or not isinstance(doc.get("workspace") or {}, dict):
            raise ArtifactError(
                f"{sub.source}: config.json is missing or is not the recorded configuration; the "
                "artifact is damaged; re-package it with `lieskill package`"
            )
        if not doc.get("workspace"):
            return VerifyResult(
                False,
                f"skill {name}: the artifact records no workspace configuration (packaged without one); "
                "re-package it from its workspace to make it verifiable",
            )
        key = json.dumps(doc["workspace"], sort_keys=True)
        groups.setdefault(key, (doc["workspace"], []))[1].append((sub.manifest, str(doc.get("skill", name))))
    out = VerifyResult(ok=True)
    if art.signer is not None:
        how = "a trusted key" if trusted_keys else "its own key; give --key PUB to require a trusted one"
        out.lines.append(f"signature: valid (ed25519 {art.signer[:16]}…, checked against {how})")
    for i, (cfg, entries) in enumerate(groups.values()):
        sub_keep = keep if keep is None or len(groups) == 1 else keep / f"workspace-{i + 1}"
        r = _verify_group(entries, cfg, root, tolerant, sub_keep, echo)
        out.lines += r.lines
        if not r.ok and out.ok:
            out.ok, out.cause = False, r.cause
    return out
