"""The campaign health page: validity heat map, clock check, calibration drift."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from matplotlib.figure import Figure

from pipeline.cli import main
from pipeline.config import load_campaign
from pipeline.errors import StageError
from pipeline.io.numbers import over_precise
from pipeline.report.health_page import (
    BIN_S,
    clock_figure,
    clock_table,
    drift_over_campaign,
    read_trial,
    render_health,
    validity_bins,
    validity_figure,
)

NS = 1_000_000_000
T0 = 1_551_434_665 * NS


def _cal(name: str, scale: float, offset_s: float) -> dict[str, object]:
    return {
        "calibration": name,
        "clock_offset_s": offset_s,
        "clock_offset_se_s": 0.004,
        "holds": [{"t_start_ns": T0 - 3600 * NS}],
        "sensors": [
            {
                "ring": ring,
                "module": m,
                "gamma_rad": 2 * math.pi * (m - 1) / 5,
                "slope_counts_per_pa": 0.6 * (scale if ring == "ring1" and m == 2 else 1.0),
            }
            for ring in ("ring1", "ring2")
            for m in range(1, 6)
        ],
    }


def _processed(case: Any) -> Path:
    """PROCESSED with cal-1 and cal-2 JSONs and the two trials' dynamic tables: module 3 of
    ring1 of llff-low-1 fails 4 s into the trial; pid-low-1 has its own clock estimate."""
    proc = case.raw.parent / "processed"
    (proc / "calibration").mkdir(parents=True)
    (proc / "dynamic").mkdir()
    for name, scale, off in (("cal-1", 1.0, 0.036), ("cal-2", 1.03, 0.030)):
        (proc / "calibration" / f"{name}.json").write_text(json.dumps(_cal(name, scale, off)))
    t = T0 + np.arange(0, 10 * NS, NS // 50, dtype=np.int64)  # 10 s at 50 Hz
    for trial in ("pid-low-1", "llff-low-1"):
        rows = []
        for ring in ("ring1", "ring2"):
            for m in range(1, 6):
                valid = np.ones(t.size, dtype=bool)
                if trial == "llff-low-1" and ring == "ring1" and m == 3:
                    valid[t >= T0 + 4 * NS] = False
                rows.append(pd.DataFrame({"t_ns": t, "ring": ring, "module": m, "valid": valid}))
        pd.concat(rows).to_parquet(proc / "dynamic" / f"{trial}.parquet")
        side: dict[str, object] = {"trial": trial, "clock_offset_s": 0.036, "failures": []}
        if trial == "llff-low-1":
            side["failures"] = [
                {
                    "kind": "rail",
                    "ring": "ring1",
                    "module": 3,
                    "t_start_ns": int(T0 + 4 * NS),
                    "t_end_ns": int(t[-1]),
                    "n_samples": 300,
                }
            ]
        else:
            side["clock_offset_trial_rings"] = {
                "ring1": {"offset_s": 0.0727, "se_s": 0.0346, "at_edge": False, "disagrees": False},
                "ring2": {"offset_s": 0.0812, "se_s": 0.002, "at_edge": False, "disagrees": True},
            }
        (proc / "dynamic" / f"{trial}.offsets.json").write_text(json.dumps(side))
    return proc


def test_validity_bins_are_the_valid_fraction_of_each_bin() -> None:
    rng = np.random.default_rng(3)
    t = np.sort(rng.integers(0, 7 * NS, 500)).astype(np.int64)
    valid = rng.random(500) > 0.3
    got = validity_bins(t, valid, 0, 14)
    for k in range(14):  # brute force: every sample in its bin
        sel = (t >= k * BIN_S * NS) & (t < (k + 1) * BIN_S * NS)
        want = valid[sel].mean() if sel.any() else math.nan
        assert got[k] == pytest.approx(want, nan_ok=True)


def test_page_answers_with_the_failure_and_the_clock_check(
    report_case: Callable[[bool], Any], no_unitless_axes: Callable[[Figure], None]
) -> None:
    case = report_case(False)
    proc = _processed(case)
    camp = load_campaign(case.manifest, check_logs=False)
    # the failed trial's stated F_y standard error: 0.3 N before the failure, 0.5 N after;
    # the leave-one-out analysis of the robustness trial (pid-low-1, the first) prices ring1 m3
    (proc / "forces").mkdir()
    t = T0 + np.arange(0, 10 * NS, NS // 50, dtype=np.int64)
    se = np.where(t < T0 + 4 * NS, 0.3, 0.5)
    pd.DataFrame({"t_ns": t, "fy_se_n": se}).to_parquet(proc / "forces" / "llff-low-1.parquet")
    (case.reports / "tables").mkdir(parents=True)
    pd.DataFrame(
        {
            "module": [1, 2, 3, 4, 5],
            "rms_dev_n": [0.1, 0.2, 0.71, 0.2, 0.1],
            "pred_rms_n": [0.1] * 2 + [0.66] + [0.1] * 2,
        }
    ).to_csv(case.reports / "tables" / "robustness_pid-low-1_ring1.csv", index=False)
    page = render_health(camp, proc, case.reports)
    assert "2 trials, 2 calibrations: 1 module failure in llff-low-1" in page
    assert "1 disagrees with their calibration" in page
    assert over_precise(page) == []
    # the failure listed with its times from the trial's start
    assert "<td class='l'>llff-low-1</td><td class=''>ring1</td><td class=''>3</td>" in page
    assert (
        "<td class=''>0.71</td><td class=''>0.66</td><td class=''>0.30</td><td class=''>0.50</td>"
        in page
    )
    trials = [read_trial(proc, t, "cal-1") for t in ("pid-low-1", "llff-low-1")]
    v = trials[1].validity["ring1"]
    assert v.shape == (5, 20)
    assert np.all(v[2, :8] == 1.0) and np.all(v[2, 8:] == 0.0) and np.all(v[[0, 1, 3, 4]] == 1)
    cals = {"cal-1": _cal("cal-1", 1.0, 0.036)}
    tab = clock_table(trials, cals)
    pid1 = tab[(tab["trial"] == "pid-low-1") & (tab["ring"] == "ring1")].iloc[0]
    assert pid1["trial_offset_ms"] == pytest.approx(72.7)
    assert pid1["calibration_offset_ms"] == pytest.approx(36.0)
    assert pid1["difference_in_se"] == pytest.approx((72.7 - 36.0) / math.hypot(34.6, 4.0))
    assert pid1["check"] == "agrees"
    words = tab.set_index(["trial", "ring"])["check"]
    assert words[("pid-low-1", "ring2")] == "disagrees with the calibration"
    assert words[("llff-low-1", "ring1")].startswith("not estimated")
    drift = drift_over_campaign(
        camp, {n: _cal(n, s, 0.03) for n, s in (("cal-1", 1), ("cal-2", 1.03))}
    )
    assert drift is not None
    d = drift[1].set_index(["calibration", "ring", "module"])["slope_pct"]
    assert d[("cal-2", "ring1", 2)] == pytest.approx(3.0) and d[("cal-2", "ring2", 2)] == 0
    for fig in (validity_figure(trials, "ring1"), clock_figure(tab), drift[0]):
        try:
            no_unitless_axes(fig)
        finally:
            plt.close(fig)


def test_command_writes_the_page_and_a_missing_table_is_one_line(
    report_case: Callable[[bool], Any],
) -> None:
    case = report_case(False)
    proc = _processed(case)
    args = ["health", "--campaign", str(case.manifest), "--processed", str(proc)]
    r = CliRunner().invoke(main, [*args, "--reports", str(case.reports)])
    assert r.exit_code == 0, r.output
    assert (case.reports / "health.html").read_text(encoding="utf-8").startswith("<!DOCTYPE")
    (proc / "dynamic" / "pid-low-1.parquet").unlink()
    r = CliRunner().invoke(main, [*args, "--reports", str(case.reports)])
    assert r.exit_code != 0
    assert "pid-low-1.parquet: cannot read the dynamic table" in r.output
    assert "Traceback" not in r.output
    with pytest.raises(StageError, match="pid-low-1.parquet"):
        read_trial(proc, "pid-low-1", "cal-1")
