"""Raw to forces: ``make -j2 forces`` from an empty PROCESSED on the default example campaign,
as a ratio to real time (the sum of the logs' durations over the wall time; bar >= 150x).

Contender: the recipes' ``llpipe`` commands handed to the warm worker (:mod:`pipeline.warm`,
the default). Baseline, in the same run on the same logs: every recipe a cold ``llpipe``
process (``LLPIPE_COLD=1``), the way make ran them before the worker. Also the wall time of
``llpipe --help`` (bar < 0.3 s; it must import neither scipy nor matplotlib).
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import time
from pathlib import Path

from pipeline.bench import Result
from pipeline.bench._make import REPO, run_make
from pipeline.warm import STATS_ENV

#: the figures this line is compared against across rounds (docs/reliability.md): warm make
#: -j2 forces on the default campaign, 2-core machine, before the second round (27.0 s, 74x)
#: before the third (24.1 s, 84x) and before the fourth (14.0 s, 144x, median of 3; 17 Dec 2026)
HISTORY = (
    "was 27.0 s (74x) before the second round, 24.1 s (84x) before the third, "
    "14.0 s (144x) before the fourth"
)
#: warm runs of the contender: the machine's speed varies by 10-20 % from run to run, so the
#: line gives their median and range
WARM_RUNS = 3
LLPIPE = REPO / ".venv" / "bin" / "llpipe"


def _make(workdir: Path, processed: str, *goals: str, cold: bool = False) -> tuple[float, float]:
    """Wall time and CPU time [s] of ``make -j2 GOALS`` (CPU: make, every recipe, and the warm
    worker with its children, which make does not wait for: they report it in a file)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    stats = workdir / f"{processed}.worker-cpu.json"
    stats.unlink(missing_ok=True)
    env[STATS_ENV] = str(stats)
    if cold:
        env["LLPIPE_COLD"] = "1"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = run_make(workdir, *goals, processed=processed, env=env)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    deadline = time.monotonic() + 5  # the worker ends within a second of make
    while not cold and not stats.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    if stats.exists():
        cpu += float(json.loads(stats.read_text())["cpu_s"])
    return wall, cpu


def log_seconds(raw: Path) -> float:
    """Sum of the durations of the MCAP logs in ``raw`` [s] (first to last message time)."""
    from mcap.reader import make_reader

    total = 0.0
    for log in sorted(raw.glob("*.mcap")):
        with log.open("rb") as f:
            summary = make_reader(f).get_summary()
        stats = summary.statistics if summary else None
        if stats is None:
            raise RuntimeError(f"{log}: no statistics record")
        total += (stats.message_end_time - stats.message_start_time) * 1e-9
    return total


def help_seconds(repeat: int = 5) -> float:
    """Best wall time of ``llpipe --help`` over ``repeat`` runs [s]."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([str(LLPIPE), "--help"], check=True, stdout=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - t0)
    return best


def run(workdir: Path) -> list[Result]:
    """Synthesise the default campaign, then make forces cold once and warm
    :data:`WARM_RUNS` times, each from an empty PROCESSED."""
    _make(workdir, "processed-warm", "synth")
    seconds = log_seconds(workdir / "raw")
    cold, cold_cpu = _make(workdir, "processed-cold", "forces", cold=True)
    runs = []
    for i in range(WARM_RUNS):
        processed = f"processed-warm-{i}"
        runs.append(_make(workdir, processed, "forces"))
        shutil.rmtree(workdir / processed)
    runs.sort()
    warm, warm_cpu = runs[len(runs) // 2]
    walls = f"{runs[0][0]:.1f}-{runs[-1][0]:.1f} s"
    return [
        Result(
            "raw to forces, make -j2 forces from empty PROCESSED",
            f"warm worker (median of {WARM_RUNS})",
            warm,
            "one cold process per recipe",
            cold,
            note=f"{seconds / warm:.0f}x real time (bar >= 150x; runs {walls}) vs "
            f"{seconds / cold:.0f}x cold; {seconds:.0f} s of log; {HISTORY}",
        ),
        Result(
            "raw to forces, CPU time of make -j2 forces",
            "warm worker",
            warm_cpu,
            "one cold process per recipe",
            cold_cpu,
            note=f"on 2 idle cores at best {2 * seconds / warm_cpu:.0f}x real time warm, "
            f"{2 * seconds / cold_cpu:.0f}x cold",
        ),
        Result("llpipe --help", "llpipe --help", help_seconds(), note="bar < 0.3 s"),
    ]
