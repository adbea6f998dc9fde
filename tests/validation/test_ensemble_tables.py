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


def test_a_width_not_identified_states_the_root_mean_square_the_forces_use() -> None:
    # U5''': compensated as 0, the missed width N(c, se^2) on w >= 0 with c = B - 2 se; the
    # row's stated error is sqrt(E[w^2]), the width term's (4 width_floor_var)
    import math

    from pipeline.estimation.uncertainty import width_floor_var
    from pipeline.physics.width_prior import truncated_moments
    from pipeline.validation.ensemble import width_row

    missed = {
        "hysteresis_width_status": "not identified",
        "hysteresis_width_pa": 0.0,
        "hysteresis_width_se_pa": 1.5,
        "hysteresis_width_bound_pa": 3.5,
    }
    w, se = width_row(missed)
    assert w == 0.0
    assert math.isclose(se, math.sqrt(truncated_moments(0.5, 1.5)[1]))
    assert math.isclose(se**2, 4 * width_floor_var(0.0, 1.5, 3.5))
    assert se < 3.5 / 2  # below the bound's half, the stated sigma before
    found = {
        "hysteresis_width_status": "identified",
        "hysteresis_width_pa": 22.0,
        "hysteresis_width_se_pa": 2.0,
        "hysteresis_width_bound_pa": None,
    }
    assert width_row(found) == (22.0, 2.0)
