"""The ensemble's coverage tables (pipeline/validation/ensemble.py) on known standardised errors."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.physics.coverage import wilson
from pipeline.validation.ensemble import coverage_table, ranks_table


def test_pooled_and_binned_coverage_follow_the_errors() -> None:
    rng = np.random.default_rng(0)
    rows = []
    for seed in range(9):
        scale = 1.0 if seed < 6 else 3.0  # three members understate their SEs threefold
        for z in scale * rng.normal(size=200):
            rows.append({"seed": seed, "quantity": "slope", "z": z, "noise": float(seed)})
    z = pd.DataFrame(rows)
    table = coverage_table(z, ["noise"])
    pooled = table[(table["quantity"] == "slope") & (table["parameter"] == "pooled")].iloc[0]
    k = int(np.sum(np.abs(z["z"]) <= 2))
    assert pooled["n"] == 1800 and pooled["cover2"] == k / 1800
    assert (pooled["lo2"], pooled["hi2"]) == wilson(k, 1800)
    bins = table[(table["quantity"] == "slope") & (table["parameter"] == "noise")]
    assert len(bins) == 3  # terciles below 30 members
    worst = bins.sort_values("cover2").iloc[0]
    assert worst["bin"].startswith("6") and worst["cover2"] < 0.6  # the understated third
    assert bins.sort_values("cover2").iloc[-1]["cover2"] > 0.9
    ranks = ranks_table(z)
    u = [c for c in ranks.columns if c.startswith("u")]
    assert ranks.loc[ranks["quantity"] == "slope", u].to_numpy().sum() == 1800
