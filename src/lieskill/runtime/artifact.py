"""Reading an artifact (folder or ``.lieskill`` zip) and verifying it before anything is built.

Plain ``json``, :mod:`lieskill.digest` and ``zipfile`` only (no pydantic, no training stack).
The checks, in order, each before the next reads anything:

1. the path is a folder or a regular zip file;
2. the entries are listed without reading one: zip entries are plain, relative,
   inside the archive's root (no ``..``, no absolute path, no drive, no
   backslash, no symlink, no duplicate), folder entries are regular files (a
   symlink, FIFO, device or socket is refused without opening it); their number,
   each one's size, their total and each zip entry's compression ratio are
   within :data:`~lieskill.runtime.limits.LIMITS`;
3. ``manifest.json`` (bounded size) parses, is not nested absurdly deep, has the
   lieskill schema and a supported version, its self-hash matches and its
   fields have the types the runtime reads (:func:`check_structure`);
4. no file is present that the manifest does not list (unlisted zip entries are
   never decompressed), and every listed file is present;
5. a signed manifest's Ed25519 signature verifies, and with ``trusted_keys`` the
   artifact must be signed by one of them (:mod:`lieskill.runtime.signing`);
6. each listed file is read (never more bytes than its entry declares; a zip
   entry's CRC is checked) and has its recorded sha256.

Any failure raises :class:`~lieskill.errors.ArtifactError` naming the file and
the fix, and nothing is returned.
"""

from __future__ import annotations

import json
import os
import stat
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from lieskill.digest import canonical_json, json_sha256, sha256_hex
from lieskill.errors import ArtifactError
from lieskill.runtime import limits as _limits
from lieskill.runtime.limits import check_depth
from lieskill.runtime.manifest_check import check_structure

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


