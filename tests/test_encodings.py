"""The same example campaign written as JSON and as ROS 2 ingests to the same tables."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from shared_fixtures import SHORT_EXAMPLE_ARGS

pytestmark = pytest.mark.slow  # the example campaign end to end: `make test` runs it

REPO = Path(__file__).resolve().parents[1]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"


def _run(*args: str) -> None:
    subprocess.run([str(LLPIPE), *args], check=True, capture_output=True)


@pytest.mark.skipif(not LLPIPE.exists(), reason="needs the project's .venv (make install)")
def test_json_and_ros2_campaigns_ingest_identically(
    tmp_path: Path, short_example_raw: Path
) -> None:
    # the JSON campaign is the shared short example (tests/conftest.py); the same one in ROS 2
    _run("synth", "--output", str(tmp_path / "ros2"), *SHORT_EXAMPLE_ARGS, "--encoding", "ros2")
    raws = {"json": short_example_raw, "ros2": tmp_path / "ros2"}
    log = "trial_llff_low_1.mcap"
    for enc, raw in raws.items():
        _run(
            "ingest",
            str(raw / log),
            "--campaign",
            str(raw / "campaign.toml"),
            "--output",
            str(tmp_path / f"ingest-{enc}"),
        )
    for name in ("ring1", "ring2", "pose", "plate", "controller", "events", "aligned"):
        a = pq.read_table(tmp_path / "ingest-json" / f"{name}.parquet").to_pandas()
        b = pq.read_table(tmp_path / "ingest-ros2" / f"{name}.parquet").to_pandas()
        assert len(a) > 0 and a.equals(b), name  # equals treats NaN == NaN
