"""The shared atomic writer: whole outputs or none, after a SIGKILL at any step; stale temps."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import lieskill.atomic as A

SRC = str(Path(A.__file__).resolve().parents[1])

# A writer that SIGKILLs itself at its k-th file-system step (rename, replace, exchange,
# removal of the old output), or never with k = 0; it prints how many steps it took.
_DRIVER = textwrap.dedent(
    """
    import os, signal, sys
    from pathlib import Path
    import lieskill.atomic as A

    target, kill_at, mode = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    steps = 0

    def step():
        global steps
        steps += 1
        if steps == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)

    for name in ("rename", "replace"):
        orig = getattr(os, name)
        setattr(os, name, lambda *a, _o=orig, **k: (step(), _o(*a, **k))[1])
    ex = A._EXCHANGE
    if mode == "fallback" or ex is None:
        A._EXCHANGE = None
    else:
        A._EXCHANGE = lambda a, b: (step(), ex(a, b))[1]
    rm = A.remove_path
    A.remove_path = lambda p: (step(), rm(p))[1]

    if target.suffix == ".json":
        with A.atomic_file(target) as tmp:
            tmp.write_text("new")
            step()  # a kill while the new file is being written
    else:
        with A.atomic_directory(target) as tmp:
            (tmp / "version").write_text("new")
            (tmp / "big.bin").write_bytes(b"n" * 100_000)
            step()  # a kill while the new output is being written
    print(steps)
    """
)


def _drive(target: Path, kill_at: int, mode: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": SRC}
    return subprocess.run(
        [sys.executable, "-c", _DRIVER, str(target), str(kill_at), mode],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )


def _old_output(target: Path) -> None:
    if target.suffix == ".json":
        target.write_text("old")
        return
    target.mkdir()
    (target / "version").write_text("old")
    (target / "only-in-old").write_text("x")


def _state(target: Path) -> str:
    if target.suffix == ".json":
        return target.read_text() if target.is_file() else "missing"
    if not target.is_dir():
        return "missing"
    version = (target / "version").read_text()
    names = sorted(p.name for p in target.iterdir())
    assert names == (["only-in-old", "version"] if version == "old" else ["big.bin", "version"]), names
    return version


def _temps(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if A.parse_temp_name(p.name) is not None)


@pytest.mark.parametrize(
    ("mode", "name"), [("exchange", "store"), ("fallback", "store"), ("exchange", "lock.json")]
)
def test_sigkill_at_every_step_leaves_the_old_or_the_new_output(tmp_path: Path, mode: str, name: str) -> None:
    """Item 5: the swap never leaves the output missing or mixed, and cleanup removes the rest.

    With the exchange (Linux renameat2) there is no moment without an output; in the
    fallback (two renames) a kill between them is rolled back by the next cleanup.
    """
    if mode == "exchange" and name == "store" and A._EXCHANGE is None:
        pytest.skip("no atomic exchange on this platform")
    probe = tmp_path / "probe"
    probe.mkdir()
    _old_output(probe / name)
    done = _drive(probe / name, 0, mode)
    assert done.returncode == 0, done.stderr
    n_steps = int(done.stdout)
    assert _state(probe / name) == "new"
    assert _temps(probe) == []
    assert n_steps >= 2
    for k in range(1, n_steps + 1):
        parent = tmp_path / f"kill-{k}"
        parent.mkdir()
        target = parent / name
        _old_output(target)
        killed = _drive(target, k, mode)
        assert killed.returncode == -signal.SIGKILL, (k, killed.stdout, killed.stderr)
        if mode == "exchange":
            assert _state(target) in ("old", "new"), k
        # the dead writer's temporaries go (and a lost output comes back) on the next run
        A.clean_stale_temps(parent)
        assert _state(target) in ("old", "new"), k
        assert _temps(parent) == [], k
        assert sorted(p.name for p in parent.iterdir()) == [name]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_clean_stale_temps_only_touches_dead_or_old_writers(tmp_path: Path) -> None:
    dead = _dead_pid()
    (tmp_path / "store").mkdir()
    stale_tmp = tmp_path / f".store.tmp-{dead}-0a1b2c3d"
    stale_tmp.mkdir()
    (stale_tmp / "x").write_bytes(b"1" * 1000)
    live = tmp_path / f".store.tmp-{os.getpid()}-0a1b2c3d"
    live.mkdir()
    legacy_pid = tmp_path / f".model.tmp-{dead}"
    legacy_pid.mkdir()
    legacy_random = tmp_path / ".swipe.lieskill.tmp-1a2b3c4d"
    legacy_random.write_bytes(b"zip")
    stale_old = tmp_path / f".store.old-{dead}-99aa"  # its output exists: just garbage
    stale_old.mkdir()
    user_file = tmp_path / ".hidden-notes"
    user_file.write_text("keep")
    report = A.clean_stale_temps(tmp_path)
    assert sorted(p.name for p in report.removed) == sorted([stale_tmp.name, legacy_pid.name, stale_old.name])
    assert report.restored == []
    assert report.bytes_freed >= 1000
    assert live.is_dir() and legacy_random.is_file() and user_file.is_file()
    # by age: a live (possibly reused) PID or a random tag older than max_age is stale too
    later = A.clean_stale_temps(tmp_path, max_age=60.0, now=legacy_random.stat().st_mtime + 61.0)
    assert sorted(p.name for p in later.removed) == sorted([live.name, legacy_random.name])
    assert user_file.is_file() and (tmp_path / "store").is_dir()


def test_a_lost_output_is_restored_from_its_old_copy(tmp_path: Path) -> None:
    """The issue's kill state of the two-rename swap: store/ missing, the old one in .store.old-*."""
    dead = _dead_pid()
    old = tmp_path / f".store.old-{dead}-0a1b2c3d"
    old.mkdir()
    (old / "info.json").write_text("{}")
    half_new = tmp_path / f".store.tmp-{dead}-0a1b2c3d"
    half_new.mkdir()
    report = A.clean_stale_temps(tmp_path)
    assert report.restored == [tmp_path / "store"]
    assert (tmp_path / "store" / "info.json").read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["store"]


