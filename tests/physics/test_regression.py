"""OLS line fits against numpy.polyfit and scipy.stats.linregress, batched and with NaN masks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from pipeline.physics.regression import fit_line


def test_matches_linregress_and_polyfit() -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(-800, 800, 500)
    y = 2100.0 + 0.6 * x + rng.normal(0, 3.0, x.size)
    f = fit_line(x, y)
    ref = stats.linregress(x, y)
    p = np.polyfit(x, y, 1)
    assert f.slope == pytest.approx(ref.slope, rel=1e-12)
    assert f.intercept == pytest.approx(ref.intercept, rel=1e-12)
    assert f.slope == pytest.approx(p[0], rel=1e-10)
    assert f.intercept == pytest.approx(p[1], rel=1e-10)
    assert f.slope_se == pytest.approx(ref.stderr, rel=1e-9)
    assert f.intercept_se == pytest.approx(ref.intercept_stderr, rel=1e-9)
    assert f.r2 == pytest.approx(ref.rvalue**2, rel=1e-12)
    res = y - np.polyval(p, x)
    assert f.residual_rms == pytest.approx(np.sqrt(np.mean(res**2)), rel=1e-9)
    assert int(f.n) == 500
    assert float(f.x_spread) == pytest.approx(x.max() - x.min())


def test_batch_with_nan_masks_equals_separate_fits() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(0, 100, (4, 3, 200))
    y = 5.0 + np.arange(12).reshape(4, 3, 1) * 0.1 * x + rng.normal(0, 1, x.shape)
    x[rng.random(x.shape) < 0.2] = np.nan
    y[rng.random(y.shape) < 0.2] = np.nan
    f = fit_line(x, y)
    assert f.slope.shape == (4, 3)
    for i in range(4):
        for j in range(3):
            m = np.isfinite(x[i, j]) & np.isfinite(y[i, j])
            ref = stats.linregress(x[i, j][m], y[i, j][m])
            assert f.slope[i, j] == pytest.approx(ref.slope, rel=1e-10, abs=1e-12)
            assert f.intercept[i, j] == pytest.approx(ref.intercept, rel=1e-10)
            assert f.slope_se[i, j] == pytest.approx(ref.stderr, rel=1e-8)
            assert f.n[i, j] == m.sum()


def test_degenerate_inputs_give_nan_not_numbers() -> None:
    f = fit_line([1.0, 1.0, 1.0], [1.0, 2.0, 3.0])  # all x equal
    assert np.isnan(f.slope) and np.isnan(f.intercept) and np.isnan(f.r2)
    g = fit_line([1.0, np.nan], [1.0, 2.0])  # one usable sample
    assert np.isnan(g.slope) and int(g.n) == 1 and float(g.x_spread) == 0.0
    h = fit_line([0.0, 1.0], [0.0, 2.0])  # exact line through two points: no SE
    assert float(h.slope) == pytest.approx(2.0) and np.isnan(h.slope_se)


@settings(max_examples=40, deadline=None)
@given(
    slope=st.floats(-10, 10),
    intercept=st.floats(-1e4, 1e4),
    n=st.integers(3, 60),
    seed=st.integers(0, 2**31 - 1),
)
def test_recovers_exact_lines(slope: float, intercept: float, n: int, seed: int) -> None:
    x = np.random.default_rng(seed).uniform(-100, 100, n)
    f = fit_line(x, intercept + slope * x)
    assert float(f.slope) == pytest.approx(slope, abs=1e-8)
    assert float(f.intercept) == pytest.approx(intercept, abs=1e-6)
    assert float(f.residual_rms) < 1e-6
