"""batch_fit's fast paths (packed mask patterns, contiguous runs) against per-sample lstsq."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.physics import fourier as F

GAMMA = np.pi / 6 * (2 * np.arange(6) + 1)


@pytest.mark.parametrize("k", [1, 3, 6, 9, 25, 70])
def test_mask_patterns_equal_numpy_unique(k: int) -> None:
    rng = np.random.default_rng(k)
    m = rng.random((400, k)) > 0.3
    m[::3] = True
    p1, i1 = np.unique(m, axis=0, return_inverse=True)
    p2, i2 = F.mask_patterns(m)
    assert np.array_equal(p1, p2)
    assert np.array_equal(i1.reshape(-1), i2)


def _reference(dp: np.ndarray, valid: np.ndarray, i: int) -> np.ndarray | None:
    cols = np.flatnonzero(valid[i] & np.isfinite(dp[i]))
    m = F.modes_for(cols.size, 3)
    if cols.size < 3 or m < 1:
        return None
    c = np.linalg.lstsq(F.design_matrix(GAMMA[cols], np.pi / 3, m), dp[i, cols], rcond=None)[0]
    want = np.zeros(6)
    want[:m] = c[:m]
    want[3 : 3 + m] = c[m:]
    return want


@pytest.mark.parametrize("layout", ["scattered", "runs"])
def test_batch_fit_equals_per_sample_lstsq(layout: str) -> None:
    rng = np.random.default_rng(0)
    n = 3000
    dp = rng.normal(0, 10, (n, 6))
    if layout == "scattered":  # many patterns, changing every sample: gather/scatter path
        valid = rng.random((n, 6)) > 0.15
    else:  # few long runs, as in a log: slice path
        valid = np.ones((n, 6), bool)
        valid[1000:2000, 2] = False
        valid[2300:2500, :4] = False
    dp[~valid & (rng.random((n, 6)) > 0.5)] = np.nan  # invalid values must not leak
    f = F.batch_fit(dp, valid, GAMMA, np.pi / 3, 3, mode_rule="count")
    for i in range(0, n, 3):
        want = _reference(dp, valid, i)
        if want is None:
            assert np.isnan(f.coefficients[i]).all()
            assert f.rank[i] == 0 and f.n_modes[i] == 0
        else:
            np.testing.assert_allclose(f.coefficients[i], want, atol=1e-9)
            assert f.n_modes[i] == F.modes_for(int(valid[i].sum()), 3)
    assert (f.n_valid == valid.sum(axis=1)).all()
