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
from collections.abc import Callable
from pathlib import Path

import pytest

#: ``llpipe synth`` options of the short example campaign (tests/conftest.py
#: ``short_example_raw``): both calibrations and one trial of each kind
SHORT_EXAMPLE_ARGS = ("--duration-scale", "0.1", "--repeats", "1")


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
