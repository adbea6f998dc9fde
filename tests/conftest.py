"""Every test: the costliest files started first (``make test`` runs the suite on every core,
``-n auto --dist loadgroup``: each file's tests on one worker unless the file splits itself;
campaigns shared across workers: ``shared_fixtures.py``)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import Any

import pytest
from schedule_order import COSTLIEST
from shared_fixtures import SHORT_EXAMPLE_ARGS, shared_path

REPO = Path(__file__).resolve().parents[1]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"

# One BLAS/OpenMP thread in every test process and the commands it starts, unless the
# environment says otherwise (set here, before any test module imports numpy; nothing above
# does), as make's warm workers and a validation's members run (docs/reliability.md): the
# workers of ``make test`` already fill the cores, and a second BLAS thread per worker only
# spins against the other worker (tests/physics/test_uncertainty_walk_cap.py: 15.2 s of CPU
# for 9.9 s wall with two threads, 7.6 s for 8.0 s with one, on the 2-core machine).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _group(item: pytest.Item) -> str:
    """The item's xdist group: the one its test names, else its file."""
    mark = item.get_closest_marker("xdist_group")
    if mark is not None:
        return str(mark.args[0] if mark.args else mark.kwargs.get("name", "default"))
    return item.nodeid.split("::", 1)[0]


def _rank(item: pytest.Item) -> int:
    """The listed units in their order, then the other slow files, then the rest."""
    g = _group(item)
    if g in COSTLIEST:
        return COSTLIEST.index(g)
    return len(COSTLIEST) + (item.get_closest_marker("slow") is None)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Each file one work unit of pytest-xdist (``--dist loadgroup``: the tests of an
    ``xdist_group``, here by default their file, run on one worker, so a module's fixtures are
    built once), unless its tests name their own groups (tests/online/test_replay.py: one per
    campaign, so that its three campaigns run on both cores); the costliest files first: with
    units handed out in this order (``--no-loadscope-reorder``; xdist's default order is by
    number of tests) the longest start at once on every worker and the short ones fill the
    gaps at the end (longest processing time first)."""
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(_group(item)))
    items.sort(key=_rank)


@pytest.fixture(scope="session")
def short_example_raw(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The raw folder ``llpipe synth --duration-scale 0.1 --repeats 1`` writes (realistic,
    JSON, seed 0: both calibrations and one trial of each kind, 9 logs, 11 s of CPU), written
    once per test run for every worker. Read it or copy it; never write into it."""
    if not LLPIPE.exists():
        pytest.skip("needs the project's .venv (make install)")

    def build(out: Path) -> None:
        subprocess.run(
            [str(LLPIPE), "synth", "--output", str(out / "raw"), *SHORT_EXAMPLE_ARGS],
            check=True,
            capture_output=True,
        )

    return shared_path(tmp_path_factory, "short-example", build) / "raw"


@pytest.fixture(scope="session")
def e2e_clean_run(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """``make all`` on the clean ``--duration-scale 0.3`` campaign (tests/test_end_to_end.py
    ``build_run``), read by that file and tests/test_end_to_end_flow.py (one xdist group)."""
    if not LLPIPE.exists():
        pytest.skip("needs the project's .venv (make install)")
    from test_end_to_end import build_run

    return build_run(tmp_path_factory.mktemp("e2e"))
