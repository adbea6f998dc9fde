"""`make forces` on the example campaign logged as a pressure driver would: the rings as
``std_msgs/msg/Float32MultiArray`` in Pa (``llpipe synth --ring-format float32-pa``), read by
the manifest's [topics.fields]; calibration and forces against the truth with the bars of
tests/test_end_to_end.py (the offset bar of 2 counts taken at the driver's nominal sensitivity).
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_end_to_end import false_alarms

from pipeline.config import Campaign, load_campaign
from pipeline.metrics import nrmse
from pipeline.sim.pressure_driver import NOMINAL_COUNTS_PER_PA

pytestmark = pytest.mark.slow  # a whole (short) campaign: `make test` runs it

REPO = Path(__file__).resolve().parents[1]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Campaign]:
    if not LLPIPE.exists():
        pytest.skip("needs the project's .venv (make install)")
    root = tmp_path_factory.mktemp("e2e-f32")
    raw = root / "raw"
    subprocess.run(
        [
            str(LLPIPE),
            "synth",
            "--output",
            str(raw),
            "--duration-scale",
            "0.3",
            "--clean",
            "--encoding",
            "ros2",
            "--ring-format",
            "float32-pa",
        ],
        check=True,
        capture_output=True,
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    result = subprocess.run(
        [
            "make",
            "-C",
            str(REPO),
            "-j2",
            "forces",
            f"RAW={raw}",
            f"PROCESSED={root / 'processed'}",
            f"REPORTS={root / 'reports'}",
        ],
        capture_output=True,
        text=True,
        env=env,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return root, load_campaign(raw / "campaign.toml")


def _truth(root: Path, log: Path) -> dict:  # type: ignore[type-arg]
    return json.loads((root / "raw" / "truth" / log.stem / "summary.json").read_text())


def test_the_log_holds_pascals_and_the_manifest_says_so(run: tuple[Path, Campaign]) -> None:
    root, campaign = run
    assert all(r.unit == "Pa" and r.fields.values == "data" for r in campaign.vehicle.rings)
    ing = json.loads((root / "processed" / "ingest" / "calibration_1" / "ingest.json").read_text())
    ring = campaign.vehicle.rings[0].name
    assert ing["streams"][ring]["schema"] == ["std_msgs/msg/Float32MultiArray"]
    assert not any(f["kind"] == "rail" for f in ing["failures"])


def test_calibration_recovers_the_driver_gain_and_offset(run: tuple[Path, Campaign]) -> None:
    root, campaign = run
    offset_bar_pa = 2.0 / NOMINAL_COUNTS_PER_PA  # 2 counts, as tests/test_end_to_end.py
    for cal in campaign.calibrations:
        fitted = json.loads((root / "processed" / "calibration" / f"{cal.name}.json").read_text())
        truth = {(s["ring"], s["module"]): s for s in _truth(root, cal.log)["sensors"]}
        assert len(fitted["sensors"]) == len(truth)
        for s in fitted["sensors"]:
            t = truth[(s["ring"], s["module"])]
            assert s["unit"] == "Pa" and s["slope_pa_per_pa"] == s["slope_counts_per_pa"]
            rel = abs(s["slope_pa_per_pa"] / t["slope_pa_per_pa"] - 1)
            assert rel <= 0.005, (cal.name, s["ring"], s["module"], rel)
            off = abs(s["offset_pa"] - t["calibration_offset_pa"])
            assert off <= offset_bar_pa, (cal.name, s["ring"], s["module"], off)


def test_forces_match_the_truth(run: tuple[Path, Campaign]) -> None:
    root, campaign = run
    seen_failure = False
    for trial in campaign.trials:
        summary = _truth(root, trial.log)
        forces = pd.read_parquet(root / "processed" / "forces" / f"{trial.name}.parquet")
        t = forces["t_ns"].to_numpy()
        window = (t >= summary["disturbance_start_ns"]) & (
            t <= (summary.get("disturbance_end_ns") or t[-1])
        )
        total = np.zeros(t.size)
        errors: dict[str, float] = {}
        for ring in campaign.vehicle.ring_names:
            truth = pd.read_parquet(root / "raw" / "truth" / trial.log.stem / f"{ring}.parquet")
            fy = np.interp(t, truth["t_ns"].to_numpy(), truth["fy_n"].to_numpy())
            total += fy
            errors[ring] = nrmse(forces[f"{ring}_fy_n"], fy, window)
        errors["vehicle"] = nrmse(forces["fy_n"], total, window)
        failures = summary.get("failures") or []
        if failures:
            seen_failure = True
            after = window & (t >= min(f["t_start_ns"] for f in failures))
            assert nrmse(forces["fy_n"], total, after) <= 0.10, (trial.name, errors)
            continue
        assert errors["vehicle"] <= 0.05, (trial.name, errors)
        for ring in campaign.vehicle.ring_names:
            assert errors[ring] <= 0.08, (trial.name, ring, errors)
    assert seen_failure, "the example campaign has a failure trial"


def test_no_false_clock_or_monitor_warning(run: tuple[Path, Campaign]) -> None:
    """The clean campaign in pascals: one clock, a field the fit represents, no alarm."""
    root, c = run
    assert false_alarms(root / "processed", c) == []
