"""In a development checkout a stage's key holds its own code: a changed file reruns that stage, named."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from test_runner import ALL, _run

import lieskill
from lieskill.pipeline import codekey
from lieskill.pipeline.cache import stage_key

PACKAGE = Path(lieskill.__file__).resolve().parent


def test_this_checkout_is_a_development_checkout_and_a_wheel_is_not(tmp_path: Path) -> None:
    assert codekey.development_checkout(PACKAGE)
    site = tmp_path / "site-packages" / "lieskill"
    shutil.copytree(PACKAGE / "pipeline", site / "pipeline")
    assert not codekey.development_checkout(site)
    assert codekey.stage_code("prepare", site) is None  # a release: the version alone


def test_each_stage_records_the_code_it_runs_and_nothing_else() -> None:
    train = codekey.stage_code("train:approach")
    assert train is not None
    assert {"stages/train/loop.py", "skill/flow.py", "lie/se3.py"} <= set(train)
    assert not any(k.startswith(("cli/", "pipeline/", "reports/")) for k in train)
    prepare = codekey.stage_code("prepare")
    assert prepare is not None and "stages/prepare.py" in prepare and "stages/train/loop.py" not in prepare
    assert codekey.stage_code("report:task:open") == codekey.stage_code("report:approach")
    assert codekey.stage_code("nonsense") is None


def test_the_key_changes_with_the_code_and_a_release_key_is_unchanged() -> None:
    cfg, inputs = {"prepare.window": 25}, {"store": "abc"}
    release = stage_key("prepare", "1.0", cfg, inputs)
    assert stage_key("prepare", "1.0", cfg, inputs, None) == release
    a = stage_key("prepare", "1.0", cfg, inputs, {"stages/prepare.py": "1"})
    b = stage_key("prepare", "1.0", cfg, inputs, {"stages/prepare.py": "2"})
    assert len({release, a, b}) == 3


def _lock(root: Path) -> dict[str, object]:
    return json.loads((root / "lieskill.lock").read_text())  # type: ignore[no-any-return]


def test_changed_stage_code_reruns_that_stage_and_names_the_file(
    door_ws: Path, fake_train: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    first = _run(door_ws)
    assert set(first) == ALL
    lock = _lock(door_ws)
    recorded = lock["stages"]["prepare"]["code"]  # type: ignore[index]
    assert recorded == codekey.stage_code("prepare")
    real = codekey.stage_code

    def edited(name: str, package: Path = PACKAGE) -> dict[str, str] | None:
        code = real(name, package)
        if code is not None and name == "prepare":
            code = code | {"stages/prepare.py": "0" * 64}  # as if prepare.py had been edited
        return code

    monkeypatch.setattr("lieskill.pipeline.runner.stage_code", edited)
    out = _run(door_ws)
    assert out["prepare"].ran and out["prepare"].reasons == ("code changed: stages/prepare.py",)
    assert not out["ingest"].ran
    # the same prepared data: nothing downstream reruns
    assert not out["segment"].ran and not any(o.ran for n, o in out.items() if n.startswith("train:"))
    again = _run(door_ws)
    assert not any(o.ran for o in again.values())


def test_a_lock_without_code_from_an_older_lieskill_reruns_once_and_says_so(
    door_ws: Path, fake_train: list[str]
) -> None:
    _run(door_ws)
    path = door_ws / "lieskill.lock"
    lock = json.loads(path.read_text())
    del lock["stages"]["segment"]["code"]
    path.write_text(json.dumps(lock))
    out = _run(door_ws)
    assert out["segment"].reasons == ("its code was not recorded by the last run (an older lieskill)",)
    assert not _run(door_ws)["segment"].ran