def test_failed_block_leaves_the_old_output_and_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "out"
    with A.atomic_directory(target) as tmp:
        (tmp / "a").write_text("1")
    with pytest.raises(RuntimeError), A.atomic_directory(target) as tmp:
        (tmp / "a").write_text("2")
        raise RuntimeError("boom")
    assert (target / "a").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    with pytest.raises(KeyboardInterrupt), A.atomic_file(tmp_path / "f.txt") as ftmp:
        ftmp.write_text("partial")
        raise KeyboardInterrupt
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_enospc_names_the_target_and_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Item 9: a full disk mid-write: the OSError names the output, no partial temp stays."""
    A.write_text(tmp_path / "state.json", "old")
    real_open = Path.open

    class Full:
        def __init__(self, fh: object) -> None:
            self.fh = fh

        def __enter__(self) -> Full:
            return self

        def __exit__(self, *exc: object) -> None:
            self.fh.close()  # type: ignore[attr-defined]

        def write(self, data: bytes) -> int:
            self.fh.write(data[: len(data) // 2])  # type: ignore[attr-defined]
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Path, "open", lambda self, *a, **k: Full(real_open(self, *a, **k)))
    with pytest.raises(OSError) as info:
        A.write_text(tmp_path / "state.json", "new" * 1000)
    assert info.value.errno == errno.ENOSPC
    assert info.value.filename == str(tmp_path / "state.json")
    monkeypatch.undo()
    assert (tmp_path / "state.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.json"]


def test_exchange_swaps_directories_in_one_step(tmp_path: Path) -> None:
    if A._EXCHANGE is None:
        pytest.skip("no atomic exchange on this platform")
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    (a / "x").write_text("a")
    b.write_text("b")
    assert A.exchange(a, b)
    assert (b / "x").read_text() == "a" and a.read_text() == "b"
    with pytest.raises(FileNotFoundError):
        A.exchange(tmp_path / "missing", a)


def test_a_symlinked_output_is_replaced_not_followed(tmp_path: Path) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "keep").write_text("user data")
    ws = tmp_path / "ws"
    ws.mkdir()
    (ws / "store").symlink_to(elsewhere)
    with A.atomic_directory(ws / "store") as tmp:
        (tmp / "new").write_text("1")
    assert not (ws / "store").is_symlink() and (ws / "store" / "new").is_file()
    assert (elsewhere / "keep").read_text() == "user data"


def test_target_of_maps_a_temp_path_to_its_output(tmp_path: Path) -> None:
    inner = tmp_path / ".store.tmp-12-ab01" / "data" / "x.parquet"
    assert A.target_of(inner) == tmp_path / "store"
    assert A.target_of(tmp_path / "store" / "x") == tmp_path / "store" / "x"
    assert A.parse_temp_name(".checkpoint.tmp-4242") == A.TempName("checkpoint", "tmp", 4242)
    assert A.parse_temp_name(".swipe.lieskill.old-12-ff") == A.TempName("swipe.lieskill", "old", 12)
    assert A.parse_temp_name("store") is None


def test_the_module_is_a_leaf() -> None:
    """Every layer may use it: it imports nothing of lieskill."""
    import ast

    tree = ast.parse(Path(A.__file__).read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [m for m in names if m.split(".")[0] == "lieskill"], names
