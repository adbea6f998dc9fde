"""The calibration's profile search moves its grid to a minimum on its edge (L7, issue 23):
ensemble member 17's coarse estimate, 87 ms late on 60-190 Pa loops, left the truth outside
the -+80 ms grid, the minimum on its first lag and the jackknife's SE at the step / sqrt(12)
floor (z = 12.7)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_latency import _rotating_log

from pipeline.estimation import latency

TRUE_S = 0.037


#: six blocks of 10 s, as a calibration's hold midpoints split its rotations [ns]
EDGES = np.arange(10.0, 59.0, 10.0) * 1e9


def _search(
    centre_s: float, true_s: float = TRUE_S
) -> tuple[latency.ProfileSearch, latency.RingCounts]:
    _, v, t_p, g_pose, _, rc = _rotating_log(true_s, 2, seed=4)
    search = latency.ProfileSearch([rc], t_p, g_pose, v, 1.0, None, EDGES, 100.0, centre_s)
    return search, rc


def test_a_minimum_on_the_grid_edge_moves_the_grid_until_it_is_inside() -> None:
    # the coarse estimate 163 ms late: the first grid (83 ... 243 ms) misses the truth
    search, rc = _search(TRUE_S + 0.163)
    _, v, t_p, g_pose, _, _ = _rotating_log(TRUE_S, 2, seed=4)
    first = latency.estimate_offset([rc], t_p, g_pose, v, 1.0, search.grid.copy(), edges_ns=EDGES)
    # the old form: a bound on the edge, every deleted block's too, SE the grid floor
    assert first.at_edge
    assert first.offset_s - TRUE_S > 0.04
    assert first.se_s == pytest.approx(latency.PROFILE_STEP_S / math.sqrt(12.0), rel=1e-12)
    est = search([rc])
    assert search.moves == 2
    assert not est.at_edge
    assert abs(est.offset_s - TRUE_S) < 0.002
    # the jackknife's own SE, not the floor, and it covers the error
    assert est.se_s != pytest.approx(latency.PROFILE_STEP_S / math.sqrt(12.0), rel=1e-6)
    assert abs(est.offset_s - TRUE_S) < 3 * est.se_s < 0.005
    # the moved grid is on the first one's lattice and stays for later searches
    steps = (search.grid - first.lag_s[0]) / latency.PROFILE_STEP_S
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    again = search([rc])
    assert search.moves == 2 and again.offset_s == est.offset_s


def test_a_minimum_left_on_an_edge_states_a_bound_not_the_grid_floor(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(latency, "PROFILE_MOVES", 0)
    search, rc = _search(TRUE_S + 0.163)
    est = search([rc])
    assert est.at_edge and search.moves == 0
    half = 0.5 * (latency.PROFILE_RANGE_S[1] - latency.PROFILE_RANGE_S[0])
    se = search.bounded_se(est, est.se_s)
    assert se >= half
    assert abs(est.offset_s - TRUE_S) < 2 * se
    # an estimate inside the grid keeps its jackknife SE
    inside, rc = _search(TRUE_S + 0.01)
    est = inside([rc])
    assert not est.at_edge and inside.bounded_se(est, est.se_s) == est.se_s


def test_the_grid_stops_at_the_coarse_search_range() -> None:
    # a truth of 300 ms, 20 ms past the first grid's edge: the centre goes to +MAX_LAG_S,
    # not to the edge (280 ms), and the truth is found on that grid
    search, rc = _search(0.2, true_s=0.3)
    est = search([rc])
    assert search.moves == 1
    assert search.centre_s == pytest.approx(latency.MAX_LAG_S, abs=1e-12)
    assert not est.at_edge and abs(est.offset_s - 0.3) < 0.002
