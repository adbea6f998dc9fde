"""The calibration verdict's cost rule: a drift needs a look only when it costs newtons."""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from typing import Any

import pytest
from matplotlib.figure import Figure

from pipeline.report.calibration_compare import comparison_figure
from pipeline.report.calibration_cost import slope_cost_n
from pipeline.report.calibration_page import (
    COST_LOOK_N,
    costed_drift,
    drift_needs_look,
    drift_sentence,
    drift_words,
    module_verdicts,
    overall_status,
    trust_line,
)

R, SEG = 0.1, 0.5  # ring radius and segment length [m]


def _doc(name: str, slopes: list[float], offsets: list[float]) -> dict[str, Any]:
    return {
        "calibration": name,
        "sensors": [
            {
                "ring": "ring1",
                "module": k + 1,
                "gamma_rad": 2 * math.pi * k / len(slopes),
                "slope_counts_per_pa": a,
                "slope_se_counts_per_pa": 1e-4,
                "offset_counts": b,
                "offset_se_counts": 0.1,
                "r2": 0.999,
                "status": "ok",
            }
            for k, (a, b) in enumerate(zip(slopes, offsets, strict=True))
        ],
    }


# module 1: slope +3 %; module 2: offset +25 counts only; module 3: unchanged
BEFORE = _doc("cal-1", [0.60, 0.60, 0.60], [2000.0, 2000.0, 2000.0])
NOW = _doc("cal-2", [0.618, 0.60, 0.60], [2000.0, 2025.0, 2000.0])


def _pressure_for(cost_n: float) -> float:
    """The RMS pressure [Pa] at which module 1's +3 % slope drift costs ``cost_n``."""
    return cost_n / slope_cost_n(0.03, 1.0, R, SEG)


def _verdicts(p1_pa: float | None) -> dict[tuple[str, int], str]:
    cost = None
    if p1_pa is not None:
        pressures = {("ring1", 1): p1_pa, ("ring1", 2): 500.0, ("ring1", 3): 500.0}
        cost = (pressures, {"ring1": (R, SEG)})
    return module_verdicts(NOW, costed_drift(NOW, BEFORE, cost))


def test_both_drifts_are_beyond_the_review_limits() -> None:
    d = costed_drift(NOW, BEFORE, None)
    assert d is not None
    assert d["status"].tolist() == ["flagged", "flagged", "ok"]
    assert d["slope_beyond"].tolist() == [True, False, False]


def test_a_cheap_slope_drift_is_fine_and_a_costly_one_needs_a_look() -> None:
    assert _verdicts(_pressure_for(0.5 * COST_LOOK_N))[("ring1", 1)] == "ok"
    assert _verdicts(_pressure_for(0.999 * COST_LOOK_N))[("ring1", 1)] == "ok"
    assert _verdicts(_pressure_for(1.001 * COST_LOOK_N))[("ring1", 1)] == "flagged"
    assert _verdicts(_pressure_for(10 * COST_LOOK_N))[("ring1", 1)] == "flagged"


def test_a_slope_drift_of_unknown_cost_needs_a_look() -> None:
    assert _verdicts(None)[("ring1", 1)] == "flagged"  # no trials served, no geometry
    assert _verdicts(math.nan)[("ring1", 1)] == "flagged"  # no pressure known for the module


def test_an_offset_drift_costs_nothing_and_never_needs_a_look() -> None:
    # module 2's offset moved by 25 counts (beyond the 10-count limit): 0 N, fine, whatever
    # its pressure, and also when no cost is known at all
    for p in (None, 1.0, 1e6):
        assert _verdicts(p)[("ring1", 2)] == "ok"
    assert _verdicts(None)[("ring1", 3)] == "ok"


def test_banner_words_and_status_follow_the_rule() -> None:
    cheap = (
        {("ring1", 1): _pressure_for(0.5 * COST_LOOK_N), ("ring1", 2): 50.0, ("ring1", 3): 50.0},
        {"ring1": (R, SEG)},
    )
    d = costed_drift(NOW, BEFORE, cheap)
    assert d is not None
    assert drift_needs_look(d).tolist() == [False, False, False]
    assert overall_status(NOW, d) == "ok"
    assert trust_line(NOW, d).startswith("Yes")
    assert drift_words(d) == [
        f"beyond limits, costs < {COST_LOOK_N:g} N",
        "offset beyond limits: costs 0 N",
        "within limits",
    ]
    assert "2 modules drifted</b>" in drift_sentence(d) and "0 of them need a look" in (
        drift_sentence(d)
    )
    costly = costed_drift(NOW, BEFORE, None)
    assert costly is not None
    assert overall_status(NOW, costly) == "flagged"
    assert drift_words(costly)[0] == "beyond limits: needs a look"
    assert "1 of them needs a look" in drift_sentence(costly)
    assert trust_line(NOW, costly).startswith("Not before a look: 1 module needs a look")


@pytest.mark.parametrize("threshold_multiple", [0.1, 0.9, 1.1, 3.0])
def test_the_rule_is_a_threshold_on_the_stated_cost(threshold_multiple: float) -> None:
    d = costed_drift(
        NOW,
        BEFORE,
        ({("ring1", 1): _pressure_for(threshold_multiple * COST_LOOK_N)}, {"ring1": (R, SEG)}),
    )
    assert d is not None
    assert d["slope_cost_n"].iloc[0] == pytest.approx(threshold_multiple * COST_LOOK_N)
    assert bool(drift_needs_look(d)[0]) is (threshold_multiple >= 1.0)


def test_previous_calibration_is_drawn_beside_with_units(
    no_unitless_axes: Callable[[Figure], None],
) -> None:
    import matplotlib.pyplot as plt
    import numpy as np

    now = copy.deepcopy(NOW) | {"clock_offset_s": 0.036, "clock_offset_se_s": 0.004}
    before = {**BEFORE, "clock_offset_s": 0.030}
    for s in now["sensors"]:
        s |= {"hysteresis_width_pa": 20.0, "hysteresis_width_se_pa": 2.0}
    now["sensors"][2] |= {"hysteresis_width_status": "not identified"}
    now["sensors"][2] |= {"hysteresis_width_bound_pa": 9.0}
    lag = np.linspace(0.0, 0.08, 9)
    curve = (lag, (lag - 0.036) ** 2 + 1.0, "residual_rms_counts")
    fig = comparison_figure(now, before, (curve, None))
    try:
        no_unitless_axes(fig)
        slope_ax = fig.get_axes()[0]
        # the previous calibration's dots (hollow) and this one's (filled), one per module
        ys = sorted(
            round(float(y), 4)
            for c in slope_ax.lines
            for y in np.asarray(c.get_ydata(), dtype=float)
            if c.get_marker() == "o"
        )
        assert ys == sorted([0.6, 0.6, 0.6, 0.618, 0.6, 0.6])
        width_ax = fig.get_axes()[2]
        bounds = [ln for ln in width_ax.lines if ln.get_marker() == "v"]
        assert len(bounds) == 1 and list(bounds[0].get_ydata()) == [9.0]
        assert len(fig.get_axes()) == 4  # three coefficient panels and the lag curves
    finally:
        plt.close(fig)
