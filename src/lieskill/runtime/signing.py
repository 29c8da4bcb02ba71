"""Ed25519 signatures of artifact manifests (``lieskill package --sign``, ``load_skill(trusted_keys=...)``).

The manifest already carries the sha256 of every other file, so signing the
manifest signs the artifact. A signed manifest holds

* ``signer``: ``{"algorithm": "ed25519", "public_key": <base64 of the 32-byte key>,
  "fingerprint": <sha256 hex of those 32 bytes>}`` — part of what is signed;
* ``signature``: base64 of the 64-byte Ed25519 signature of
  ``b"lieskill.artifact.signature.v1"``, a NUL byte, then ``canonical_json(manifest without
  "manifest_sha256" and "signature")``.

``manifest_sha256`` is computed last, over everything but itself (as for an
unsigned manifest), so older runtimes still read signed artifacts. Whoever
re-writes a signed manifest (moves the target and re-hashes it) breaks the
signature; whoever strips the signature gets an unsigned artifact, which a
caller asking for ``trusted_keys`` refuses.

The ``cryptography`` package is imported only here and only when a signature
is involved: an unsigned artifact loads with torch and NumPy alone.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import os
import stat
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from lieskill.errors import ArtifactError, ConfigError

__all__ = [
    "PRIVATE_KEY_NAME",
    "SIGNATURE_ALGORITHM",
    "TrustedKey",
    "check_signature",
    "fingerprint",
    "generate_keypair",
    "load_private_key",
    "public_key_bytes",
    "sign_manifest",
    "signed_payload",
]

SIGNATURE_ALGORITHM = "ed25519"
#: Default file name of a key pair made by :func:`generate_keypair` (the public key adds ``.pub``).
PRIVATE_KEY_NAME = "lieskill_ed25519"
_DOMAIN = b"lieskill.artifact.signature.v1\0"

#: A trusted key: a public key file (PEM), PEM bytes, the 32 raw bytes, or a ``cryptography`` key.
TrustedKey = str | os.PathLike[str] | bytes | Any


def _crypto() -> Any:
    try:
        from cryptography.hazmat.primitives import serialization
        from cryptography.hazmat.primitives.asymmetric import ed25519
    except ImportError:  # pragma: no cover - a dependency; only missing in a broken install
        raise ArtifactError(
            "artifact signatures need the `cryptography` package (pip install cryptography)"
        ) from None
    return ed25519, serialization


def _canonical(value: Any) -> str:
    from lieskill.runtime.artifact import canonical_json

    return canonical_json(value)


def signed_payload(manifest: dict[str, Any]) -> bytes:
    """The bytes an artifact signature signs (domain tag + the canonical manifest body)."""
    body = {k: v for k, v in manifest.items() if k not in ("manifest_sha256", "signature")}
    return _DOMAIN + _canonical(body).encode()


def fingerprint(raw_public_key: bytes) -> str:
    """sha256 hex of a 32-byte Ed25519 public key (what the manifest and ``lieskill info`` show)."""
    return hashlib.sha256(raw_public_key).hexdigest()


def public_key_bytes(key: TrustedKey) -> bytes:
    """The 32 raw bytes of a public key given as a file, PEM bytes, raw bytes or a key object.

    Raises:
        ConfigError: not an Ed25519 public key (the file or value is named).
    """
    ed25519, serialization = _crypto()
    raw_fmt = serialization.Encoding.Raw, serialization.PublicFormat.Raw
    if isinstance(key, ed25519.Ed25519PublicKey):
        return bytes(key.public_bytes(*raw_fmt))
    if isinstance(key, ed25519.Ed25519PrivateKey):
        return bytes(key.public_key().public_bytes(*raw_fmt))
    if isinstance(key, bytes) and len(key) == 32:
        return key
    where = "the key given"
    if isinstance(key, (str, os.PathLike)):
        where = str(key)
        try:
            data = Path(key).read_bytes()[:65536]
        except OSError as exc:
            raise ConfigError(f"{where}: cannot read the public key ({exc.strerror})") from None
    elif isinstance(key, bytes):
        data = key
    else:
        raise ConfigError(f"a trusted key must be a public key file or bytes, got {type(key).__name__}")
    try:
        pub = serialization.load_pem_public_key(data)
    except (ValueError, TypeError):
        try:
            pub = serialization.load_ssh_public_key(data)
        except (ValueError, TypeError, Exception):
            raise ConfigError(
                f"{where}: not an Ed25519 public key (PEM, as `lieskill keygen` writes it)"
            ) from None
    if not isinstance(pub, ed25519.Ed25519PublicKey):
        raise ConfigError(f"{where}: not an Ed25519 public key ({type(pub).__name__})")
    return bytes(pub.public_bytes(*raw_fmt))


def load_private_key(path: str | os.PathLike[str]) -> Any:
    """Read an Ed25519 private key file (PEM, PKCS#8, unencrypted) that only its owner can read.

    Raises:
        ConfigError: missing, readable by others (like ssh, a key others can read is
            refused), or not an Ed25519 private key.
    """
    ed25519, serialization = _crypto()
    p = Path(path)
    try:
        st = os.stat(p)
        data = p.read_bytes()[:65536]
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the signing key ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{p}: the signing key is not a regular file")
    if st.st_mode & 0o077:
        raise ConfigError(
            f"{p}: the private signing key is accessible to others (mode {st.st_mode & 0o777:o}); "
            f"make it private with `chmod 600 {p}`"
        )
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"{p}: not an unencrypted PEM private key ({exc})") from None
    if not isinstance(key, ed25519.Ed25519PrivateKey):
        kind = type(key).__name__
        raise ConfigError(f"{p}: not an Ed25519 private key ({kind}); make one with `lieskill keygen`")
    return key


def generate_keypair(out_dir: str | os.PathLike[str], name: str = PRIVATE_KEY_NAME) -> tuple[Path, Path]:
    """Write a new Ed25519 key pair: ``out_dir/name`` (private, mode 0600) and ``name.pub``.

    Existing files are never overwritten.

    Returns:
        (private key file, public key file).

    Raises:
        ConfigError: a key file already exists, or the folder cannot be written.
    """
    ed25519, serialization = _crypto()
    d = Path(out_dir)
    priv, pub = d / name, d / f"{name}.pub"
    for p in (priv, pub):
        if os.path.lexists(p):
            raise ConfigError(f"{p}: already exists; keygen never overwrites a key (choose another --out)")
    key = ed25519.Ed25519PrivateKey.generate()
    pem = key.private_bytes(
        serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
    )
    pub_pem = key.public_key().public_bytes(
        serialization.Encoding.PEM, serialization.PublicFormat.SubjectPublicKeyInfo
    )
    try:
        d.mkdir(parents=True, exist_ok=True)
        for path, data, mode in ((priv, pem, 0o600), (pub, pub_pem, 0o644)):
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), mode)
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(path, mode)  # whatever the umask
    except OSError as exc:
        raise ConfigError(f"{d}: cannot write the key pair ({exc.strerror})") from None
    return priv, pub


def sign_manifest(manifest: dict[str, Any], private_key: Any) -> dict[str, Any]:
    """A copy of ``manifest`` with ``signer`` and ``signature`` (and ``manifest_sha256`` recomputed)."""
    from lieskill.runtime.artifact import manifest_digest

    raw = public_key_bytes(private_key)
    doc = {k: v for k, v in manifest.items() if k not in ("signer", "signature", "manifest_sha256")}
    doc["signer"] = {
        "algorithm": SIGNATURE_ALGORITHM,
        "public_key": base64.b64encode(raw).decode(),
        "fingerprint": fingerprint(raw),
    }
    doc["signature"] = base64.b64encode(private_key.sign(signed_payload(doc))).decode()
    doc["manifest_sha256"] = manifest_digest(doc)
    return doc


def _b64(value: Any, size: int) -> bytes | None:
    if not isinstance(value, str) or len(value) > 4 * size:
        return None
    try:
        out = base64.b64decode(value, validate=True)
    except (binascii.Error, ValueError):
        return None
    return out if len(out) == size else None


def check_signature(
    manifest: dict[str, Any], source: Path | str, trusted_keys: Iterable[TrustedKey] | None = None
) -> str | None:
    """Verify a manifest's signature (if it has one) and, when asked, that a trusted key made it.

    Args:
        manifest: a manifest whose self-hash is checked.
        source: the artifact (for messages).
        trusted_keys: ``None``: an unsigned artifact is accepted (a signed one must
            still verify); otherwise the artifact must be signed by one of these keys.

    Returns:
        The signer's fingerprint, or ``None`` for an unsigned artifact.

    Raises:
        ArtifactError: unsigned when trust was asked for, a malformed or invalid
            signature (the manifest was changed after signing), or an untrusted signer.
    """
    signer, signature = manifest.get("signer"), manifest.get("signature")
    if signer is None and signature is None:
        if trusted_keys is not None:
            raise ArtifactError(
                f"{source}: the artifact is not signed, and a signed one was asked for (trusted keys); "
                "package it with `lieskill package --sign KEY`"
            )
        return None
    ok = isinstance(signer, dict) and signer.get("algorithm") == SIGNATURE_ALGORITHM
    raw = _b64(signer.get("public_key"), 32) if isinstance(signer, dict) else None
    sig = _b64(signature, 64)
    if not ok or raw is None or sig is None or dict(signer or {}).get("fingerprint") != fingerprint(raw):
        raise ArtifactError(
            f"{source}: manifest.json has a malformed signature (signer/signature); refusing it; "
            "re-package it with `lieskill package --sign KEY`"
        )
    ed25519, _ = _crypto()
    from cryptography.exceptions import InvalidSignature

    try:
        ed25519.Ed25519PublicKey.from_public_bytes(raw).verify(sig, signed_payload(manifest))
    except InvalidSignature:
        raise ArtifactError(
            f"{source}: the signature of manifest.json does not match its content (signed by "
            f"{fingerprint(raw)[:16]}…): the manifest was changed after signing; refusing it"
        ) from None
    fp = fingerprint(raw)
    if trusted_keys is not None:
        trusted = {fingerprint(public_key_bytes(k)) for k in trusted_keys}
        if fp not in trusted:
            raise ArtifactError(
                f"{source}: signed by key {fp[:16]}…, which is not one of the {len(trusted)} trusted "
                "key(s); refusing it"
            )
    return fp
