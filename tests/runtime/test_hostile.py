"""Issue 11.3 and 11.9: crafted artifacts are refused with one ArtifactError before they cost anything.

Every crafted artifact is made here from the session's packaged skill. Memory
bombs never allocate: the tests assert that the refusal comes from the size check
(the network is never built, the bomb entry never decompressed, the big file
never opened) and use small limits (:data:`lieskill.runtime.limits.LIMITS`)
where a real-size bomb would be needed otherwise.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import shutil
import signal
import struct
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from safetensors.torch import load as load_st
from safetensors.torch import save as save_st

from lieskill.errors import ArtifactError
from lieskill.runtime import limits as limits_mod
from lieskill.runtime import load_skill, read_artifact
from lieskill.runtime import loader as loader_mod
from lieskill.runtime.artifact import manifest_digest


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _rewrite(art: Path, edit: Callable[[dict[str, Any]], None]) -> Path:
    """Edit the manifest of folder ``art`` in place and re-hash it as the packager does."""
    m = json.loads((art / "manifest.json").read_text())
    edit(m)
    m["manifest_sha256"] = manifest_digest(m)
    (art / "manifest.json").write_text(json.dumps(m))
    return art


def _zip(folder: Path, out: Path, extra: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(folder).as_posix())
        for name, data in (extra or {}).items():
            zf.writestr(name, data)
    return out


@pytest.fixture
def art(skill_artifact: Path, tmp_path: Path) -> Path:
    return _copy(skill_artifact, tmp_path / "reach")


@pytest.fixture
def never_built(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if the loader gets as far as building the network."""

    def boom(*_: object, **__: object) -> None:
        raise AssertionError("the network was built before the size check refused it")

    monkeypatch.setattr(loader_mod, "StableVectorField", boom)


