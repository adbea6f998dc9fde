"""`make all` on the absolute-sensor example campaign (``llpipe synth --sensors absolute``).

The same chain and the same bars as tests/test_end_to_end.py (calibration slope within 0.5 %
and offset within 2 counts of the truth; vehicle force within 5 % NRMSE, ring forces within
8 %, 10 % after a failure), on the whole error. The MS5837-02BA modules' white noise (2.8 Pa rms
at OSR 2048, pipeline/data/absolute_sensor.toml) would give about 0.4 N rms of vehicle-force
noise at 200 Hz; the campaign's manifest low-passes the dynamic pressure at 10 Hz
(``processing.lowpass_hz``, docs/synth.md "Absolute-sensor campaign").

The campaign is ``--duration-scale 0.2 --repeats 1 --clean --sensors absolute`` (both
calibrations and one trial of each kind, 9 logs; every bar is per trial or per module, so the
repeats of the default campaign only repeated the claims), the one the absolute replays of
tests/online/test_replay.py read: built once for both (tests/shared_fixtures.py).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from shared_fixtures import ABSOLUTE_CLEAN, ABSOLUTE_CLEAN_ARGS, shared_campaign
from test_end_to_end import LLPIPE, REQUIRED_IDS, false_alarms

from pipeline.config import Campaign, load_campaign

#: the campaign's xdist group: one worker builds it for this file and for the absolute
#: replays of tests/online/test_replay.py (tests/shared_fixtures.py)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group(ABSOLUTE_CLEAN)]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Campaign]:
    if not LLPIPE.exists():
        pytest.skip("needs the project's .venv (make install)")
    root = shared_campaign(tmp_path_factory, ABSOLUTE_CLEAN, ABSOLUTE_CLEAN_ARGS, "all")
    return root, load_campaign(root / "raw" / "campaign.toml")


def _summary(root: Path, log: Path) -> dict:  # type: ignore[type-arg]
    return json.loads((root / "raw" / "truth" / log.stem / "summary.json").read_text())


def test_the_campaign_is_absolute(run: tuple[Path, Campaign]) -> None:
    root, c = run
    assert all(r.absolute for r in c.vehicle.rings)
    assert c.processing.lowpass_hz == 10.0
    side = json.loads(
        (root / "processed" / "dynamic" / f"{c.trials[0].name}.offsets.json").read_text()
    )
    assert side["lowpass_hz"] == 10.0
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
        assert err / rms <= 0.05, (trial.name, err / rms)
    assert seen_failure


def test_no_false_clock_or_monitor_warning(run: tuple[Path, Campaign]) -> None:
    """The clean absolute campaign (one clock, the field's a_0 fitted by the a_0 column): no
    clock disagreement on any trial or ring and no model-violation flag (the trial clock
    check searches an absolute ring with its ring mean out, docs/dynamic-forces.md)."""
    root, c = run
    assert false_alarms(root / "processed", c) == []
