"""Faults of the process (issue 17): ``make all`` killed with SIGKILL at chosen and at random
moments, then rerun, gives the outputs of an uninterrupted run, leaves no temporaries, and two
``make all`` on one PROCESSED at once run one after the other (a lock, with a message).

One short example campaign (``synth --duration-scale 0.1 --repeats 1``, shared with other
files: tests/conftest.py; both calibrations and one trial of each kind, 9 logs; ``make all``
on it costs about 40 s of CPU) is processed
twice: once by two concurrent ``make all`` (the reference), once by a run that is killed over
and over and resumed each time: once during each kind of write in pipeline order (an ingest,
a Parquet write of ``dynamic`` and of ``forces``, a figure, the report), then again from
empty outputs at random moments (``make forces``: those moments fall among its recipes).
One repeat of each trial suffices: the claims are about the
process (every kind of recipe and write is still there, each make still runs for many
seconds), not about numbers, and the default three repeats (17 logs, 56 s of CPU a run)
only made every run longer.
"""

from __future__ import annotations

import hashlib
import os
import random
import shutil
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"
TMP_TAG = ".llpipe-tmp."

pytestmark = [
    pytest.mark.slow,  # make all killed and rerun: `make test` runs it
    pytest.mark.skipif(
        not LLPIPE.exists() or shutil.which("make") is None, reason="needs make and the .venv"
    ),
]


def _make_cmd(root: Path, *goals: str) -> list[str]:
    return [
        "make",
        "-C",
        str(REPO),
        "-j2",
        *goals,
        f"RAW={root / 'raw'}",
        f"PROCESSED={root / 'processed'}",
        f"REPORTS={root / 'reports'}",
        "CONTROL_SIM_ARGS=--quick",
    ]


def _env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}


def _start(root: Path, *goals: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        _make_cmd(root, *goals),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        start_new_session=True,  # its own process group: SIGKILL reaches every recipe
    )


#: the folders of PROCESSED that ``make forces`` writes
FORCES_FOLDERS = ("ingest", "calibration", "dynamic", "forces")


def _outputs(root: Path) -> dict[str, str]:
    """Hashes of every file of PROCESSED and REPORTS (make's own bookkeeping excluded; the
    calibration page names its ingest folder, so the root is replaced by a placeholder)."""
    out = {}
    for folder in ("processed", "reports"):
        for p in sorted((root / folder).rglob("*")):
            rel = p.relative_to(root)
            if p.is_file() and ".make" not in rel.parts:
                data = p.read_bytes().replace(str(root).encode(), b"<ROOT>")
                out[str(rel)] = hashlib.sha256(data).hexdigest()
    return out


def _leftovers(root: Path) -> list[str]:
    bad = [str(p) for f in ("processed", "reports") for p in (root / f).rglob(f"*{TMP_TAG}*")]
    journal = root / "processed" / ".make" / "journal"
    return bad + ([str(p) for p in journal.iterdir()] if journal.is_dir() else [])


@pytest.fixture(scope="module")
def roots(tmp_path_factory: pytest.TempPathFactory, short_example_raw: Path) -> tuple[Path, Path]:
    """Two roots with the same raw folder (the short example campaign, tests/conftest.py)."""
    base = tmp_path_factory.mktemp("make-faults")
    ref, killed = base / "ref", base / "killed"
    for root in (ref, killed):
        shutil.copytree(short_example_raw, root / "raw")
    return ref, killed


def test_two_concurrent_make_all_serialise(roots: tuple[Path, Path]) -> None:
    ref, _ = roots
    first = _start(ref, "all")
    lock = ref / "processed" / ".make" / "lock"
    deadline = time.monotonic() + 60
    while not lock.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    second = _start(ref, "all")
    out1, err1 = first.communicate(timeout=900)
    out2, err2 = second.communicate(timeout=900)
    assert first.returncode == 0, err1[-3000:]
    assert second.returncode == 0, err2[-3000:]
    assert "another make" in err2 and "waiting for it to finish" in err2
    # it ran after the first, on finished outputs (make's own "Nothing to be done" is silent
    # unless V=1; the summary says it, docs/cli.md "What make prints")
    assert "everything was up to date" in out2
    assert (ref / "reports" / "index.html").is_file()
    assert _leftovers(ref) == []


def _when_exists(pattern: str) -> Callable[[Path], bool]:
    def hit(root: Path) -> bool:
        return any(True for _ in root.glob(pattern))

    return hit


