"""Reading an artifact (folder or ``.lieskill`` zip) and verifying it before anything is built.

Plain ``json``, ``hashlib`` and ``zipfile`` only (no pydantic, no training stack).
The checks, in order: the path is a folder or a zip; zip entries are plain,
relative, inside the archive's root (no ``..``, no absolute path, no drive, no
backslash, no symlink, no duplicate) and readable (a truncated or corrupt
archive fails here); ``manifest.json`` parses, has the lieskill schema and a
supported version and its self-hash matches; every file listed in
``files`` is present with that sha256; no file is present that the manifest
does not list. Any failure raises :class:`~lieskill.errors.ArtifactError`
naming the file and the fix, and nothing is returned.
"""

from __future__ import annotations

import hashlib
import json
import stat
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from lieskill.errors import ArtifactError

__all__ = [
    "ARTIFACT_SCHEMA",
    "ARTIFACT_SUFFIX",
    "MANIFEST_FILE",
    "SUPPORTED_SCHEMA_VERSIONS",
    "ArtifactFiles",
    "canonical_json",
    "manifest_digest",
    "read_artifact",
]

ARTIFACT_SCHEMA = "lieskill.artifact"
SUPPORTED_SCHEMA_VERSIONS = (1,)
MANIFEST_FILE = "manifest.json"
ARTIFACT_SUFFIX = ".lieskill"
_MAX_BYTES = 2 << 30  # refuse absurd archives (zip bombs) before reading them


def canonical_json(value: Any) -> str:
    """The canonical JSON text hashed for manifests (same as :mod:`lieskill.schemas.manifest`)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def manifest_digest(manifest: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of ``manifest`` without its ``manifest_sha256`` key."""
    body = {k: v for k, v in manifest.items() if k != "manifest_sha256"}
    return hashlib.sha256(canonical_json(body).encode()).hexdigest()


@dataclass(frozen=True)
class ArtifactFiles:
    """A verified artifact in memory.

    Attributes:
        source: the folder or zip it was read from.
        manifest: the parsed, verified manifest.
        files: relative path → bytes of every file (the manifest included).
    """

    source: Path
    manifest: dict[str, Any]
    files: dict[str, bytes]

    def sub(self, prefix: str) -> ArtifactFiles:
        """The nested artifact below ``prefix`` (a task's ``skills/<name>/``), verified on its own."""
        pre = prefix.rstrip("/") + "/"
        inner = {k[len(pre) :]: v for k, v in self.files.items() if k.startswith(pre)}
        return _verify(self.source / prefix, inner)


def _safe_name(name: str, where: Path) -> str:
    bad = (
        not name
        or name.startswith(("/", "\\"))
        or "\\" in name
        or (len(name) > 1 and name[1] == ":")
        or any(part in ("..", "") for part in PurePosixPath(name).parts)
        or ".." in name.split("/")
    )
    if bad:
        raise ArtifactError(
            f"{where}: archive entry {name!r} escapes the artifact folder (zip-slip); "
            "refusing to load it; re-create the artifact with `lieskill package`"
        )
    return str(PurePosixPath(name))


def _read_zip(path: Path) -> dict[str, bytes]:
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise ArtifactError(
            f"{path}: not a readable {ARTIFACT_SUFFIX} archive ({exc}); the file is truncated, "
            "corrupt or not a lieskill artifact; copy it again or re-create it with `lieskill package`"
        ) from None
    out: dict[str, bytes] = {}
    with zf:
        infos = zf.infolist()
        if sum(i.file_size for i in infos) > _MAX_BYTES:
            raise ArtifactError(f"{path}: the archive unpacks to more than {_MAX_BYTES} bytes; refusing it")
        for info in infos:
            if info.is_dir():
                _safe_name(info.filename.rstrip("/"), path)
                continue
            name = _safe_name(info.filename, path)
            mode = info.external_attr >> 16
            if mode and stat.S_ISLNK(mode):
                raise ArtifactError(f"{path}: archive entry {name!r} is a symbolic link; refusing it")
            if name in out:
                raise ArtifactError(f"{path}: archive entry {name!r} appears twice; refusing it")
            try:
                out[name] = zf.read(info)
            except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
                raise ArtifactError(
                    f"{path}: archive entry {name!r} is unreadable ({exc}); the file is truncated or "
                    "corrupt; copy it again or re-create it with `lieskill package`"
                ) from None
    return out


