"""Moment-sum line fits at many lags (pipeline.physics.lagged_regression) against one
least-squares line per lag and module, residuals summed per block."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics.lagged_regression import MIN_SAMPLES, block_rss


def _naive(x, y, use, blocks, n_b):  # type: ignore[no-untyped-def]
    """One lag: per module np.polyfit over the used samples, squared residuals per block."""
    out = np.zeros(n_b)
    for k in range(x.shape[1]):
        u = use[:, k]
        if u.sum() < MIN_SAMPLES:
            continue
        if np.ptp(x[u, k]) == 0:
            e = y[u, k] - y[u, k].mean()
        else:
            s, o = np.polyfit(x[u, k], y[u, k], 1)
            e = y[u, k] - o - s * x[u, k]
        out += np.bincount(blocks[u], weights=e * e, minlength=n_b)
    return out


def _case(seed: int, n_l: int, n_t: int, n_k: int, n_f: int, n_b: int):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    f = rng.normal(size=(n_l, n_t, n_f)) + rng.normal(size=n_f) * 5.0
    a = rng.normal(size=(n_k, n_f)) * 300.0
    ok = rng.random((n_l, n_t)) > 0.05
    usable = rng.random((n_t, n_k)) > 0.03
    # counts of a large offset (as ADC counts are) driven by the lag-0 reading, plus noise
    y = 2.0e6 + 40.0 * (f[0] @ a.T) + rng.normal(size=(n_t, n_k)) * 3.0
    y[~usable] = np.nan
    blocks = rng.integers(0, n_b, n_t)  # not sorted: the function must not assume it
    return f, ok, a, y, usable, blocks


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n_l=st.integers(1, 5),
    n_t=st.integers(5, 400),
    n_k=st.integers(1, 6),
    n_f=st.integers(1, 4),
    n_b=st.integers(1, 7),
)
def test_block_rss_equals_a_least_squares_line_per_lag_and_module(
    seed: int, n_l: int, n_t: int, n_k: int, n_f: int, n_b: int
) -> None:
    f, ok, a, y, usable, blocks = _case(seed, n_l, n_t, n_k, n_f, n_b)
    rss, n_used, _ = block_rss(f, ok, a, y, usable, blocks, n_b)
    assert rss.shape == (n_l, n_b)
    for j in range(n_l):
        use = usable & ok[j][:, None]
        x = f[j] @ a.T
        want = _naive(x, y, use, blocks, n_b)
        # sums of squares cancel: exact to float precision of the counts' own variance
        yc = np.where(use, y - np.nanmean(np.where(use, y, np.nan), axis=0), 0.0)
        np.testing.assert_allclose(rss[j], want, rtol=1e-7, atol=1e-11 * float(np.sum(yc**2)))
        assert n_used[j] == use.sum()


def test_a_module_with_too_few_samples_at_a_lag_adds_nothing_and_nan_features_are_left_out() -> (
    None
):
    f, ok, a, y, usable, blocks = _case(3, 3, 300, 4, 2, 5)
    ok[1, 2:] = False  # lag 1 keeps 2 samples: below MIN_SAMPLES for every module
    f[2, :10, 0] = np.nan  # lag 2: the first 10 samples have no valid features
    rss, n_used, _ = block_rss(f, ok, a, y, usable, blocks, 5)
    assert np.all(rss[1] == 0.0)
    use2 = usable & (ok[2] & np.isfinite(f[2]).all(axis=1))[:, None]
    x2 = np.nan_to_num(f[2]) @ a.T
    np.testing.assert_allclose(rss[2], _naive(x2, y, use2, blocks, 5), rtol=1e-7)
    assert n_used[2] == use2.sum()


def test_the_minimum_over_lags_is_the_true_lag() -> None:
    """A reading delayed by 3 grid steps: the RSS is smallest at that lag and grows away."""
    rng = np.random.default_rng(5)
    t = np.arange(2000) * 0.01
    g = np.sin(2 * np.pi * 0.3 * t)
    lags = np.arange(-6, 7)
    f = np.stack([np.roll(g, int(k))[:, None] for k in lags])  # g at t - lag
    a = np.array([[500.0], [-300.0]])
    y = 1.0e4 + 2.0 * (np.roll(g, 3)[:, None] @ a.T) + rng.normal(size=(2000, 2))
    ok = np.ones((lags.size, 2000), bool)
    ok[:, :20] = ok[:, -20:] = False  # the wrapped ends
    rss, n, _ = block_rss(f, ok, a, y, np.ones_like(y, bool), np.zeros(2000, np.int64), 1)
    per = rss[:, 0] / n
    assert lags[int(np.argmin(per))] == 3
    assert np.all(np.diff(per[: int(np.argmin(per)) + 1]) < 0)


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), n_f=st.integers(1, 3), n_b=st.integers(1, 5))
def test_block_rss_with_the_feature_moments_of_another_call_is_the_same_bit_for_bit(
    seed: int, n_f: int, n_b: int
) -> None:
    f, ok, a, y, usable, blocks = _case(seed, 4, 300, 3, n_f, n_b)
    first = block_rss(f, ok, a, y, usable, blocks, n_b)
    y2 = y + np.random.default_rng(seed + 1).normal(size=y.shape) * 50.0  # other counts
    fresh = block_rss(f, ok, a, y2, usable, blocks, n_b)
    reused = block_rss(f, ok, a, y2, usable, blocks, n_b, first[2])
    for g, w in zip(reused, fresh, strict=True):
        if isinstance(g, np.ndarray):
            assert np.array_equal(g, w)
