"""The warm worker (pipeline/warm.py) and its client (``makeguard run`` with LLPIPE_WARM):
the same output and exit status as a cold start, a cold start when there is no worker, and a
child that dies with its client."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.makeguard import WARM_ENV
from pipeline.warm import SPARES

REPO = Path(__file__).resolve().parents[1]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"

pytestmark = pytest.mark.skipif(not LLPIPE.exists(), reason="needs the .venv")


@pytest.fixture
def worker() -> object:
    address = f"\\0llpipe-warm-test-{os.getpid()}-{time.monotonic_ns()}"
    # started by a helper that stays alive (the worker ends with its parent)
    parent = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import subprocess, sys; "
            f"p = subprocess.Popen([sys.executable, '-m', 'pipeline.warm', {address!r}], "
            "stdout=subprocess.PIPE); print(p.stdout.readline().decode().strip(), p.pid, "
            "flush=True); sys.stdin.read()",
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=REPO,
    )
    assert parent.stdout is not None
    status, pid = parent.stdout.readline().split()
    assert status == "listening"
    yield address, int(pid)
    assert parent.stdin is not None
    parent.stdin.close()
    parent.wait(timeout=10)
    deadline = time.monotonic() + 10
    while _alive(int(pid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(int(pid)), "the worker outlived its parent"


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _children(pid: int) -> list[int]:
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                fields = (p / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                out.append(int(p.name))
    return out


def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        kids = _children(todo.pop())
        out += kids
        todo += kids
    return out


def _guard_argv(tmp_path: Path, *args: str) -> list[str]:
    """``makeguard run`` of ``llpipe ARGS`` with a journal under ``tmp_path``."""
    journal, out = str(tmp_path / "journal"), str(tmp_path / "out")
    return ["python3", "-m", "pipeline.makeguard", "run", journal, out, "--", str(LLPIPE), *args]


def _guarded(tmp_path: Path, env: dict[str, str], *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        _guard_argv(tmp_path, *args),
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )


def test_a_warm_command_gives_the_cold_output_and_status(
    tmp_path: Path, worker: tuple[str, int]
) -> None:
    address, _ = worker
    cold_env = {k: v for k, v in os.environ.items() if k != WARM_ENV}
    warm_env = cold_env | {WARM_ENV: f"{address}\n{LLPIPE.resolve()}"}
    missing = tmp_path / "missing.parquet"
    cases = [
        ("--version",),
        ("forces", str(missing), "--campaign", str(tmp_path), "--output", str(tmp_path / "f")),
        ("forces", "--no-such-option"),
        # ingest goes to the first worker, the others to the second
        (
            "ingest",
            str(tmp_path / "no.mcap"),
            "--campaign",
            str(tmp_path),
            "--output",
            str(tmp_path / "i"),
        ),
    ]
    for args in cases:
        cold = _guarded(tmp_path, cold_env, *args)
        warm = _guarded(tmp_path, warm_env, *args)
        assert (warm.returncode, warm.stdout, warm.stderr) == (
            cold.returncode,
            cold.stdout,
            cold.stderr,
        ), args
    assert list((tmp_path / "journal").iterdir()) == []
    assert cold.returncode == 2  # a usage error, not a crash, also when warm


def test_without_a_worker_the_command_starts_cold(tmp_path: Path) -> None:
    env = dict(os.environ) | {WARM_ENV: f"\\0llpipe-warm-nobody-{os.getpid()}\n{LLPIPE}"}
    r = _guarded(tmp_path, env, "--version")
    assert r.returncode == 0 and "llpipe" in r.stdout


def test_the_worker_keeps_children_forked_ahead(worker: tuple[str, int]) -> None:
    _, pid = worker
    deadline = time.monotonic() + 30  # the ingest worker's spares at once, the second's after
    while len(_children(pid)) < 1 + SPARES and time.monotonic() < deadline:
        time.sleep(0.05)
    assert len(_children(pid)) == 1 + SPARES  # the second worker and the spares


def test_the_child_dies_with_its_client(tmp_path: Path, worker: tuple[str, int]) -> None:
    address, pid = worker
    fifo = tmp_path / "campaign.toml"
    os.mkfifo(fifo)  # reading the manifest blocks: the child stays busy until killed
    env = dict(os.environ) | {WARM_ENV: f"{address}\n{LLPIPE.resolve()}", "PYTHONPATH": str(REPO)}
    client = subprocess.Popen(
        _guard_argv(
            tmp_path,
            "ingest",
            str(tmp_path / "log.mcap"),
            "--campaign",
            str(fifo),
            "--output",
            str(tmp_path / "ingest"),
        ),
        cwd=tmp_path,  # the folder the worker's child moves to: how the test finds it
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )

    def served() -> list[int]:  # the worker's descendants working in tmp_path
        return [
            c
            for c in _descendants(pid)
            if os.path.realpath(f"/proc/{c}/cwd") == os.path.realpath(tmp_path)
        ]

    deadline = time.monotonic() + 30
    while not served() and time.monotonic() < deadline:
        time.sleep(0.05)
    children = served()
    assert children, "the worker started no child"
    client.send_signal(signal.SIGKILL)
    client.wait()
    deadline = time.monotonic() + 10
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(c) for c in children)
    assert len(list((tmp_path / "journal").iterdir())) == 1  # killed: the entry is kept
