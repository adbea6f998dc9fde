"""The calibration verdict's cost in newtons (pipeline/report/calibration_cost.py)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.report.calibration_cost import drift_costs, slope_cost_n, typical_pressures


def test_slope_cost_is_error_times_pressure_times_area() -> None:
    # -2.64 % on a module with 40 Pa RMS, ring of R = 0.1 m over l = 0.56 m: 0.112 m^2
    assert slope_cost_n(-0.0264, 40.0, 0.1, 0.56) == pytest.approx(0.0264 * 40 * 0.112)
    assert slope_cost_n(0.0, 40.0, 0.1, 0.56) == 0.0


def test_cost_is_the_force_of_the_error_on_one_side_by_integration() -> None:
    """The sway force on a segment from a pressure error e(gamma) is l R int e sin(gamma)
    d gamma (brute-force quadrature here). An error of size dp on the starboard half gives
    exactly dp 2 R l, the cost; any error between 0 and dp, however spread, gives no more."""
    r, seg, eps, p = 0.1, 0.56, 0.03, 40.0
    dp = eps * p
    g = np.linspace(0, 2 * np.pi, 200_001)
    half = np.where(np.sin(g) > 0, dp, 0.0)
    fy = seg * r * np.trapezoid(half * np.sin(g), g)
    assert fy == pytest.approx(slope_cost_n(eps, p, r, seg), rel=1e-6)
    rng = np.random.default_rng(1)
    for _ in range(50):
        e = dp * rng.random(g.size)
        assert abs(seg * r * np.trapezoid(e * np.sin(g), g)) <= slope_cost_n(eps, p, r, seg)


def test_typical_pressures_are_the_rms_of_valid_samples(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    (tmp_path / "dynamic").mkdir()
    x = rng.normal(0, 30, 400)
    valid = rng.random(400) > 0.1
    pd.DataFrame(
        {
            "ring": ["ring1"] * 400,
            "module": np.repeat([1, 2], 200),
            "dynamic_dp_pa": x,
            "valid": valid,
        }
    ).to_parquet(tmp_path / "dynamic" / "t1.parquet")
    got = typical_pressures(tmp_path, ["t1", "absent"])
    for m in (1, 2):
        sel = slice((m - 1) * 200, m * 200)
        want = math.sqrt(np.mean(x[sel][valid[sel]] ** 2))
        assert got[("ring1", m)] == pytest.approx(want)


def test_drift_costs_per_row() -> None:
    drift = pd.DataFrame(
        {"ring": ["ring1", "ring2"], "sensor": [1, 3], "slope_change_pct": [-2.0, 0.5]}
    )
    costs = drift_costs(drift, {("ring1", 1): 50.0}, {"ring1": (0.1, 0.5), "ring2": (0.1, 0.5)})
    assert costs[0] == pytest.approx(0.02 * 50 * 0.1)
    assert math.isnan(costs[1])  # no pressure known for ring2 sensor 3
