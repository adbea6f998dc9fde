"""Uncertainties on the realistic example campaign, against its truth (issue 14's acceptance).

Runs ``make synth`` (the realistic default: clock latency, history-dependent hysteresis, zero
drift, per-module noise, stirred calibration flow) at its full length with one repeat of each
PID and LLFF case (``--repeats 1``: 7 trials instead of 15, every kind of trial and both
calibrations as in the default campaign, each trial's band checked on its own, so the smallest
campaign that still tests the per-trial claim) and ``make forces``, then checks the stated
uncertainties against ``RAW/truth`` (tests may read it; stages may not).

The full length because the acceptance is stated on the default campaign's trials and
calibrations, and because a shortened one is a different
experiment for the force band: its calibrations' six short rotations give honest clock-offset
standard errors of 9-11 ms (against about 1 ms at full length) whose constant term dominates
the stated force uncertainty (1.0-3.3 N rms against 0.4-0.9 N actual error), so its band holds
94.8-99.8 % of the samples, over-covering by construction (docs/dynamic-forces.md).
"""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from vehicle_truth import vehicle_fy

from pipeline.config import Campaign, load_campaign

pytestmark = pytest.mark.slow  # the realistic example campaign end to end: `make test` runs it

REPO = Path(__file__).resolve().parents[1]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"


@dataclass(frozen=True)
class Realistic:
    raw: Path
    processed: Path
    campaign: Campaign


def _make(root: Path, *args: str) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    result = subprocess.run(
        [
            "make",
            "-C",
            str(REPO),
            *args,
            f"RAW={root / 'raw'}",
            f"PROCESSED={root / 'processed'}",
            f"REPORTS={root / 'reports'}",
        ],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]


@pytest.fixture(scope="module")
def realistic(tmp_path_factory: pytest.TempPathFactory) -> Realistic:
    if not LLPIPE.exists():
        pytest.skip("needs the project's .venv (make install)")
    root = tmp_path_factory.mktemp("realistic")
    _make(root, "synth", "SYNTH_ARGS=--repeats 1")
    _make(root, "-j2", "forces")
    raw = root / "raw"
    return Realistic(raw, root / "processed", load_campaign(raw / "campaign.toml"))


def _summary(r: Realistic, log: Path) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((r.raw / "truth" / log.stem / "summary.json").read_text())
    return doc


def test_calibration_errors_lie_inside_their_2_sigma_intervals(realistic: Realistic) -> None:
    """Slope and offset errors inside +-2 se for at least 90 % of the modules (hold-clustered
    errors; per-sample errors would cover far fewer, tests/physics/test_hold_fit.py)."""
    inside_slope, inside_offset, n = 0, 0, 0
    for cal in realistic.campaign.calibrations:
        doc = json.loads((realistic.processed / "calibration" / f"{cal.name}.json").read_text())
        truth = {(s["ring"], s["module"]): s for s in _summary(realistic, cal.log)["sensors"]}
        for s in doc["sensors"]:
            t = truth[(s["ring"], s["module"])]
            assert s["slope_se_counts_per_pa"] > 0 and s["offset_se_counts"] > 0
            assert s["slope_offset_cov"] is not None
            d_slope = s["slope_counts_per_pa"] - t["slope_counts_per_pa"]
            d_offset = s["offset_counts"] - t["calibration_offset_counts"]
            inside_slope += abs(d_slope) <= 2 * s["slope_se_counts_per_pa"]
            inside_offset += abs(d_offset) <= 2 * s["offset_se_counts"]
            n += 1
    assert inside_slope / n >= 0.90, (inside_slope, n)
    assert inside_offset / n >= 0.90, (inside_offset, n)


def _band_shares(r: Realistic) -> dict[str, float]:
    """Per trial, the share of the disturbance window's samples whose vehicle F_y error lies
    inside +-2 fy_se_n."""
    out: dict[str, float] = {}
    for trial in r.campaign.trials:
        summary = _summary(r, trial.log)
        forces = pd.read_parquet(r.processed / "forces" / f"{trial.name}.parquet")
        t = forces["t_ns"].to_numpy()
        start = summary["disturbance_start_ns"]
        end = summary.get("disturbance_end_ns") or t[-1]
        window = (t >= start) & (t <= end)
        truth = vehicle_fy(r.raw, trial.log.stem, t)  # the surface integral of the pressure
        err = forces["fy_n"].to_numpy() - truth
        se = forces["fy_se_n"].to_numpy()
        ok = window & np.isfinite(err) & np.isfinite(se)
        out[trial.name] = float(np.mean(np.abs(err[ok]) <= 2 * se[ok]))
    return out


def test_force_band_holds_at_least_90_percent_of_samples_per_trial(realistic: Realistic) -> None:
    """The +-2 sigma band of the vehicle F_y holds at least 90 % of every trial's disturbed
    samples (before the model-error and width-bound terms of docs/validation.md: 91.3-98.0 % on
    the 15 trials; without the alignment term, before that, 88.9-97.9 %)."""
    shares = _band_shares(realistic)
    assert all(v >= 0.90 for v in shares.values()), shares


@pytest.mark.xfail(
    strict=True,
    reason="docs/validation.md: with the model-error prior and the width bounds the default "
    "campaign's band over-covers (after issue 24 92.4-99.3 % of each trial's samples on this "
    "campaign, four of seven above the 98 % bar; 97.8-99.4 % before); the ensemble's pooled "
    "coverage rose from 67 % to 88 % with the same terms",
)
def test_force_band_holds_at_most_98_percent_of_samples_per_trial(realistic: Realistic) -> None:
    """Not more than 98 %: a band that holds nearly every sample states too much uncertainty."""
    shares = _band_shares(realistic)
    assert all(v <= 0.98 for v in shares.values()), shares
