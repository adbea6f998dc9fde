"""Wall time of ``make all`` from an empty PROCESSED, and of the no-op rerun (bar: < 2 s)."""

from __future__ import annotations

from pathlib import Path

from pipeline.bench import Result
from pipeline.bench._make import run_make


def run(workdir: Path) -> list[Result]:
    """Synthesise the default campaign, then time `make all` twice."""
    run_make(workdir, "synth")
    full = run_make(workdir, "all")
    noop = run_make(workdir, "all")
    return [
        Result("make all from empty PROCESSED (-j2)", "make all", full),
        Result("make all, nothing changed", "make all (no-op)", noop, note="bar < 2 s"),
    ]
