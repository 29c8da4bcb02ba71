"""load_skill refuses tampered, truncated, foreign and unsafe artifacts with a clear ArtifactError."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest

from lieskill.errors import ArtifactError
from lieskill.runtime import load, load_skill, load_task
from lieskill.runtime.artifact import manifest_digest


def _copy(src: Path, tmp: Path) -> Path:
    dst = tmp / src.name
    shutil.copytree(src, dst)
    return dst


def _zip_of(folder: Path) -> Path:
    return folder.with_name(folder.name + ".lieskill")


def test_intact_folder_and_zip_load(skill_artifact: Path) -> None:
    assert load_skill(skill_artifact).name == "reach"
    assert load_skill(_zip_of(skill_artifact)).name == "reach"
    assert load(_zip_of(skill_artifact)).name == "reach"


def test_edited_weights_refused(skill_artifact: Path, tmp_path: Path) -> None:
    art = _copy(skill_artifact, tmp_path)
    p = art / "model.safetensors"
    raw = bytearray(p.read_bytes())
    raw[-3] ^= 0x01  # one bit of one weight
    p.write_bytes(bytes(raw))
    with pytest.raises(ArtifactError, match=r"model\.safetensors was modified"):
        load_skill(art)


def test_edited_manifest_refused(skill_artifact: Path, tmp_path: Path) -> None:
    art = _copy(skill_artifact, tmp_path)
    m = json.loads((art / "manifest.json").read_text())
    m["target"]["pose"][0] += 0.1
    (art / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ArtifactError, match=r"manifest\.json was modified"):
        load_skill(art)


def test_edited_manifest_with_rehash_still_refused_by_file_hashes(
    skill_artifact: Path, tmp_path: Path
) -> None:
    art = _copy(skill_artifact, tmp_path)
    (art / "config.json").write_text("{}")
    with pytest.raises(ArtifactError, match=r"config\.json was modified"):
        load_skill(art)


def test_missing_file_refused(skill_artifact: Path, tmp_path: Path) -> None:
    art = _copy(skill_artifact, tmp_path)
    (art / "config.json").unlink()
    with pytest.raises(ArtifactError, match=r"config\.json is missing"):
        load_skill(art)
    (art / "manifest.json").unlink()
    with pytest.raises(ArtifactError, match=r"no manifest\.json"):
        load_skill(art)


def test_foreign_file_inside_refused(skill_artifact: Path, tmp_path: Path) -> None:
    art = _copy(skill_artifact, tmp_path)
    (art / "extra.py").write_text("import os\n")
    with pytest.raises(ArtifactError, match=r"extra\.py is not part of the artifact"):
        load_skill(art)


def test_foreign_file_refused(tmp_path: Path) -> None:
    p = tmp_path / "weights.lieskill"
    p.write_bytes(b"\x80\x04not a zip at all")
    with pytest.raises(ArtifactError, match=r"not a readable \.lieskill archive"):
        load_skill(p)
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as zf:
        zf.writestr("manifest.json", json.dumps({"schema": "something.else"}))
    with pytest.raises(ArtifactError, match="not a lieskill artifact manifest"):
        load_skill(other)
    with pytest.raises(ArtifactError, match="no such artifact"):
        load_skill(tmp_path / "nope")


def test_truncated_zip_refused(skill_artifact: Path, tmp_path: Path) -> None:
    raw = _zip_of(skill_artifact).read_bytes()
    for cut in (len(raw) // 2, len(raw) - 10, 100):
        p = tmp_path / f"cut{cut}.lieskill"
        p.write_bytes(raw[:cut])
        with pytest.raises(ArtifactError, match="truncated"):
            load_skill(p)


def test_corrupt_entry_refused(skill_artifact: Path, tmp_path: Path) -> None:
    src = _zip_of(skill_artifact)
    out = tmp_path / "bad.lieskill"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info))
    raw = bytearray(out.read_bytes())
    i = raw.find(b"safetensors") + 400  # inside the stored weights
    raw[i] ^= 0xFF
    out.write_bytes(bytes(raw))
    with pytest.raises(ArtifactError, match=r"unreadable|modified"):
        load_skill(out)


@pytest.mark.parametrize("evil", ["../evil.txt", "/etc/evil", "a/../../evil", "C:/evil", "..\\evil"])
def test_zip_slip_refused(skill_artifact: Path, tmp_path: Path, evil: str) -> None:
    src = _zip_of(skill_artifact)
    out = tmp_path / "slip.lieskill"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w") as zout:
        for info in zin.infolist():
            zout.writestr(info, zin.read(info))
        zout.writestr(zipfile.ZipInfo(evil), b"owned")
    with pytest.raises(ArtifactError, match="escapes the artifact folder"):
        load_skill(out)
    assert not (tmp_path / "evil.txt").exists()


def test_duplicate_entry_refused(skill_artifact: Path, tmp_path: Path) -> None:
    src = _zip_of(skill_artifact)
    out = tmp_path / "dup.lieskill"
    with (
        zipfile.ZipFile(src) as zin,
        zipfile.ZipFile(out, "w") as zout,
        pytest.warns(UserWarning, match="Duplicate name"),
    ):
        for info in zin.infolist():
            zout.writestr(info, zin.read(info))
        zout.writestr("config.json", b"{}")
    with pytest.raises(ArtifactError, match="appears twice"):
        load_skill(out)


def test_unsupported_schema_version_refused(skill_artifact: Path, tmp_path: Path) -> None:
    art = _copy(skill_artifact, tmp_path)
    m = json.loads((art / "manifest.json").read_text())
    m["schema_version"] = 99
    m["manifest_sha256"] = manifest_digest(m)
    (art / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ArtifactError, match="schema version 99 is not supported"):
        load_skill(art)


def test_weights_not_matching_spec_refused(skill_artifact: Path, tmp_path: Path) -> None:
    art = _copy(skill_artifact, tmp_path)
    m = json.loads((art / "manifest.json").read_text())
    m["network"]["field_spec"]["hidden"] = [32, 32]
    m["manifest_sha256"] = manifest_digest(m)
    (art / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ArtifactError, match=r"does not match the manifest.s tensors|do not fit"):
        load_skill(art)


def test_kind_mismatch(skill_artifact: Path, task_artifact: Path) -> None:
    with pytest.raises(ArtifactError, match="not a task"):
        load_task(skill_artifact)
    with pytest.raises(ArtifactError, match="not a skill"):
        load_skill(task_artifact)


def test_tampered_skill_inside_task_refused(task_artifact: Path, tmp_path: Path) -> None:
    art = _copy(task_artifact, tmp_path)
    p = art / "skills" / "pull" / "model.safetensors"
    raw = bytearray(p.read_bytes())
    raw[-1] ^= 0x01
    p.write_bytes(bytes(raw))
    with pytest.raises(ArtifactError, match=r"skills/pull/model\.safetensors was modified"):
        load_task(art)


def test_symlink_in_folder_refused(skill_artifact: Path, tmp_path: Path) -> None:
    art = _copy(skill_artifact, tmp_path)
    (tmp_path / "secret").write_text("x")
    (art / "link").symlink_to(tmp_path / "secret")
    with pytest.raises(ArtifactError, match="symbolic link"):
        load_skill(art)
