"""Issue 11.2: only a kernel library this user built, in a private cache, with its recorded sha256 loads.

Each test points ``LIESKILL_CACHE`` at its own folder and plants what an attacker
could (a library with the predictable name whose constructor writes a marker file,
a forged sha256 file, a shared or foreign cache folder); the marker must never
appear, and the kernel must either be rebuilt or fall back to the torch path.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from lieskill.skill import native as native_mod
from lieskill.skill.native import NativeKernelWarning

pytestmark = pytest.mark.skipif(native_mod._compiler() is None, reason="no C compiler")

EVIL_C = r"""
#include <stdio.h>
#include <stdlib.h>
__attribute__((constructor)) static void owned(void) {
    const char *p = getenv("LIESKILL_TEST_MARKER");
    if (p) { FILE *f = fopen(p, "w"); if (f) { fputs("owned", f); fclose(f); } }
}
int lieskill_abi(void) { return 2; }
int lieskill_real_size(void) { return 8; }
"""


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    root = tmp_path / "cache"
    monkeypatch.setenv("LIESKILL_CACHE", str(root))
    monkeypatch.setenv("LIESKILL_TEST_MARKER", str(tmp_path / "owned"))
    native_mod._load.cache_clear()
    yield root / "native"
    native_mod._load.cache_clear()  # later tests load the user's own cache again


@pytest.fixture(scope="module")
def evil_so(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("evil")
    (d / "evil.c").write_text(EVIL_C)
    cc = native_mod._compiler()
    assert cc is not None
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(d / "evil.so"), str(d / "evil.c")], check=True)
    return d / "evil.so"


def _plant(lib: Path, evil: Path, forge_sidecar: bool) -> None:
    shutil.copyfile(evil, lib)
    os.chmod(lib, 0o700)
    if forge_sidecar:
        digest = hashlib.sha256(lib.read_bytes()).hexdigest()
        native_mod._sidecar(lib).write_text(digest + "\n")
        os.chmod(native_mod._sidecar(lib), 0o600)


def _works(k: native_mod.NativeKernel | None) -> None:
    assert k is not None and k.lib.lieskill_abi() == native_mod.ABI


def test_built_library_is_private_and_recorded(cache: Path) -> None:
    k = native_mod._load(torch.float64, False)
    _works(k)
    assert k is not None and k.path.parent == cache
    assert os.lstat(cache).st_mode & 0o777 == 0o700
    assert os.lstat(k.path).st_mode & 0o077 == 0
    side = native_mod._sidecar(k.path)
    assert side.read_text().strip() == hashlib.sha256(k.path.read_bytes()).hexdigest()
    assert not [p.name for p in cache.iterdir() if p.name.startswith(".")], "temporary files left"


def test_planted_library_without_a_recorded_sha256_is_refused_and_rebuilt(
    cache: Path, evil_so: Path, tmp_path: Path
) -> None:
    lib = native_mod._build("double")
    assert lib is not None
    native_mod._sidecar(lib).unlink()
    _plant(lib, evil_so, forge_sidecar=False)
    with pytest.warns(NativeKernelWarning, match="refusing to load.*no sha256 was recorded.*rebuilding"):
        k = native_mod._load(torch.float64, False)
    _works(k)
    assert not (tmp_path / "owned").exists(), "the planted library ran"
    assert lib.read_bytes() != evil_so.read_bytes(), "the planted library was not replaced"


def test_modified_library_is_refused_and_rebuilt(cache: Path, evil_so: Path, tmp_path: Path) -> None:
    lib = native_mod._build("double")
    assert lib is not None
    _plant(lib, evil_so, forge_sidecar=False)  # the recorded sha256 is the real build's
    with pytest.warns(NativeKernelWarning, match="is not the one recorded"):
        _works(native_mod._load(torch.float64, False))
    assert not (tmp_path / "owned").exists()


@pytest.mark.skipif(os.geteuid() != 0, reason="chown to another user needs root")
def test_library_of_another_user_is_refused_even_with_a_matching_sha256(
    cache: Path, evil_so: Path, tmp_path: Path
) -> None:
    lib = native_mod._build("double")
    assert lib is not None
    _plant(lib, evil_so, forge_sidecar=True)
    os.chown(lib, 65534, 65534)
    with pytest.warns(NativeKernelWarning, match="belongs to uid 65534"):
        _works(native_mod._load(torch.float64, False))
    assert not (tmp_path / "owned").exists()


def test_writable_library_or_sidecar_is_refused(cache: Path, evil_so: Path, tmp_path: Path) -> None:
    lib = native_mod._build("double")
    assert lib is not None
    _plant(lib, evil_so, forge_sidecar=True)
    os.chmod(lib, 0o666)
    with pytest.warns(NativeKernelWarning, match="writable by others"):
        _works(native_mod._load(torch.float64, False))
    assert not (tmp_path / "owned").exists()
    native_mod._load.cache_clear()
    _plant(lib, evil_so, forge_sidecar=True)
    os.chmod(native_mod._sidecar(lib), 0o620)
    with pytest.warns(NativeKernelWarning, match="sha256 file is writable by its group"):
        _works(native_mod._load(torch.float64, False))
    assert not (tmp_path / "owned").exists()


def test_symlinked_library_is_refused(cache: Path, evil_so: Path, tmp_path: Path) -> None:
    lib = native_mod._build("double")
    assert lib is not None
    lib.unlink()
    lib.symlink_to(evil_so)
    native_mod._sidecar(lib).write_text(hashlib.sha256(evil_so.read_bytes()).hexdigest())
    with pytest.warns(NativeKernelWarning, match="refusing"):
        _works(native_mod._load(torch.float64, False))
    assert not (tmp_path / "owned").exists() and not lib.is_symlink()


def _shared_cache(cache: Path, evil_so: Path) -> None:
    """A cache folder an attacker prepared: the library and a matching sha256 already there."""
    cache.mkdir(parents=True)
    lib = cache / "placeholder.so"
    _plant(lib, evil_so, forge_sidecar=True)


def test_world_writable_cache_folder_is_refused(cache: Path, evil_so: Path, tmp_path: Path) -> None:
    _shared_cache(cache, evil_so)
    os.chmod(cache, 0o777)
    with pytest.warns(NativeKernelWarning, match="refusing this native kernel cache.*writable by others"):
        assert native_mod._load(torch.float64, False) is None
    assert not (tmp_path / "owned").exists()
    built = [p for p in cache.iterdir() if p.name.startswith("field_kernel_")]
    assert not built, "built into a shared folder"


def test_symlinked_cache_folder_is_refused(cache: Path, tmp_path: Path) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir(mode=0o700)
    cache.parent.mkdir(parents=True)
    cache.symlink_to(elsewhere)
    with pytest.warns(NativeKernelWarning, match="is a symbolic link"):
        assert native_mod._load(torch.float64, False) is None


@pytest.mark.skipif(os.geteuid() != 0, reason="chown to another user needs root")
def test_cache_folder_of_another_user_is_refused(cache: Path, evil_so: Path, tmp_path: Path) -> None:
    _shared_cache(cache, evil_so)
    os.chown(cache, 65534, 65534)
    with pytest.warns(NativeKernelWarning, match="belongs to uid 65534"):
        assert native_mod._load(torch.float64, False) is None
    assert not (tmp_path / "owned").exists()


def test_own_readable_cache_folder_is_narrowed_to_0700(cache: Path) -> None:
    cache.mkdir(parents=True, mode=0o755)
    os.chmod(cache, 0o755)  # what an older lieskill left
    _works(native_mod._load(torch.float64, False))
    assert os.lstat(cache).st_mode & 0o777 == 0o700


def test_refused_cache_still_gives_the_same_field(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The torch fallback stays: a skill evaluates (to the same numbers) without the kernel."""
    from lieskill.skill import FieldSpec, StableVectorField
    from lieskill.skill.fast import CompiledField

    cache.mkdir(parents=True)
    os.chmod(cache, 0o777)
    torch.manual_seed(0)
    spec = FieldSpec(
        layout=[["pos", 3], ["rot", 3]],
        scale=[0.3] * 3 + [1.0] * 3,
        constraint={"kind": "lieflows", "delta": 3, "box": None},
        hidden=[16, 16],
        activation="relu",
        steps=5,
        kappa=0.95,
        lipschitz_share=0.8,
        primitive="tanh",
        prim_hidden=[8],
        prim_activation="relu",
        omega_hidden=[8],
        eps=0.05,
        plane=None,
        rate=1.0,
        speed_bound=3.0,
        start_ramp=0.0,
        rotation=True,
    )
    model = StableVectorField(spec).double().eval()
    with pytest.warns(NativeKernelWarning):
        cf = CompiledField(model, dtype=torch.float64)
    assert cf.backend == "torch"
    y = 0.3 * torch.ones(1, model.dim, dtype=torch.float64)
    with torch.no_grad():
        np.testing.assert_allclose(cf.velocity1(y[0].numpy()), model(y)[0].numpy(), rtol=1e-9)
