"""Atomic writes leave nothing half-written and give outputs the usual permissions."""

import os
import stat
from pathlib import Path

import pytest

from pipeline.io.atomic import atomic_dir, atomic_path, write_json, write_text


def test_failed_write_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_failed_dir_keeps_the_old_one(tmp_path: Path) -> None:
    target = tmp_path / "d"
    with atomic_dir(target) as tmp:
        (tmp / "a").write_text("1")
    with pytest.raises(RuntimeError), atomic_dir(target) as tmp:
        (tmp / "a").write_text("2")
        raise RuntimeError("boom")
    assert (target / "a").read_text() == "1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]
    with atomic_dir(target) as tmp:
        (tmp / "b").write_text("3")
    assert sorted(p.name for p in target.iterdir()) == ["b"]


def test_modes_follow_the_umask(tmp_path: Path) -> None:
    umask = os.umask(0)
    os.umask(umask)
    path = write_text(tmp_path / "x.txt", "x")
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask
    with atomic_dir(tmp_path / "d"):
        pass
    assert stat.S_IMODE((tmp_path / "d").stat().st_mode) == 0o777 & ~umask


def test_json_is_deterministic_and_rejects_nan(tmp_path: Path) -> None:
    write_json(tmp_path / "a.json", {"b": 1, "a": [1.5]})
    assert (tmp_path / "a.json").read_text() == '{\n  "a": [\n    1.5\n  ],\n  "b": 1\n}\n'
    with pytest.raises(ValueError):
        write_json(tmp_path / "n.json", {"x": float("nan")})
    assert not (tmp_path / "n.json").exists()


@pytest.mark.parametrize("ctx", [atomic_path, atomic_dir])
def test_failure_removes_the_folders_it_created(tmp_path: Path, ctx) -> None:  # type: ignore
    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "other").write_text("x")
    for target in (tmp_path / "new" / "deeper" / "out", tmp_path / "kept" / "sub" / "out"):
        with pytest.raises(RuntimeError), ctx(target):
            raise RuntimeError("boom")
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == [
        "kept",
        "kept/other",
    ]
    with ctx(tmp_path / "new" / "out") as tmp:  # success keeps them, as before
        if tmp.is_dir():
            (tmp / "a").write_text("1")
        else:
            tmp.write_text("1")
    assert (tmp_path / "new" / "out").exists()