def _read_dir(path: Path) -> dict[str, bytes]:
    root = path.resolve()
    out: dict[str, bytes] = {}
    for p in sorted(path.rglob("*")):
        rel = p.relative_to(path).as_posix()
        if p.is_symlink():
            raise ArtifactError(f"{path}: {rel} is a symbolic link; an artifact holds plain files only")
        if p.is_dir():
            continue
        if not p.resolve().is_relative_to(root):
            raise ArtifactError(f"{path}: {rel} lies outside the artifact folder; refusing it")
        try:
            out[rel] = p.read_bytes()
        except OSError as exc:
            raise ArtifactError(f"{path}: cannot read {rel} ({exc.strerror})") from None
    return out


def _verify(source: Path, files: dict[str, bytes]) -> ArtifactFiles:
    raw = files.get(MANIFEST_FILE)
    if raw is None:
        raise ArtifactError(
            f"{source}: no {MANIFEST_FILE}; this is not a lieskill artifact "
            "(write one with `lieskill package`)"
        )
    try:
        manifest = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ArtifactError(
            f"{source}: {MANIFEST_FILE} is not valid JSON ({exc}); the artifact is damaged"
        ) from None
    if not isinstance(manifest, dict) or manifest.get("schema") != ARTIFACT_SCHEMA:
        found = manifest.get("schema") if isinstance(manifest, dict) else None
        raise ArtifactError(
            f"{source}: {MANIFEST_FILE} is not a lieskill artifact manifest "
            f"(schema {found!r}, expected {ARTIFACT_SCHEMA!r})"
        )
    version = manifest.get("schema_version")
    if version not in SUPPORTED_SCHEMA_VERSIONS:
        raise ArtifactError(
            f"{source}: artifact schema version {version!r} is not supported by this runtime "
            f"(supported: {list(SUPPORTED_SCHEMA_VERSIONS)}); re-package the skill with this lieskill "
            "or upgrade lieskill"
        )
    recorded = manifest.get("manifest_sha256")
    try:
        actual = manifest_digest(manifest)
    except ValueError as exc:
        raise ArtifactError(f"{source}: {MANIFEST_FILE} holds non-finite numbers ({exc})") from None
    if recorded != actual:
        raise ArtifactError(
            f"{source}: {MANIFEST_FILE} was modified after packaging (its sha256 {actual[:12]}… does "
            f"not match the recorded {str(recorded)[:12]}…); refusing it; "
            "re-create it with `lieskill package`"
        )
    listed = manifest.get("files")
    if not isinstance(listed, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in listed.items()
    ):
        raise ArtifactError(f"{source}: {MANIFEST_FILE} has no valid 'files' table")
    for name, digest in sorted(listed.items()):
        data = files.get(name)
        if data is None:
            raise ArtifactError(
                f"{source}: {name} is missing (listed in {MANIFEST_FILE}); the artifact is incomplete; "
                "copy it again or re-create it with `lieskill package`"
            )
        got = hashlib.sha256(data).hexdigest()
        if got != digest:
            raise ArtifactError(
                f"{source}: {name} was modified after packaging (sha256 {got[:12]}…, recorded "
                f"{digest[:12]}…); refusing it; re-create the artifact with `lieskill package`"
            )
    extra = sorted(set(files) - set(listed) - {MANIFEST_FILE})
    if extra:
        raise ArtifactError(
            f"{source}: {extra[0]} is not part of the artifact (not listed in {MANIFEST_FILE}); "
            "refusing a foreign file; remove it or re-create the artifact with `lieskill package`"
        )
    return ArtifactFiles(source, manifest, files)


def read_artifact(path: str | Path) -> ArtifactFiles:
    """Read and verify an artifact folder or ``.lieskill`` zip.

    Args:
        path: the artifact folder (``artifacts/<name>/``) or its zip.

    Returns:
        The verified files and manifest.

    Raises:
        ArtifactError: missing, foreign, truncated, tampered or unsafe artifact.
    """
    p = Path(path)
    if p.is_dir():
        files = _read_dir(p)
    elif p.is_file():
        files = _read_zip(p)
    else:
        raise ArtifactError(
            f"{p}: no such artifact (give an artifacts/<name>/ folder or a {ARTIFACT_SUFFIX} file)"
        )
    return _verify(p, files)
