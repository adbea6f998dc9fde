"""Every test: the slow tests started first (``make test`` runs the suite on every core,
``-n auto --dist loadfile``; campaigns shared across workers: ``shared_fixtures.py``)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from shared_fixtures import SHORT_EXAMPLE_ARGS, shared_path

REPO = Path(__file__).resolve().parents[1]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Slow (end-to-end) tests first: with files handed out in collection order, the longest
    ones start at once on every worker and the short ones fill the gaps at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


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
