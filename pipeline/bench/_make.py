"""The ``make`` call the make benchmarks time: ``make -C REPO -j2 GOALS`` on one work folder.

RAW, PROCESSED and REPORTS are ``workdir/raw``, ``workdir/<processed>`` and
``workdir/reports`` (the Makefile's variables, docs/reliability.md); the output of make and
its recipes is discarded. Private (``_``): the bench runner does not run it as a benchmark.
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

#: the checkout whose Makefile the benchmarks run
REPO = Path(__file__).resolve().parents[2]


def make_argv(
    workdir: Path, goals: Sequence[str], processed: str = "processed", repo: Path = REPO
) -> list[str]:
    """``make -C repo -j2 GOALS RAW=... PROCESSED=... REPORTS=...`` for ``workdir``."""
    return [
        "make",
        "-C",
        str(repo),
        "-j2",
        *goals,
        f"RAW={workdir / 'raw'}",
        f"PROCESSED={workdir / processed}",
        f"REPORTS={workdir / 'reports'}",
    ]


def run_make(
    workdir: Path,
    *goals: str,
    processed: str = "processed",
    env: Mapping[str, str] | None = None,
    repo: Path = REPO,
) -> float:
    """Run :func:`make_argv` (``env`` None: this process's environment); its wall time [s].

    Raises:
        subprocess.CalledProcessError: make failed.
    """
    t0 = time.perf_counter()
    subprocess.run(
        make_argv(workdir, goals, processed, repo),
        check=True,
        env=None if env is None else dict(env),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - t0
