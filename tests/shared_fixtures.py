"""Campaigns built once per test run, whatever the number of workers.

``make test`` runs the suite on every core (pytest-xdist, ``-n auto --dist loadgroup``: the
tests of one file on one worker unless the file splits itself, tests/conftest.py; so a
module's fixture is built once). A session fixture is
still built once per *worker*; :func:`shared_path` builds its folder once for all of them
(under the run's common temporary folder, behind a file lock), the pattern pytest-xdist's
documentation gives for session fixtures.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"

#: ``llpipe synth`` options of the short example campaign (tests/conftest.py
#: ``short_example_raw``): both calibrations and one trial of each kind
SHORT_EXAMPLE_ARGS = ("--duration-scale", "0.1", "--repeats", "1")

#: the clean absolute-sensor campaign through ``make all`` (:func:`shared_campaign`), read by
#: tests/test_end_to_end_absolute.py and the absolute replays of tests/online/test_replay.py;
#: its key is also the xdist group of both
ABSOLUTE_CLEAN = "online-absolute"
ABSOLUTE_CLEAN_ARGS = (
    "--duration-scale", "0.2", "--repeats", "1", "--clean", "--sensors", "absolute",
)  # fmt: skip


def shared_path(factory: pytest.TempPathFactory, key: str, build: Callable[[Path], None]) -> Path:
    """The folder ``build(folder)`` writes, built once per test run for every worker.

    Readers must not modify it. A build that failed half-way (no ``.done`` mark) is redone.
    """
    root = factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        root = root.parent  # the run's folder, shared by its workers
    out = root / f"shared-{key}"
    with open(root / f"shared-{key}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / ".done").exists():
            shutil.rmtree(out, ignore_errors=True)
            build(out)
            (out / ".done").touch()
    return out


def shared_campaign(
    factory: pytest.TempPathFactory, key: str, synth_args: Sequence[str] | Path, goal: str
) -> Path:
    """A folder with ``raw`` (``llpipe synth`` with ``synth_args``, or a copy of the raw folder
    ``synth_args`` names, e.g. the session's short example), ``processed`` and ``reports``
    (``make -j2 goal`` on it, the tests' ``CONTROL_SIM_ARGS=--quick``), built once per test run
    for every worker and every file that names the same ``key`` (give the tests that share it
    one ``xdist_group`` too, so that one worker builds it while the other works, instead of
    waiting for it). Readers must not modify it; a failed make stops with the end of its
    output."""

    def build(root: Path) -> None:
        raw = root / "raw"
        if isinstance(synth_args, Path):
            shutil.copytree(synth_args, raw)
        else:
            subprocess.run(
                [str(LLPIPE), "synth", "--output", str(raw), *synth_args],
                check=True,
                capture_output=True,
            )
        env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
        result = subprocess.run(
            ["make", "-C", str(REPO), "-j2", goal, f"RAW={raw}"]
            + [f"PROCESSED={root / 'processed'}", f"REPORTS={root / 'reports'}"]
            + ["CONTROL_SIM_ARGS=--quick"],
            capture_output=True,
            text=True,
            env=env,
        )
        assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]

    return shared_path(factory, key, build)
