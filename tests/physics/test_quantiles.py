"""pipeline.physics.quantiles against scipy.stats."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from pipeline.physics import quantiles as q


@settings(max_examples=60, deadline=None)
@given(p=st.floats(0.001, 0.999), d1=st.integers(1, 200), d2=st.integers(1, 200))
def test_quantiles_equal_scipy_stats(p: float, d1: int, d2: int) -> None:
    np.testing.assert_allclose(q.t_ppf(p, d1), stats.t.ppf(p, d1), rtol=1e-12)
    np.testing.assert_allclose(q.f_ppf(p, d1, d2), stats.f.ppf(p, d1, d2), rtol=1e-12)
    np.testing.assert_allclose(q.norm_cdf(4 * p - 2), stats.norm.cdf(4 * p - 2), rtol=1e-14)