def manifest_digest(manifest: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of ``manifest`` without its ``manifest_sha256`` key."""
    return json_sha256({k: v for k, v in manifest.items() if k != "manifest_sha256"})


@dataclass(frozen=True)
class ArtifactFiles:
    """A verified artifact in memory.

    Attributes:
        source: the folder or zip it was read from.
        manifest: the parsed, verified manifest.
        files: relative path → bytes of every file (the manifest included).
        signer: the fingerprint of the key whose signature verified, or None (unsigned).
    """

    source: Path
    manifest: dict[str, Any]
    files: dict[str, bytes]
    signer: str | None = None

    def sub(self, prefix: str) -> ArtifactFiles:
        """The nested artifact below ``prefix`` (a task's ``skills/<name>/``), verified on its own."""
        pre = prefix.rstrip("/") + "/"
        inner = {k[len(pre) :]: v for k, v in self.files.items() if k.startswith(pre)}
        return _verify(_MemSource(self.source / prefix, inner))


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


class _Source:
    """The files of an artifact, listed (name → size) without reading any, then read one by one."""

    def __init__(self, where: Path, sizes: dict[str, int]) -> None:
        self.where = where
        self.sizes = sizes
        lim = _limits.LIMITS
        if len(sizes) > lim.entries:
            raise ArtifactError(f"{where}: holds {len(sizes)} files (at most {lim.entries}); refusing it")
        for name, size in sizes.items():
            if size > lim.file_bytes:
                raise ArtifactError(
                    f"{where}: {name} is {size} bytes unpacked (at most {lim.file_bytes}); refusing it "
                    "before reading it"
                )
        total = sum(sizes.values())
        if total > lim.artifact_bytes:
            raise ArtifactError(
                f"{where}: the artifact unpacks to {total} bytes (at most {lim.artifact_bytes}); "
                "refusing it before reading it"
            )

    def read(self, name: str) -> bytes:
        """The bytes of one listed file (never more than its listed size)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the archive."""


class _ZipSource(_Source):
    def __init__(self, path: Path) -> None:
        try:
            self.zf = zipfile.ZipFile(path)
        except (zipfile.BadZipFile, OSError, ValueError) as exc:
            raise ArtifactError(
                f"{path}: not a readable {ARTIFACT_SUFFIX} archive ({exc}); the file is truncated, "
                "corrupt or not a lieskill artifact; copy it again or re-create it with `lieskill package`"
            ) from None
        try:
            infos = self.zf.infolist()
            if len(infos) > _limits.LIMITS.entries:
                n, most = len(infos), _limits.LIMITS.entries
                raise ArtifactError(f"{path}: holds {n} entries (at most {most}); refusing it")
            self.infos: dict[str, zipfile.ZipInfo] = {}
            for info in infos:
                if info.is_dir():
                    _safe_name(info.filename.rstrip("/"), path)
                    continue
                name = _safe_name(info.filename, path)
                mode = info.external_attr >> 16
                if mode and stat.S_ISLNK(mode):
                    raise ArtifactError(f"{path}: archive entry {name!r} is a symbolic link; refusing it")
                if name in self.infos:
                    raise ArtifactError(f"{path}: archive entry {name!r} appears twice; refusing it")
                lim = _limits.LIMITS
                ratio = info.file_size / max(info.compress_size, 1)
                if info.file_size > lim.ratio_floor_bytes and ratio > lim.compression_ratio:
                    raise ArtifactError(
                        f"{path}: archive entry {name!r} unpacks {ratio:.0f}× ({info.compress_size} → "
                        f"{info.file_size} bytes; at most {lim.compression_ratio:.0f}×): a zip bomb, "
                        "not a lieskill artifact; refusing it before decompressing it"
                    )
                self.infos[name] = info
            super().__init__(path, {n: i.file_size for n, i in self.infos.items()})
        except BaseException:
            self.zf.close()
            raise

    def read(self, name: str) -> bytes:
        info = self.infos[name]
        try:
            with self.zf.open(info) as fh:
                data = fh.read(info.file_size + 1)  # bounded: never more than it declares
        except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError) as exc:
            raise ArtifactError(
                f"{self.where}: archive entry {name!r} is unreadable ({exc}); the file is truncated or "
                "corrupt; copy it again or re-create it with `lieskill package`"
            ) from None
        if len(data) != info.file_size:
            raise ArtifactError(
                f"{self.where}: archive entry {name!r} does not hold the {info.file_size} bytes its "
                "directory declares; the archive is corrupt or crafted; refusing it"
            )
        return data

    def close(self) -> None:
        self.zf.close()


class _DirSource(_Source):
    def __init__(self, path: Path) -> None:
        sizes: dict[str, int] = {}
        for dirpath, dirnames, filenames in os.walk(path, followlinks=False):
            for name in [*dirnames, *filenames]:
                p = Path(dirpath) / name
                rel = p.relative_to(path).as_posix()
                try:
                    st = os.lstat(p)
                except OSError as exc:
                    raise ArtifactError(f"{path}: cannot read {rel} ({exc.strerror})") from None
                if stat.S_ISLNK(st.st_mode):
                    raise ArtifactError(
                        f"{path}: {rel} is a symbolic link; an artifact holds plain files only"
                    )
                if stat.S_ISDIR(st.st_mode):
                    continue
                if not stat.S_ISREG(st.st_mode):
                    raise ArtifactError(
                        f"{path}: {rel} is a {_kind(st.st_mode)}, not a regular file; an artifact holds "
                        "plain files only; refusing it without opening it"
                    )
                sizes[rel] = st.st_size
                if len(sizes) > _limits.LIMITS.entries:
                    most = _limits.LIMITS.entries
                    raise ArtifactError(f"{path}: holds more than {most} files; refusing it")
        super().__init__(path, sizes)

    def read(self, name: str) -> bytes:
        p = self.where / name
        flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
        try:
            fd = os.open(p, flags | getattr(os, "O_CLOEXEC", 0))
        except OSError as exc:
            raise ArtifactError(f"{self.where}: cannot read {name} ({exc.strerror})") from None
        with os.fdopen(fd, "rb") as fh:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                raise ArtifactError(f"{self.where}: {name} is not a regular file; refusing it")
            size = self.sizes[name]
            data = fh.read(size + 1)
        if len(data) != size:
            raise ArtifactError(f"{self.where}: {name} changed while it was read; refusing it")
        return data


class _MemSource(_Source):
    def __init__(self, where: Path, files: dict[str, bytes]) -> None:
        self.files = files
        super().__init__(where, {k: len(v) for k, v in files.items()})

    def read(self, name: str) -> bytes:
        return self.files[name]


def _kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "named pipe (FIFO)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "device"
    if stat.S_ISSOCK(mode):
        return "socket"
    return "special file"


def _parse_manifest(source: Path, raw: bytes) -> dict[str, Any]:
    try:
        manifest = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ArtifactError(
            f"{source}: {MANIFEST_FILE} is not valid JSON ({exc}); the artifact is damaged"
        ) from None
    except RecursionError:
        raise ArtifactError(
            f"{source}: {MANIFEST_FILE} is nested too deeply to be a lieskill manifest; refusing it"
        ) from None
    check_depth(manifest, source)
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
    check_structure(manifest, source)
    return manifest


def _verify(src: _Source, trusted_keys: Iterable[Any] | None = None) -> ArtifactFiles:
    source = src.where
    if MANIFEST_FILE not in src.sizes:
        raise ArtifactError(
            f"{source}: no {MANIFEST_FILE}; this is not a lieskill artifact "
            "(write one with `lieskill package`)"
        )
    if src.sizes[MANIFEST_FILE] > _limits.LIMITS.manifest_bytes:
        raise ArtifactError(
            f"{source}: {MANIFEST_FILE} is {src.sizes[MANIFEST_FILE]} bytes (at most "
            f"{_limits.LIMITS.manifest_bytes}); refusing it"
        )
    raw = src.read(MANIFEST_FILE)
    manifest = _parse_manifest(source, raw)
    signer = None
    if trusted_keys is not None or "signer" in manifest or "signature" in manifest:
        from lieskill.runtime.signing import check_signature  # cryptography: only when signed

        signer = check_signature(manifest, source, trusted_keys)
    listed: dict[str, str] = manifest["files"]
    extra = sorted(set(src.sizes) - set(listed) - {MANIFEST_FILE})
    if extra:  # before anything else is read or decompressed
        raise ArtifactError(
            f"{source}: {extra[0]} is not part of the artifact (not listed in {MANIFEST_FILE}); "
            "refusing a foreign file; remove it or re-create the artifact with `lieskill package`"
        )
    for name in sorted(listed):
        if name not in src.sizes:
            raise ArtifactError(
                f"{source}: {name} is missing (listed in {MANIFEST_FILE}); the artifact is incomplete; "
                "copy it again or re-create it with `lieskill package`"
            )
    files = {MANIFEST_FILE: raw}
    for name, digest in sorted(listed.items()):
        data = src.read(name)
        got = sha256_hex(data)
        if got != digest:
            raise ArtifactError(
                f"{source}: {name} was modified after packaging (sha256 {got[:12]}…, recorded "
                f"{digest[:12]}…); refusing it; re-create the artifact with `lieskill package`"
            )
        files[name] = data
    return ArtifactFiles(source, manifest, files, signer)


def read_artifact(path: str | Path, trusted_keys: Iterable[Any] | None = None) -> ArtifactFiles:
    """Read and verify an artifact folder or ``.lieskill`` zip.

    Args:
        path: the artifact folder (``artifacts/<name>/``) or its zip.
        trusted_keys: when given, the artifact must carry a valid signature by one of
            these Ed25519 public keys (files, PEM or raw bytes; see
            :mod:`lieskill.runtime.signing`); a signed artifact's signature is always checked.

    Returns:
        The verified files and manifest.

    Raises:
        ArtifactError: missing, foreign, truncated, tampered, unsafe or (with
            ``trusted_keys``) unsigned or untrusted artifact.
    """
    keys = None if trusted_keys is None else list(trusted_keys)
    p = Path(path)
    src: _Source
    if p.is_dir():
        src = _DirSource(p)
    elif p.is_file():
        src = _ZipSource(p)
    elif p.exists():
        raise ArtifactError(
            f"{p}: is neither a folder nor a regular file (a {_kind(p.stat().st_mode)}); "
            f"give an artifacts/<name>/ folder or a {ARTIFACT_SUFFIX} file"
        )
    else:
        raise ArtifactError(
            f"{p}: no such artifact (give an artifacts/<name>/ folder or a {ARTIFACT_SUFFIX} file)"
        )
    try:
        return _verify(src, keys)
    finally:
        src.close()