def _journal_names(suffix: str) -> Callable[[Path], bool]:
    def hit(root: Path) -> bool:
        j = root / "processed" / ".make" / "journal"
        try:
            return any(e.read_text().strip().endswith(suffix) for e in j.glob("*.target"))
        except OSError:
            return False

    return hit


def _kill_when(root: Path, hit: Callable[[Path], bool], goal: str = "all") -> bool:
    """Run ``make goal`` until ``hit(root)`` (polled every 10 ms), then SIGKILL its whole
    group. Returns False if make finished first."""
    p = _start(root, goal)
    deadline = time.monotonic() + 600
    while p.poll() is None and time.monotonic() < deadline:
        if hit(root):
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
            return True
        time.sleep(0.01)
    p.communicate()
    return False


def _rerun_matches(ref: Path, killed: Path, killed_at: list[str], goal: str = "all") -> None:
    """``make goal`` once more on ``killed``: it succeeds, leaves nothing behind, and every
    file it wrote is byte-identical to the reference's (all of PROCESSED and REPORTS after
    ``make all``; the folders of :data:`FORCES_FOLDERS` after ``make forces``)."""
    r = subprocess.run(_make_cmd(killed, goal), capture_output=True, text=True, env=_env())
    assert r.returncode == 0, r.stderr[-3000:]
    assert _leftovers(killed) == []
    a, b = _outputs(ref), _outputs(killed)
    if goal == "forces":
        assert sorted(p.name for p in (killed / "processed").iterdir()) == sorted(
            (".make", *FORCES_FOLDERS)
        )
        assert not (killed / "reports").exists() or not any((killed / "reports").iterdir())
        a = {
            k: v
            for k, v in a.items()
            if k.split("/")[:2] in [["processed", f] for f in FORCES_FOLDERS]
        }
    assert sorted(a) == sorted(b)
    differ = [k for k in a if a[k] != b[k]]
    assert differ == [], (killed_at, differ)


def test_make_all_killed_at_each_kind_of_write_then_rerun_gives_the_same_outputs(
    roots: tuple[Path, Path],
) -> None:
    """Killed during each kind of write, in pipeline order (each kill only moves the pipeline on
    to that moment, so every later kind of write still lies ahead), then rerun."""
    ref, killed = roots
    if not (ref / "reports" / "index.html").exists():
        pytest.skip("the reference run (test_two_concurrent_make_all_serialise) did not finish")
    moments = [
        ("ingest", _when_exists(f"processed/ingest/*{TMP_TAG}*/*.parquet")),
        ("dynamic parquet write", _when_exists(f"processed/dynamic/*{TMP_TAG}*")),
        ("forces parquet write", _when_exists(f"processed/forces/*{TMP_TAG}*")),
        ("a figure recipe", _journal_names(".png")),  # the entry lives as long as the recipe
        ("the report", _journal_names("index.html")),
    ]
    killed_at = [label for label, hit in moments if _kill_when(killed, hit)]
    assert killed_at == [label for label, _ in moments]  # every kind was really interrupted
    _rerun_matches(ref, killed, killed_at)


def test_make_forces_killed_at_random_moments_then_rerun_gives_the_same_outputs(
    roots: tuple[Path, Path],
) -> None:
    """From empty outputs, killed at random moments (each run moves the pipeline on by its
    delay), then rerun. Its own pass, after the one above: a random moment may fall anywhere,
    so it cannot share a pass with kills that need a given write to still lie ahead.

    ``make forces``, not ``make all``: every kill falls 0.5-4 s after a start, among the
    ingests and the calibrations of an empty PROCESSED, which ``make forces`` runs as ``make
    all`` does; the rerun then builds what the reports are made from (a report is a
    deterministic function of those files, tests/test_end_to_end.py), and the report-side
    writes are killed at chosen moments in the pass above. ``make all`` here rebuilt the
    whole report once more (most of a ``make all``'s CPU on this campaign)."""
    ref, killed = roots
    if not (ref / "reports" / "index.html").exists():
        pytest.skip("the reference run (test_two_concurrent_make_all_serialise) did not finish")
    for folder in ("processed", "reports"):
        shutil.rmtree(killed / folder, ignore_errors=True)
    rng = random.Random(17)
    killed_at = []
    for _ in range(3):
        delay = rng.uniform(0.5, 4.0)
        start = time.monotonic()
        if _kill_when(killed, lambda _r, s=start, d=delay: time.monotonic() - s > d, "forces"):
            killed_at.append(f"random {delay:.2f} s")
    assert killed_at, "make forces finished before the first random moment"
    _rerun_matches(ref, killed, killed_at, goal="forces")