@pytest.fixture
def opened(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Names of the zip entries the runtime decompresses."""
    names: list[str] = []
    real = zipfile.ZipFile.open

    def spy(self: zipfile.ZipFile, name: Any, mode: str = "r", *a: Any, **kw: Any) -> Any:
        if mode == "r":
            names.append(name.filename if isinstance(name, zipfile.ZipInfo) else str(name))
        return real(self, name, mode, *a, **kw)

    monkeypatch.setattr(zipfile.ZipFile, "open", spy)
    return names


@contextlib.contextmanager
def _limits(**kw: Any) -> Iterator[None]:
    old = limits_mod.LIMITS
    limits_mod.LIMITS = dataclasses.replace(old, **kw)
    try:
        yield
    finally:
        limits_mod.LIMITS = old


@contextlib.contextmanager
def _deadline(seconds: int) -> Iterator[None]:
    """Turn a hang into a test failure."""

    def fail(*_: object) -> None:
        raise AssertionError(f"still blocked after {seconds} s")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


# ---------------------------------------------------------------------- sizes from the manifest
@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("steps", 1_000_000_000, "steps"),
        ("steps", 1e9, "steps"),
        ("steps", 0, "steps"),
        ("hidden", [20000, 20000], "width"),
        ("hidden", [60000, 60000], "width"),
        ("hidden", [4096] * 12, "parameters"),
        ("hidden", [16] * 100, "layers"),
        ("prim_hidden", [10**9], "width"),
        ("hidden", [16.5, 16], "integers"),
        ("layout", [["pos", 10**6]], "dims"),
        ("scale", [1.0], "scale"),
        ("rate", 0.0, "rate"),
        ("rate", -3.0, "rate"),
        ("speed_bound", "big", "speed_bound"),
        ("rotation", "yes", "rotation"),
    ],
)
def test_network_sizes_are_bounded_before_anything_is_built(
    art: Path, never_built: None, key: str, value: object, match: str
) -> None:
    _rewrite(art, lambda m: m["network"]["field_spec"].__setitem__(key, value))
    with pytest.raises(ArtifactError, match=match) as err:
        load_skill(art)
    assert "refusing the artifact before allocating anything" in str(err.value)


def test_tensor_table_is_bounded(art: Path, never_built: None) -> None:
    _rewrite(art, lambda m: m["network"]["tensors"].__setitem__("flow.psi.huge", [200000, 200000]))
    with pytest.raises(ArtifactError, match=r"exceeds .* parameters"):
        load_skill(art)


def test_parameter_limit_is_what_refuses(art: Path, never_built: None) -> None:
    """The same intact artifact is refused under a smaller parameter budget, by the size check."""
    with _limits(params=100), pytest.raises(ArtifactError, match="parameters"):
        load_skill(art)


def test_safetensors_header_must_match_the_manifest_before_weights_are_read(
    art: Path, never_built: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A weight file whose header claims other (bigger) tensors is refused from its header alone."""
    weights = load_st((art / "model.safetensors").read_bytes())
    name = sorted(weights)[0]
    weights[name] = torch.zeros(3, 3)
    raw = save_st(weights)
    (art / "model.safetensors").write_bytes(raw)
    _rewrite(art, lambda m: m["files"].__setitem__("model.safetensors", hashlib.sha256(raw).hexdigest()))
    monkeypatch.setattr(loader_mod, "load_safetensors", lambda _: pytest.fail("weights were read"))
    with pytest.raises(ArtifactError, match="does not match the manifest's tensors"):
        load_skill(art)


def test_safetensors_header_length_is_bounded(art: Path, never_built: None) -> None:
    raw = struct.pack("<Q", 1 << 40) + b"{}"
    (art / "model.safetensors").write_bytes(raw)
    _rewrite(art, lambda m: m["files"].__setitem__("model.safetensors", hashlib.sha256(raw).hexdigest()))
    with pytest.raises(ArtifactError, match="header claims"):
        load_skill(art)


# ---------------------------------------------------------------------- zips
BOMB = "report/zeros.bin"


def test_unlisted_zip_bomb_is_never_decompressed(art: Path, tmp_path: Path, opened: list[str]) -> None:
    """8 MiB of zeros pack to 8 kB (≈1000×): refused from the zip directory, never inflated."""
    z = _zip(art, tmp_path / "bomb.lieskill", {BOMB: bytes(8 << 20)})
    assert z.stat().st_size < 200_000
    with pytest.raises(ArtifactError, match="zip bomb"):
        load_skill(z)
    assert BOMB not in opened
    with pytest.raises(ArtifactError, match="zip bomb"):
        read_artifact(z)  # what `lieskill info` reads
    assert BOMB not in opened


def test_listed_zip_bomb_is_refused_before_decompressing(
    art: Path, tmp_path: Path, opened: list[str]
) -> None:
    data = bytes(8 << 20)
    (art / "report").mkdir(exist_ok=True)
    (art / BOMB).write_bytes(data)
    _rewrite(art, lambda m: m["files"].__setitem__(BOMB, hashlib.sha256(data).hexdigest()))
    z = _zip(art, tmp_path / "listed.lieskill")
    with pytest.raises(ArtifactError, match="zip bomb"):
        load_skill(z)
    assert opened == []


def test_oversized_entry_is_refused_before_decompressing(
    art: Path, tmp_path: Path, opened: list[str]
) -> None:
    """An entry (here 2 MiB of random bytes, so no compression ratio gives it away) above the file limit."""
    noise = np.random.default_rng(0).bytes(2 << 20)
    z = _zip(art, tmp_path / "big.lieskill", {"report/noise.bin": noise})
    with _limits(file_bytes=1 << 20), pytest.raises(ArtifactError, match=r"unpacked .*before reading it"):
        load_skill(z)
    assert opened == []
    with _limits(artifact_bytes=1 << 20), pytest.raises(ArtifactError, match="unpacks to"):
        load_skill(z)
    assert opened == []


def test_unlisted_small_entry_is_refused_before_decompressing(
    art: Path, tmp_path: Path, opened: list[str]
) -> None:
    z = _zip(art, tmp_path / "extra.lieskill", {"payload.py": b"import os\n"})
    with pytest.raises(ArtifactError, match=r"payload\.py is not part of the artifact"):
        load_skill(z)
    assert opened == ["manifest.json"]


def test_entry_holding_more_than_it_declares_is_cut_off(art: Path, tmp_path: Path) -> None:
    """A crafted directory entry declaring 100 bytes for 1 MiB: at most 101 bytes are inflated."""
    data = b"\x01" * (1 << 20)
    (art / "report").mkdir(exist_ok=True)
    (art / "report" / "liar.bin").write_bytes(data)
    _rewrite(art, lambda m: m["files"].__setitem__("report/liar.bin", hashlib.sha256(data).hexdigest()))
    z = _zip(art, tmp_path / "liar.lieskill")
    raw = bytearray(z.read_bytes())
    name = b"report/liar.bin"
    for sig, size_at, name_at in ((b"PK\x03\x04", 22, 30), (b"PK\x01\x02", 24, 46)):
        i = 0
        while (i := raw.find(sig, i)) >= 0:
            if raw[i + name_at : i + name_at + len(name)] == name:
                struct.pack_into("<I", raw, i + size_at, 100)
            i += 4
    z.write_bytes(bytes(raw))
    with pytest.raises(ArtifactError, match=r"does not hold the 100 bytes|unreadable"):
        load_skill(z)


# ---------------------------------------------------------------------- folders
def test_fifo_in_a_folder_artifact_is_refused_without_opening_it(art: Path) -> None:
    os.mkfifo(art / "report.fifo")
    with _deadline(20), pytest.raises(ArtifactError, match=r"report\.fifo is a named pipe \(FIFO\)"):
        load_skill(art)


def test_device_in_a_folder_artifact_is_refused(art: Path) -> None:
    try:
        os.mknod(art / "null", 0o600 | 0o020000, os.makedev(1, 3))
    except (PermissionError, OSError):
        pytest.skip("cannot create a device node here")
    with _deadline(20), pytest.raises(ArtifactError, match="is a device"):
        load_skill(art)


def test_sparse_huge_file_is_refused_without_reading_it(art: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A 3 GB sparse file (no disk used) is refused from its size, never opened."""
    with (art / "config.json").open("r+b") as fh:
        fh.truncate(3 << 30)
    real = os.open

    def spy(path: Any, *a: Any, **kw: Any) -> int:
        assert not str(path).endswith("config.json"), "the huge file was opened"
        return real(path, *a, **kw)

    monkeypatch.setattr(os, "open", spy)
    with pytest.raises(ArtifactError, match=r"config\.json is 3221225472 bytes"):
        load_skill(art)


def test_too_many_files_are_refused(art: Path) -> None:
    for i in range(30):
        (art / f"f{i}").write_bytes(b"")
    with _limits(entries=20), pytest.raises(ArtifactError, match="more than 20 files"):
        load_skill(art)


# ---------------------------------------------------------------------- malformed manifests (issue 11.9)
def test_manifest_without_network_is_one_artifact_error(art: Path) -> None:
    _rewrite(art, lambda m: m.pop("network"))
    with pytest.raises(ArtifactError, match="has no 'network'"):
        read_artifact(art)


@pytest.mark.parametrize("depth", [100, 100_000])
def test_deeply_nested_manifest_is_one_artifact_error(art: Path, depth: int) -> None:
    m = json.loads((art / "manifest.json").read_text())
    if depth < 500:  # re-hashed: only the depth is wrong
        m["deep"] = json.loads("[" * depth + "]" * depth)
        m["manifest_sha256"] = manifest_digest(m)
    body = json.dumps(m)[:-1] + (', "deep": ' + "[" * depth + "]" * depth if depth >= 500 else "") + "}"
    (art / "manifest.json").write_text(body)
    with pytest.raises(ArtifactError, match="nested"):
        load_skill(art)


def test_nan_weights_are_one_artifact_error(art: Path) -> None:
    weights = load_st((art / "model.safetensors").read_bytes())
    name = next(k for k in sorted(weights) if k.endswith("weight"))
    weights[name][0, 0] = float("nan")
    raw = save_st(weights)
    (art / "model.safetensors").write_bytes(raw)
    _rewrite(art, lambda m: m["files"].__setitem__("model.safetensors", hashlib.sha256(raw).hexdigest()))
    with pytest.raises(ArtifactError, match="non-finite weights"):
        load_skill(art)


_WEIRD: list[object] = [None, "x", -1, 1e308, True, [], {}, [1, "a"], {"a": None}]


def _leaves(d: Any, prefix: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    if isinstance(d, dict):
        for k, v in d.items():
            yield (*prefix, k)
            yield from _leaves(v, (*prefix, k))
    elif isinstance(d, list) and d and len(d) <= 8:
        yield (*prefix, 0)
        yield from _leaves(d[0], (*prefix, 0))


def _set(d: Any, path: tuple[Any, ...], value: object) -> None:
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


def test_no_manifest_edit_escapes_as_another_exception(skill_artifact: Path, tmp_path: Path) -> None:
    """Every field of the manifest, replaced by values of other types: load_skill either loads or
    raises ArtifactError (never KeyError, TypeError, ValueError, RecursionError, …)."""
    m0 = json.loads((skill_artifact / "manifest.json").read_text())
    paths = [p for p in _leaves(m0) if p[0] not in ("manifest_sha256", "files")]
    paths = [p for p in paths if not (p[0] == "training" and len(p) > 2)]  # free-form, not read
    rng = np.random.default_rng(0)
    work = _copy(skill_artifact, tmp_path / "fuzz")
    outcomes: dict[str, int] = {"loaded": 0, "refused": 0}
    for path in paths:
        for value in rng.choice(np.array(_WEIRD, dtype=object), size=2, replace=False):
            m = json.loads(json.dumps(m0))
            _set(m, path, value)
            m["manifest_sha256"] = manifest_digest(m)
            (work / "manifest.json").write_text(json.dumps(m))
            try:
                load_skill(work)
                outcomes["loaded"] += 1
            except ArtifactError:
                outcomes["refused"] += 1
            except Exception as exc:  # pragma: no cover - the failure being tested for
                pytest.fail(f"{'.'.join(map(str, path))} = {value!r}: {type(exc).__name__}: {exc}")
    assert outcomes["refused"] > 20 and outcomes["loaded"] > 0, outcomes
