"""Coverage statistics (pipeline/physics/coverage.py) against independent constructions."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import brentq
from scipy.stats import norm

from pipeline.physics.coverage import NOMINAL, coverage, rank_histogram, standardised, wilson


@given(st.integers(1, 400).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_endpoints_solve_the_score_equation(kn: tuple[int, int]) -> None:
    """(C2) is the set of p with |k/n - p| <= q sqrt(p (1 - p) / n): its ends found by root
    finding on that equation, not from the closed form."""
    k, n = kn
    q = norm.ppf(0.975)
    phat = k / n

    def g(p: float) -> float:
        return abs(phat - p) - q * math.sqrt(p * (1 - p) / n)

    lo, hi = wilson(k, n)
    want_lo = 0.0 if k == 0 else brentq(g, 1e-15, phat - 1e-12)
    want_hi = 1.0 if k == n else brentq(g, phat + 1e-12, 1 - 1e-15)
    assert math.isclose(lo, want_lo, abs_tol=1e-9)
    assert math.isclose(hi, want_hi, abs_tol=1e-9)


def test_wilson_interval_covers_the_true_share_at_about_95_percent() -> None:
    """Brute force: binomial draws at n = 40, p = 0.9; the interval holds p in 93-97 %."""
    rng = np.random.default_rng(1)
    k = rng.binomial(40, 0.9, 4000)
    inside = [lo <= 0.9 <= hi for lo, hi in (wilson(int(x), 40) for x in k)]
    assert 0.93 <= float(np.mean(inside)) <= 0.97


def test_calibrated_errors_cover_nominally_and_rank_uniformly() -> None:
    rng = np.random.default_rng(2)
    truth = rng.normal(size=20000)
    se = rng.uniform(0.5, 2.0, truth.size)
    est = truth + se * rng.normal(size=truth.size)
    z = standardised(est, truth, se)
    for s in (1, 2):
        k, n = coverage(z, s)
        assert abs(k / n - NOMINAL[s]) < 0.012
    h = rank_histogram(z)
    assert h.sum() == truth.size and np.all(np.abs(h / h.mean() - 1) < 0.08)


def test_understated_errors_give_a_u_shaped_rank_histogram() -> None:
    rng = np.random.default_rng(3)
    z = 2.0 * rng.normal(size=5000)  # errors twice the stated SE
    h = rank_histogram(z)
    assert h[0] > 2 * h[5] and h[-1] > 2 * h[4]
    assert coverage(z, 2)[0] / 5000 < 0.75


def test_nan_and_zero_se_are_left_out() -> None:
    z = standardised([1.0, 2.0, np.nan, 1.0], [0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 1.0, 2.0])
    assert np.isnan(z[1]) and np.isnan(z[2])
    assert coverage(z, 1) == (2, 2)
