"""A width not identified as N(c, se^2) truncated to w >= 0 (U5''', docs/dynamic-forces.md 2.2):
its closed-form moments against brute-force numerical integration, and the width the noise
hides."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from pipeline.physics.width_prior import (
    HIDDEN_PER_NOISE_SQ,
    hidden_width,
    mills_ratio,
    truncated_moments,
)


def _brute(c: float, se: float) -> tuple[float, float]:
    """E[w], E[w^2] of the density exp(-(w - c)^2 / 2 se^2) on w >= 0, by quadrature of the
    unnormalised density over [0, c + 12 se] (beyond it the density is below e^-72)."""
    hi = max(c, 0.0) + 12.0 * se
    pts = [max(c, 0.0)] if c > 0 else None
    f0 = quad(lambda w: math.exp(-0.5 * ((w - c) / se) ** 2), 0.0, hi, points=pts, limit=200)[0]
    f1 = quad(lambda w: w * math.exp(-0.5 * ((w - c) / se) ** 2), 0.0, hi, points=pts, limit=200)
    f2 = quad(lambda w: w * w * math.exp(-0.5 * ((w - c) / se) ** 2), 0.0, hi, points=pts)
    return f1[0] / f0, f2[0] / f0


@settings(max_examples=150, deadline=None)
@given(
    st.floats(min_value=-8.0, max_value=60.0),
    st.floats(min_value=0.05, max_value=20.0),
)
def test_truncated_moments_match_numerical_integration(c: float, se: float) -> None:
    # centres from 8 SE below 0 (the density's mass piled at 0) to far above it
    c = c * se if c < 0 else c
    mean, mean_sq = truncated_moments(c, se)
    b_mean, b_sq = _brute(c, se)
    assert math.isclose(mean, b_mean, rel_tol=1e-6, abs_tol=1e-9 * se), (mean, b_mean)
    assert math.isclose(mean_sq, b_sq, rel_tol=1e-6, abs_tol=1e-9 * se * se), (mean_sq, b_sq)
    assert mean_sq >= mean * mean - 1e-9 * se * se  # a variance is never negative


def test_truncated_moments_at_the_edges() -> None:
    # at c = 0 the half-normal: E[w] = se sqrt(2 / pi), E[w^2] = se^2
    mean, mean_sq = truncated_moments(0.0, 1.5)
    assert math.isclose(mean, 1.5 * math.sqrt(2 / math.pi)) and math.isclose(mean_sq, 2.25)
    # far above 0 the normal itself
    mean, mean_sq = truncated_moments(50.0, 2.0)
    assert math.isclose(mean, 50.0, rel_tol=1e-12) and math.isclose(mean_sq, 2504.0)
    # no SE: the point max(c, 0)
    assert truncated_moments(3.0, 0.0) == (3.0, 9.0)
    assert truncated_moments(-3.0, math.nan) == (0.0, 0.0)
    # the Mills ratio stays finite where 1 - Phi underflows; -> alpha for large alpha
    assert math.isclose(mills_ratio(40.0), 40.0, rel_tol=1e-3)
    assert math.isclose(mills_ratio(0.0), math.sqrt(2 / math.pi))


def test_hidden_width_is_quadratic_in_the_noise_in_counts() -> None:
    # 2 counts of noise at 1.9 counts/Pa hides 0.12 * 4 counts = 0.253 Pa; no noise hides none
    got = hidden_width(np.array([2.0, 0.0, np.nan]), np.array([1.9, -1.9, 1.9]))
    assert np.allclose(got, [HIDDEN_PER_NOISE_SQ * 4.0 / 1.9, 0.0, 0.0])
