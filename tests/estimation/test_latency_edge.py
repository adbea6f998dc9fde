"""The trial clock check (issue 29): an estimate at the edge of its grid is a bound, never a
disagreement; a significant one is."""

from __future__ import annotations

import numpy as np

from pipeline.estimation.latency import LatencyEstimate, disagrees


def _est(offset_s: float, se_s: float, at_edge: bool) -> LatencyEstimate:
    lags = np.linspace(-0.05, 0.11, 41)
    return LatencyEstimate(offset_s, se_s, lags, np.ones(lags.size), 200.0, 1000, 12, at_edge)


def test_an_estimate_at_the_grid_edge_never_disagrees() -> None:
    # issue 29: the calibration's offset minus 80 ms, with an SE of 2e-17 s
    assert not disagrees(_est(-0.0512, 2e-17, True), 0.0288, 0.0017)


def test_only_a_significant_disagreement_is_one() -> None:
    assert disagrees(_est(0.0888, 0.002, False), 0.0288, 0.0017)  # 60 ms, 23 sigma
    assert not disagrees(_est(0.0450, 0.002, False), 0.0288, 0.0017)  # 16 ms: under 40 ms
    assert not disagrees(_est(0.0888, 0.030, False), 0.0288, 0.0017)  # 60 ms, 2 sigma
