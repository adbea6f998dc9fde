"""Wall time of ``make all`` from an empty PROCESSED, and of the no-op rerun (bar: < 2 s)."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

from pipeline.bench import Result

REPO = Path(__file__).resolve().parents[2]


def _make(workdir: Path, *goals: str) -> float:
    t0 = time.perf_counter()
    subprocess.run(
        [
            "make",
            "-C",
            str(REPO),
            "-j2",
            *goals,
            f"RAW={workdir / 'raw'}",
            f"PROCESSED={workdir / 'processed'}",
            f"REPORTS={workdir / 'reports'}",
        ],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - t0


def run(workdir: Path) -> list[Result]:
    """Synthesise the default campaign, then time `make all` twice."""
    _make(workdir, "synth")
    full = _make(workdir, "all")
    noop = _make(workdir, "all")
    return [
        Result("make all from empty PROCESSED (-j2)", "make all", full),
        Result("make all, nothing changed", "make all (no-op)", noop, note="bar < 2 s"),
    ]
