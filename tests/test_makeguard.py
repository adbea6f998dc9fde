"""The make guard: the lock that serialises make runs and the journal of killed recipes."""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import time
from pathlib import Path

from pipeline.makeguard import replay

REPO = Path(__file__).resolve().parents[1]


def _guard(*args: str, **kw: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["python3", "-m", "pipeline.makeguard", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
        **kw,  # type: ignore[arg-type]
    )


def test_a_recipe_that_ends_by_itself_leaves_no_journal_entry(tmp_path: Path) -> None:
    j, target = tmp_path / "journal", tmp_path / "out.txt"
    ok = _guard("run", str(j), str(target), "--", "sh", "-c", f"echo x > '{target}'")
    assert ok.returncode == 0 and list(j.iterdir()) == []
    failed = _guard("run", str(j), str(target), "--", "sh", "-c", "exit 4")
    assert failed.returncode == 4 and list(j.iterdir()) == []  # make handles a failure


def test_a_killed_recipe_makes_the_next_run_rebuild_its_target(tmp_path: Path) -> None:
    j, target = tmp_path / "journal", tmp_path / "fig.png"
    target.write_text("written before the kill; the svg beside it never was")
    r = _guard("run", str(j), str(target), "--", "sh", "-c", "kill -9 $$")
    assert r.returncode != 0 and len(list(j.iterdir())) == 1
    assert replay(j) == [str(target)]
    assert not target.exists() and list(j.iterdir()) == []


def test_a_guard_killed_while_writing_its_entry_leaves_nothing_behind(tmp_path: Path) -> None:
    """The entry is written to a temporary and renamed: a kill in between leaves the temporary
    (its recipe never started), which the next run's replay removes, rebuilding nothing."""
    j, target = tmp_path / "journal", tmp_path / "fig.png"
    j.mkdir()
    target.write_text("an up-to-date output")
    (j / "0123456789abcdef.4242.tmp").write_text(str(target)[:5])  # cut short by the kill
    assert replay(j) == []
    assert target.exists() and list(j.iterdir()) == []


def test_the_lock_waits_with_a_message_and_cleans_up_first(tmp_path: Path) -> None:
    lock = tmp_path / "processed" / ".make" / "lock"
    lock.parent.mkdir(parents=True)
    (lock.parent / "journal").mkdir()
    stale = tmp_path / "processed" / "t.json"
    stale.write_text("half a recipe's outputs")
    (lock.parent / "journal" / "x.target").write_text(str(stale))
    fd = os.open(lock, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX)
    os.write(fd, b"12345\n")
    marker = tmp_path / "ran"
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pipeline.makeguard",
            "lock",
            str(lock),
            "--sweep",
            str(tmp_path / "processed"),
            "--",
            "sh",
            "-c",
            f"touch '{marker}'",
        ],
        cwd=REPO,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(1.0)
    assert p.poll() is None and not marker.exists()  # waiting for the holder
    os.close(fd)  # the holder ends
    _, err = p.communicate(timeout=30)
    assert p.returncode == 0 and marker.exists()
    assert "another make (pid 12345)" in err and "waiting for it to finish" in err
    assert not stale.exists() and "rebuilding it" in err


def test_the_lock_gives_its_command_the_code_hash_once_and_keeps_a_given_one(
    tmp_path: Path,
) -> None:
    from pipeline.codehash import source_hash

    lock = tmp_path / "processed" / ".make" / "lock"
    env = {k: v for k, v in os.environ.items() if k != "CODE_HASH"}
    cmd = ("lock", str(lock), "--code-hash", "--", "sh", "-c", 'echo "h=$CODE_HASH"')
    assert _guard(*cmd, env=env).stdout.strip() == f"h={source_hash()}"
    given = _guard(*cmd, env={**env, "CODE_HASH": "0123456789abcdef"})
    assert given.stdout.strip() == "h=0123456789abcdef"
    without = _guard(*cmd[:2], *cmd[3:], env=env)  # no --code-hash: nothing is set
    assert without.returncode == 0 and without.stdout.strip() == "h="


def test_the_run_path_imports_neither_json_pathlib_re_nor_hashlib() -> None:
    """Every recipe starts the guard: what it imports is paid 40-odd times per make run."""
    probe = (
        "import sys, pipeline.makeguard as g; "
        "g._entry('/tmp', 'x'); "
        "print(' '.join(m for m in ('json', 'pathlib', 're', 'hashlib', 'subprocess')"
        " if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-S", "-c", probe], cwd=REPO, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == ""


def test_recipe_label_names_the_stage_and_what_it_works_on_without_folders() -> None:
    from pipeline.makeguard import recipe_label

    ll = "/abs/checkout/.venv/bin/llpipe"
    cases = {
        (ll, "ingest", "raw/trial_pid_low_1.mcap", "--campaign", "raw/campaign.toml"): (
            "ingest",
            "trial_pid_low_1",
        ),
        (ll, "calibrate", "p/ingest/calibration_1", "--name", "cal-1", "--output", "x.json"): (
            "calibrate",
            "cal-1",
        ),
        (ll, "robustness", "p/dynamic/t.parquet", "--trial", "llff-low-1", "--ring=ring2"): (
            "robustness",
            "llff-low-1 ring2",
        ),
        (ll, "trials", "--campaign", "c.toml", "--processed", "p"): ("trials", "index"),
    }
    for command, want in cases.items():
        got = recipe_label(list(command), "/abs/reports/index.html")
        assert got == want, (command, got)
        assert "/" not in " ".join(got)
