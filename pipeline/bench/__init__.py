"""``make bench``: each contender against its baseline, measured in the same process run.

Every benchmark module ``pipeline/bench/<name>.py`` defines ``run(workdir: Path) ->
list[Result]``; :mod:`pipeline.bench.__main__` runs them all, prints one line per result and
writes ``reports/bench.md``. No timing assertion lives in the tests.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class Result:
    """One benchmark line.

    Attributes:
        name: what is measured ("ingest 100k messages").
        contender: the project's implementation.
        contender_value: its measurement (seconds unless ``unit`` says otherwise).
        baseline: what it is compared with ("" when there is no baseline, e.g. peak RSS).
        baseline_value: the baseline's measurement in the same unit (NaN when none).
        unit: unit of both values.
        note: extra figures (messages per second, peak RSS, ...).
    """

    name: str
    contender: str
    contender_value: float
    baseline: str = ""
    baseline_value: float = float("nan")
    unit: str = "s"
    note: str = ""

    @property
    def ratio(self) -> float:
        """baseline / contender (a speed-up for times)."""
        return self.baseline_value / self.contender_value if self.contender_value else float("nan")


def timed(fn: Callable[[], T], repeat: int = 1) -> tuple[float, T]:
    """Best wall time of ``repeat`` calls of ``fn`` [s], and the last result."""
    best = float("inf")
    out: T
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out
