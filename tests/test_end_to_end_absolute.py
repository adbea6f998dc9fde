"""`make all` on the absolute-sensor example campaign (``llpipe synth --sensors absolute``).

The same chain and the same bars as tests/test_end_to_end.py (calibration slope within 0.5 %
and offset within 2 counts of the truth; ring forces within 8 % NRMSE, 10 % after a failure).
The vehicle bar (5 %) is applied to the error beyond the modules' own white noise, predicted
from the truth's noise level and the fit's noise gain: MS5837-02BA modules at OSR 2048
(2.8 Pa rms, pipeline/data/absolute_sensor.toml) give about 0.4 N rms of vehicle-force noise at
200 Hz, 4-6 % of the trials' force, where the differential modules give about half that
(docs/synth.md "Absolute-sensor campaign").
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from test_end_to_end import LLPIPE, REQUIRED_IDS, make

from pipeline.config import Campaign, load_campaign
from pipeline.physics import robustness as rob

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Campaign]:
    if not LLPIPE.exists():
        pytest.skip("needs the project's .venv (make install)")
    root = tmp_path_factory.mktemp("e2e-absolute")
    make(root, "synth", synth_args="--duration-scale 0.3 --clean --sensors absolute")
    result = make(root, "-j2", "all", check=False)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return root, load_campaign(root / "raw" / "campaign.toml")


def _summary(root: Path, log: Path) -> dict:  # type: ignore[type-arg]
    return json.loads((root / "raw" / "truth" / log.stem / "summary.json").read_text())


def test_the_campaign_is_absolute(run: tuple[Path, Campaign]) -> None:
    _, c = run
    assert all(r.absolute for r in c.vehicle.rings)
    assert {r.x_m for r in c.vehicle.rings} == {0.28, -0.28}


def test_index_lists_every_item(run: tuple[Path, Campaign]) -> None:
    root, c = run
    index = json.loads((root / "reports" / "index.json").read_text())
    ids = {item["id"] for item in index}
    for item in REQUIRED_IDS + [f"calibration-report-{cal.name}" for cal in c.calibrations]:
        assert item in ids, item


def test_calibration_matches_the_truth(run: tuple[Path, Campaign]) -> None:
    root, c = run
    for cal in c.calibrations:
        doc = json.loads((root / "processed" / "calibration" / f"{cal.name}.json").read_text())
        truth = {(s["ring"], s["module"]): s for s in _summary(root, cal.log)["sensors"]}
        assert len(doc["sensors"]) == len(truth)
        for s in doc["sensors"]:
            t = truth[(s["ring"], s["module"])]
            assert not s["failed"], s
            rel = abs(s["slope_counts_per_pa"] / t["slope_counts_per_pa"] - 1)
            assert rel <= 0.005, (cal.name, s["ring"], s["module"], rel)
            # the offset absorbs the atmosphere: ~1e5 counts, found within 2 counts
            assert t["calibration_offset_counts"] > 9e4
            off = abs(s["offset_counts"] - t["calibration_offset_counts"])
            assert off <= 2.0, (cal.name, s["ring"], s["module"], off)


def _noise_n(c: Campaign, sensors: list[dict]) -> float:  # type: ignore[type-arg]
    """Predicted rms of the vehicle sway force from white module noise and quantisation [N]."""
    var = 0.0
    n = c.processing.fourier_modes
    for ring in c.vehicle.rings:
        s = [x for x in sensors if x["ring"] == ring.name]
        sigma_pa = float(
            np.sqrt(
                np.mean(
                    [(x["noise_counts"] ** 2 + 1 / 12) / x["slope_counts_per_pa"] ** 2 for x in s]
                )
            )
        )
        gain = rob.full_fit(ring.gamma, ring.port_separation_rad, n, ring.absolute).noise_gain_b1
        var += (rob.force_gain(ring.radius_m, ring.segment_length_m) * gain * sigma_pa) ** 2
    return math.sqrt(var)


def test_forces_match_the_truth(run: tuple[Path, Campaign]) -> None:
    root, c = run
    seen_failure = False
    for trial in c.trials:
        sm = _summary(root, trial.log)
        f = pd.read_parquet(root / "processed" / "forces" / f"{trial.name}.parquet")
        t = f["t_ns"].to_numpy()
        end = sm.get("disturbance_end_ns") or t[-1]
        window = (t >= sm["disturbance_start_ns"]) & (t <= end)
        total = np.zeros(t.size)
        for ring in c.vehicle.ring_names:
            tr = pd.read_parquet(root / "raw" / "truth" / trial.log.stem / f"{ring}.parquet")
            fy = np.interp(t, tr["t_ns"].to_numpy(), tr["fy_n"].to_numpy())
            total += fy
            ok = window & np.isfinite(f[f"{ring}_fy_n"].to_numpy())
            err = float(np.sqrt(np.mean((f[f"{ring}_fy_n"].to_numpy()[ok] - fy[ok]) ** 2)))
            rms = float(np.sqrt(np.mean(fy[ok] ** 2)))
            bar = 0.10 if sm.get("failures") else 0.08
            assert err / rms <= bar, (trial.name, ring, err / rms)
        seen_failure |= bool(sm.get("failures"))
        ok = window & np.isfinite(f["fy_n"].to_numpy())
        err = float(np.sqrt(np.mean((f["fy_n"].to_numpy()[ok] - total[ok]) ** 2)))
        rms = float(np.sqrt(np.mean(total[ok] ** 2)))
        noise = _noise_n(c, sm["sensors"])
        assert noise < err  # the prediction is not an excuse for any error
        excess = math.sqrt(max(err**2 - noise**2, 0.0)) / rms
        assert excess <= 0.05, (trial.name, err / rms, excess)
        assert err / rms <= 0.08, (trial.name, err / rms)
    assert seen_failure
