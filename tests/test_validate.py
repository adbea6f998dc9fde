"""`llpipe validate` end to end on two tiny ensemble members (slow: `make test` runs it)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from pipeline.cli import main

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]


def test_two_members_give_every_quantity_and_the_z_of_their_files(tmp_path: Path) -> None:
    if not (REPO / ".venv" / "bin" / "llpipe").exists():
        pytest.skip("needs the project's .venv (make install)")
    out = tmp_path / "val"
    # two members at once: the parallel path (worker processes, one sub-make each)
    res = CliRunner().invoke(
        main, ["validate", "--seeds", "2,4", "--jobs", "2", "--output", str(out)]
    )
    assert res.exit_code == 0, res.output
    table = pd.read_csv(out / "coverage.csv")
    pooled = table[table["parameter"] == "pooled"].set_index("quantity")
    for q in ("clock_offset", "slope", "offset", "width", "ring_fy", "vehicle_fy"):
        assert pooled.loc[q, "n"] > 0, q
        assert 0 <= pooled.loc[q, "cover1"] <= pooled.loc[q, "cover2"] <= 1
    # the clock offset's z recomputed from the member's own files
    z = pd.read_csv(out / "validation_z.csv")
    for seed in (2, 4):
        base = out / "members" / f"member-{seed}"
        doc = json.loads((base / "processed" / "calibration" / "cal-1.json").read_text())
        truth = json.loads((base / "raw" / "truth" / "calibration_1" / "summary.json").read_text())
        want = (doc["clock_offset_s"] - truth["clock_offset_mean_s"]) / doc["clock_offset_se_s"]
        got = z[(z["seed"] == seed) & (z["quantity"] == "clock_offset")]["z"].iloc[0]
        assert math.isclose(got, want, rel_tol=1e-9)
    # the width's coverage is of modules with play only (`width_absent` apart)
    assert (z[z["quantity"] == "width"]["true_width_pa"] > 0).all()
    assert (out / "validation.png").stat().st_size > 0
    assert "Pooled coverage" in (out / "validation.md").read_text()


def test_bad_seeds_give_one_line_and_exit_2(tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["validate", "--seeds", "x-y", "--output", str(tmp_path)])
    assert res.exit_code == 2 and "seeds" in res.output


def test_jobs_below_one_give_one_line_and_exit_2(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        main, ["validate", "--seeds", "0", "--jobs", "0", "--output", str(tmp_path)]
    )
    assert res.exit_code == 2 and "--jobs" in res.output
