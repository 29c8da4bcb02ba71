"""One hasher for the whole project: files, folders and canonical JSON agree wherever they are recorded."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import pytest

from lieskill.digest import canonical_json, file_sha256, json_sha256, sha256_hex, tree_sha256
from lieskill.pipeline.cache import content_hash
from lieskill.runtime.artifact import canonical_json as runtime_canonical_json
from lieskill.runtime.artifact import manifest_digest
from lieskill.schemas.manifest import canonical_json as schema_canonical_json
from lieskill.schemas.manifest import manifest_digest as schema_manifest_digest
from lieskill.stages.ingest.hashing import sha256_of


def _folder(root: Path) -> Path:
    (root / "sub").mkdir(parents=True)
    (root / "a.txt").write_bytes(b"alpha")
    (root / "sub" / "b.bin").write_bytes(bytes(range(256)) * 5000)  # > one read block
    return root


def test_a_file_hashes_to_the_sha256_of_its_bytes(tmp_path: Path) -> None:
    p = _folder(tmp_path / "f") / "sub" / "b.bin"
    assert file_sha256(p) == hashlib.sha256(p.read_bytes()).hexdigest() == sha256_hex(p.read_bytes())
    assert tree_sha256(p) == file_sha256(p)


def test_a_folder_hashes_its_sorted_relpaths_and_file_digests(tmp_path: Path) -> None:
    root = _folder(tmp_path / "f")
    lines = [f"{rel}\0{file_sha256(root / rel)}\n" for rel in ("a.txt", "sub/b.bin")]
    assert tree_sha256(root) == hashlib.sha256("".join(lines).encode()).hexdigest()


def test_hidden_entries_are_left_out_by_every_recorder(tmp_path: Path) -> None:
    root = _folder(tmp_path / "f")
    before = tree_sha256(root)
    (root / ".cache").mkdir()
    (root / ".cache" / "x").write_text("temporary")
    (root / "sub" / ".tmp-1").write_text("half-written")
    assert tree_sha256(root) == before == content_hash(root) == sha256_of(root)
    (root / "sub" / "b.bin").write_bytes(b"changed")
    assert tree_sha256(root) != before


def test_a_missing_path_is_an_error_here_and_missing_for_the_pipeline(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no such file or folder"):
        tree_sha256(tmp_path / "nothing")
    assert content_hash(tmp_path / "nothing") == "missing"


def test_one_canonical_json_for_manifests_and_signatures() -> None:
    doc = {"b": [1, 2.5, "ü"], "a": {"y": None, "x": True}}
    text = canonical_json(doc)
    assert text == '{"a":{"x":true,"y":null},"b":[1,2.5,"\\u00fc"]}'
    assert runtime_canonical_json is canonical_json and schema_canonical_json is canonical_json
    assert schema_manifest_digest is manifest_digest
    assert json_sha256(doc) == hashlib.sha256(text.encode()).hexdigest()
    assert manifest_digest(doc | {"manifest_sha256": "x"}) == json_sha256(doc)
    with pytest.raises(ValueError):
        canonical_json({"a": math.nan})
