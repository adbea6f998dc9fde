"""Atomic writes leave nothing half-written and give outputs the usual permissions."""

import errno
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.errors import OutputError
from pipeline.io import atomic
from pipeline.io.atomic import TMP_TAG, atomic_dir, atomic_path, is_stale, write_json, write_text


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


# ---- issue 17: writers killed outright, full disks, folders that cannot be written -----------

_KILLED_WRITER = """
import os, signal, sys
from pathlib import Path
from pipeline.io.atomic import atomic_dir, atomic_path
target = Path(sys.argv[1])
ctx = atomic_dir(target) if sys.argv[2] == "dir" else atomic_path(target)
with ctx as tmp:
    if sys.argv[2] == "dir":
        (tmp / "half").write_text("half")
    else:
        tmp.write_text("half")
    os.kill(os.getpid(), signal.SIGKILL)
"""


def _killed_writer(target: Path, kind: str) -> None:
    r = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(target), kind], check=False)
    assert r.returncode == -signal.SIGKILL


@pytest.mark.parametrize("kind", ["file", "dir"])
def test_temporaries_of_a_killed_writer_are_removed_by_the_next_write(
    tmp_path: Path, kind: str
) -> None:
    target = tmp_path / ("out.parquet" if kind == "file" else "ingest")
    _killed_writer(target, kind)
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and TMP_TAG in left[0] and left[0].startswith(".")  # hidden
    assert not target.exists()  # never mistaken for the output
    if kind == "file":
        write_text(target, "whole")
    else:
        with atomic_dir(target) as tmp:
            (tmp / "a").write_text("whole")
    assert [p.name for p in tmp_path.iterdir()] == [target.name]


def test_a_live_writers_temporary_is_kept(tmp_path: Path) -> None:
    mine = tmp_path / f".out.json{TMP_TAG}{os.getpid()}.abc.json"
    mine.write_text("in progress")
    write_text(tmp_path / "out.json", "x")
    assert mine.exists()
    assert not is_stale(mine.name) and not is_stale("out.json")


def test_sweep_as_a_script_without_the_package(tmp_path: Path) -> None:
    """make runs the sweep with the system python3 before the venv exists."""
    sub = tmp_path / "processed" / "dynamic"
    sub.mkdir(parents=True)
    _killed_writer(sub / "t.parquet", "file")
    _killed_writer(tmp_path / "processed" / "ingest", "dir")
    (sub / "t.parquet").write_text("an output")
    script = Path(atomic.__file__)
    r = subprocess.run(
        ["python3", "-I", str(script), "--sweep", str(tmp_path / "processed"), str(tmp_path / "x")],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("removed the temporary") == 2
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == [
        "processed",
        "processed/dynamic",
        "processed/dynamic/t.parquet",
    ]


_FULL_DISK = """
import resource, signal, sys
from pathlib import Path
from pipeline.errors import OutputError
from pipeline.io.atomic import write_bytes
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, (100_000, 100_000))
try:
    write_bytes(Path(sys.argv[1]), b"x" * 1_000_000)
except OutputError as err:
    print(err)
    sys.exit(2)
"""


def test_a_full_disk_is_one_error_naming_the_file_and_keeps_the_old_output(
    tmp_path: Path,
) -> None:
    target = tmp_path / "big.bin"
    target.write_bytes(b"previous")
    r = subprocess.run(
        [sys.executable, "-c", _FULL_DISK, str(target)], capture_output=True, text=True, check=False
    )
    assert r.returncode == 2, r.stderr
    assert r.stdout.strip() == f"{target}: cannot write: File too large"
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["big.bin"]


def test_a_folder_that_cannot_be_written_is_one_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """EACCES / EROFS from the folder (as root, file modes do not bite: simulated here; the
    real read-only mount is tried in tests/test_reliability.py)."""

    def refuse(*args: object, **kwargs: object) -> None:
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path))

    monkeypatch.setattr(atomic.tempfile, "mkstemp", refuse)
    with pytest.raises(OutputError, match=r"out.json: cannot write: Permission denied"):
        write_text(tmp_path / "out.json", "x")
    assert list(tmp_path.iterdir()) == []


def test_an_input_that_cannot_be_read_is_not_an_output_error(tmp_path: Path) -> None:
    with pytest.raises(PermissionError), atomic_path(tmp_path / "out.json"):
        raise PermissionError(errno.EACCES, "Permission denied", "/elsewhere/input.mcap")


# --- confinement (issue 30): a writer handed an escaping path refuses, writing nothing ------


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.parametrize(
    "escape",
    ["../outside.json", "sub/../../outside.json", "../out2/x.json", "link/x.json", "raw/x.json"],
)
def test_a_confined_writer_refuses_a_path_that_escapes(tmp_path: Path, escape: str) -> None:
    out = tmp_path / "out"
    raw = out / "raw"
    raw.mkdir(parents=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (out / "link").symlink_to(elsewhere)  # a symbolic link inside out that points outside
    before = _tree(tmp_path)
    target = out / escape
    with atomic.confined([out], never=[raw]), pytest.raises(OutputError) as err:
        write_text(target, "x")
    msg = str(err.value)
    assert msg.startswith(f"{target}: refused: ") and "\n" not in msg
    with atomic.confined([out], never=[raw]), pytest.raises(OutputError), atomic_dir(target):
        pass
    assert _tree(tmp_path) == before  # nothing written, no folder made


def test_a_confined_writer_writes_inside_and_nesting_narrows(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with atomic.confined([out]):
        write_text(out / "a" / "b.txt", "1")
        write_text(out / "a" / ".." / "c.txt", "2")  # normalises inside: allowed
        with atomic.confined([out / "a"]), pytest.raises(OutputError, match="outside"):
            write_text(out / "d.txt", "3")
    assert (out / "a" / "b.txt").read_text() == "1" and (out / "c.txt").read_text() == "2"
    assert not (out / "d.txt").exists()
    write_text(tmp_path / "free.txt", "4")  # no confinement outside the block
    assert atomic._CONFINED == []


@settings(
    max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(parts=st.lists(st.sampled_from(["..", ".", "a", "b", "out", "raw"]), min_size=1, max_size=6))
def test_a_confined_target_is_refused_exactly_when_it_resolves_outside(
    tmp_path: Path, parts: list[str]
) -> None:
    """Against an independent construction: the folder the path names after normalising."""
    out = Path(os.path.realpath(tmp_path)) / "box" / "out"
    target = out.joinpath(*parts)
    norm = Path(os.path.normpath(target))
    escapes = (
        not (norm == out or out in norm.parents)
        or norm == out / "raw"
        or (out / "raw" in norm.parents)
    )
    try:
        atomic.check_confined(target)  # no confinement: never refused
        with atomic.confined([out], never=[out / "raw"]):
            atomic.check_confined(target)
    except OutputError:
        assert escapes, target
    else:
        assert not escapes, target
