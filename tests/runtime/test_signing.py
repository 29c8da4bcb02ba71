"""Issue 11.4: Ed25519-signed artifacts; a re-written, re-hashed manifest no longer loads as trusted."""

from __future__ import annotations

import base64
import json
import os
import shutil
import stat
from pathlib import Path
from typing import Any

import pytest
from artifact_factory import packaged, se3_skill_data, trained

from lieskill.errors import ArtifactError, ConfigError
from lieskill.runtime import load, load_skill, load_task, read_artifact
from lieskill.runtime.artifact import manifest_digest
from lieskill.runtime.signing import (
    fingerprint,
    generate_keypair,
    load_private_key,
    public_key_bytes,
    sign_manifest,
)
from lieskill.stages.package import package_skill, package_task


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("keys")
    priv, pub = generate_keypair(d / "alice")
    mallory, mallory_pub = generate_keypair(d / "mallory")
    return {"priv": priv, "pub": pub, "mallory": mallory, "mallory_pub": mallory_pub}


@pytest.fixture(scope="module")
def signed(tmp_path_factory: pytest.TempPathFactory, keys: dict[str, Path]) -> Path:
    tmp = tmp_path_factory.mktemp("signed")
    data = se3_skill_data()
    return package_skill(trained(tmp, data), data, tmp / "artifacts", sign_key=keys["priv"])


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _rewrite(art: Path, edit: Any) -> dict[str, Any]:
    m = json.loads((art / "manifest.json").read_text())
    edit(m)
    m["manifest_sha256"] = manifest_digest(m)
    (art / "manifest.json").write_text(json.dumps(m))
    return m


def test_keygen_writes_a_private_key_only_its_owner_reads(tmp_path: Path) -> None:
    priv, pub = generate_keypair(tmp_path / "k")
    assert stat.S_IMODE(os.stat(priv).st_mode) == 0o600
    assert b"PRIVATE KEY" in priv.read_bytes() and b"PUBLIC KEY" in pub.read_bytes()
    assert len(public_key_bytes(pub)) == 32
    with pytest.raises(ConfigError, match="already exists"):
        generate_keypair(tmp_path / "k")
    os.chmod(priv, 0o644)
    with pytest.raises(ConfigError, match="accessible to others"):
        load_private_key(priv)
    with pytest.raises(ConfigError, match="not an Ed25519 public key"):
        public_key_bytes(b"not a key at all")


def test_signed_artifact_records_its_signer_and_loads_as_trusted(signed: Path, keys: dict[str, Path]) -> None:
    m = json.loads((signed / "manifest.json").read_text())
    fp = fingerprint(public_key_bytes(keys["pub"]))
    assert m["signer"]["fingerprint"] == fp and m["signer"]["algorithm"] == "ed25519"
    assert len(base64.b64decode(m["signature"])) == 64
    for path in (signed, signed.with_name(signed.name + ".lieskill")):
        assert read_artifact(path).signer == fp
        assert read_artifact(path, trusted_keys=[keys["pub"]]).signer == fp
        assert load_skill(path, trusted_keys=[keys["pub"]]).name == "reach"
        assert load(path, trusted_keys=[keys["mallory_pub"], keys["pub"]]).name == "reach"
    assert load_skill(signed).name == "reach"  # no trust asked for: loads, signature still checked


def test_unsigned_artifact_loads_unless_a_trusted_one_is_asked_for(
    skill_artifact: Path, keys: dict[str, Path]
) -> None:
    assert read_artifact(skill_artifact).signer is None
    assert load_skill(skill_artifact).name == "reach"
    with pytest.raises(ArtifactError, match="not signed"):
        load_skill(skill_artifact, trusted_keys=[keys["pub"]])
    with pytest.raises(ArtifactError, match="not signed"):
        load_skill(skill_artifact, trusted_keys=[])


def test_other_signer_is_refused(signed: Path, keys: dict[str, Path]) -> None:
    with pytest.raises(ArtifactError, match="not one of the 1 trusted key"):
        load_skill(signed, trusted_keys=[keys["mallory_pub"]])


def test_rewritten_manifest_with_the_target_moved_is_refused(
    signed: Path, keys: dict[str, Path], tmp_path: Path
) -> None:
    """The attack of issue 11.4: move the target, re-hash the manifest — the signature breaks."""
    art = _copy(signed, tmp_path / "moved")
    _rewrite(art, lambda m: m["target"]["pose"].__setitem__(0, m["target"]["pose"][0] + 0.3))
    for trusted in (None, [keys["pub"]]):
        with pytest.raises(ArtifactError, match="changed after signing"):
            load_skill(art, trusted_keys=trusted)


def test_stripped_signature_is_an_unsigned_artifact(
    signed: Path, keys: dict[str, Path], tmp_path: Path
) -> None:
    art = _copy(signed, tmp_path / "stripped")
    _rewrite(art, lambda m: (m.pop("signer"), m.pop("signature"), m["target"]["pose"].__setitem__(0, 9.0)))
    assert load_skill(art).name == "reach"  # an unsigned artifact, as anyone could write
    with pytest.raises(ArtifactError, match="not signed"):
        load_skill(art, trusted_keys=[keys["pub"]])


def test_resigned_by_an_attacker_is_refused_by_the_trusted_keys(
    signed: Path, keys: dict[str, Path], tmp_path: Path
) -> None:
    art = _copy(signed, tmp_path / "resigned")
    m = json.loads((art / "manifest.json").read_text())
    m["target"]["pose"][0] += 0.3
    (art / "manifest.json").write_text(json.dumps(sign_manifest(m, load_private_key(keys["mallory"]))))
    assert load_skill(art).name == "reach"  # valid, by someone
    with pytest.raises(ArtifactError, match="not one of the 1 trusted"):
        load_skill(art, trusted_keys=[keys["pub"]])


@pytest.mark.parametrize(
    "edit",
    [
        lambda m: m["signer"].__setitem__("algorithm", "rsa"),
        lambda m: m.__setitem__("signature", "bm90IGEgc2lnbmF0dXJl"),
        lambda m: m["signer"].__setitem__("fingerprint", "0" * 64),
        lambda m: m.__setitem__("signer", "alice"),
    ],
)
def test_malformed_signature_is_refused(signed: Path, tmp_path: Path, edit: Any) -> None:
    art = _copy(signed, tmp_path / "bad")
    _rewrite(art, edit)
    with pytest.raises(ArtifactError, match="malformed signature"):
        load_skill(art)


def test_signed_task_covers_its_skills(tmp_path: Path, keys: dict[str, Path]) -> None:
    a = packaged(tmp_path / "a", se3_skill_data("one"), "linear")
    task = package_task("both", [a], tmp_path / "artifacts", sign_key=keys["priv"])
    assert load_task(task, trusted_keys=[keys["pub"]]).skills[0].name == "one"
    art = _copy(task, tmp_path / "tampered")
    p = art / "skills" / "one" / "config.json"
    p.write_text("{}")
    with pytest.raises(ArtifactError, match="modified"):
        load_task(art, trusted_keys=[keys["pub"]])
