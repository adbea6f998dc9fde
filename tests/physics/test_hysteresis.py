"""The play model (H1)-(H4) of pipeline.physics.hysteresis against independent constructions."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics import hysteresis as hy


def _play_by_definition(x: np.ndarray, r: float) -> np.ndarray:
    """Backlash by its mechanical definition: the output moves only when pushed by x -+ r."""
    p = float(x[0])
    out = []
    for v in x:
        if v - p > r:
            p = v - r
        elif p - v > r:
            p = v + r
        out.append(p)
    return np.array(out)


@given(
    st.lists(st.floats(-500, 500), min_size=2, max_size=200),
    st.floats(0.1, 100.0),
)
@settings(max_examples=60, deadline=None)
def test_play_matches_its_definition(xs: list[float], r: float) -> None:
    x = np.array(xs)
    np.testing.assert_allclose(hy.play(x, r), _play_by_definition(x, r), atol=1e-9)


@given(st.integers(0, 2**32 - 1), st.floats(0.05, 0.9))
@settings(max_examples=40, deadline=None)
def test_compensation_inverts_the_reading(seed: int, weight: float) -> None:
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.normal(0, 8, (400, 3)), axis=0) + 40.0  # constant shift: must pass
    w = np.array([5.0, 20.0, 60.0])
    m = hy.reading(x, w, weight)
    np.testing.assert_allclose(hy.compensate(m, w, weight), x, atol=1e-8)


def test_loop_width_is_the_rising_minus_falling_gap() -> None:
    """(H3): a slow triangle sweep; the two branches differ by w = 2 b r at mid-range."""
    up = np.linspace(-300, 300, 3001)
    x = np.concatenate([up, up[::-1], up])
    w, b = 34.0, 0.5
    m = hy.reading(x, w, b)
    n = up.size
    rising = m[2 * n : 3 * n]
    falling = m[n : 2 * n][::-1]
    mid = np.abs(up) < 100
    np.testing.assert_allclose((falling - rising)[mid], w, atol=1e-9)
    # engaged branches lag the input by b r = w / 2 and have slope one
    np.testing.assert_allclose((up - rising)[mid], w / 2, atol=1e-9)


def test_reading_starts_relaxed_and_nan_keeps_state() -> None:
    x = np.array([[10.0], [np.nan], [10.0], [100.0]])
    m = hy.reading(x, 20.0, 0.5)
    assert m[0, 0] == 10.0 and np.isnan(m[1, 0]) and m[2, 0] == 10.0
    assert m[3, 0] == 100.0 - 10.0  # engaged: lags by b r = 10


def test_the_simulator_and_the_pipeline_share_one_model() -> None:
    """The example campaign's modules use the weight the compensation assumes."""
    from pipeline.sim.imperfections import load_imperfections

    assert load_imperfections().play_weight == hy.PLAY_WEIGHT


def test_chunked_play_equals_the_sample_by_sample_recursion_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    for trial in range(60):
        n_t, n_k = int(rng.integers(1, 300)), int(rng.integers(1, 5))
        x = np.cumsum(rng.normal(size=(n_t, n_k)), axis=0) * rng.uniform(0.1, 10.0)
        x[rng.random((n_t, n_k)) < 0.1] = np.nan
        r = rng.uniform(0.0, 5.0, n_k)
        p0 = rng.normal(size=n_k)
        ref = hy._play_loop(p0.copy(), x - r, x + r)
        ref[~np.isfinite(x)] = np.nan
        assert np.array_equal(hy.play(x, r, p0), ref, equal_nan=True), trial


def test_compensate_widths_equals_compensate_per_width() -> None:
    rng = np.random.default_rng(5)
    m = np.cumsum(rng.normal(size=500)) * 20.0
    widths = np.array([0.0, 5.0, 40.0])
    got = hy.compensate_widths(m, widths, 0.5, 9)
    for j, w in enumerate(widths):
        np.testing.assert_allclose(got[:, j], hy.compensate(m, w, 0.5, 9), rtol=1e-12, atol=1e-9)


def test_compensate_widths_of_several_readings_equals_one_reading_at_a_time() -> None:
    rng = np.random.default_rng(6)
    m = np.cumsum(rng.normal(size=(700, 4)), axis=0) * 20.0
    m[100:130, 2] = np.nan  # a gap in one reading
    widths = rng.uniform(0.0, 60.0, (4, 5))
    got = hy.compensate_widths(m, widths, 0.5, 9)
    assert got.shape == (700, 4, 5)
    for k in range(4):
        np.testing.assert_allclose(
            got[:, k, :], hy.compensate_widths(m[:, k], widths[k], 0.5, 9), rtol=1e-12, atol=1e-9
        )


def _repeated_play(x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """play_widths' plain construction: every column repeated once per half-width."""
    return hy.play(np.repeat(x, r.shape[1], axis=1), r.reshape(-1)).reshape(-1, *r.shape)


@given(st.integers(0, 2**32 - 1), st.integers(1, 9), st.sampled_from([2, 40, 65_536]))
@settings(max_examples=40, deadline=None)
def test_play_widths_equals_play_of_the_repeated_columns_bit_for_bit(
    seed: int, n_w: int, block_values: int
) -> None:
    """Inputs of different lengths, gaps, a rows subset out of time order, any block size."""
    rng = np.random.default_rng(seed)
    xs, rs, rows = [], [], []
    for _ in range(int(rng.integers(1, 4))):
        n_t, n_k = int(rng.integers(1, 120)), int(rng.integers(1, 5))
        x = np.cumsum(rng.normal(size=(n_t, n_k)), axis=0) * 10.0
        x[rng.random((n_t, n_k)) < 0.1] = np.nan
        x[:, rng.random(n_k) < 0.15] = np.nan  # a column without any reading
        xs.append(x)
        rs.append(rng.uniform(0.0, 8.0, (n_k, n_w)))
        rows.append(rng.permutation(n_t)[: int(rng.integers(0, n_t + 1))])
    old = hy.PLAY_BLOCK_VALUES
    try:
        hy.PLAY_BLOCK_VALUES = block_values
        got = hy.play_widths(xs, rs, rows)
        whole = hy.play_widths(xs, rs)
    finally:
        hy.PLAY_BLOCK_VALUES = old
    for x, r, s, g, w in zip(xs, rs, rows, got, whole, strict=True):
        want = _repeated_play(x, r)
        assert np.array_equal(g, want[s], equal_nan=True)
        assert np.array_equal(w, want, equal_nan=True)


def test_compensate_widths_at_rows_and_of_several_readings_equal_the_whole_one_each() -> None:
    rng = np.random.default_rng(8)
    m1 = np.cumsum(rng.normal(size=(600, 3)), axis=0) * 20.0
    m2 = np.cumsum(rng.normal(size=(550, 2)), axis=0) * 20.0
    m1[200:230, 1] = np.nan
    w1, w2 = rng.uniform(0.0, 60.0, (3, 31)), rng.uniform(0.0, 60.0, (2, 31))
    rows1, rows2 = np.r_[400:450, 10:60], np.arange(0, 550, 7)
    full1 = hy.compensate_widths(m1, w1, 0.5, 9)
    assert np.array_equal(hy.compensate_widths(m1, w1, 0.5, 9, rows1), full1[rows1], equal_nan=True)
    got = hy.compensate_widths_batch([m1, m2], [w1, w2], 0.5, 9, [rows1, rows2])
    assert np.array_equal(got[0], full1[rows1], equal_nan=True)
    assert np.array_equal(got[1], hy.compensate_widths(m2, w2, 0.5, 9)[rows2], equal_nan=True)
    for k in range(3):  # and the single-width compensation, column by column
        for j in (0, 7, 30):
            want = hy.compensate(m1[:, k], w1[k, j], 0.5, 9)
            np.testing.assert_allclose(full1[:, k, j], want, rtol=1e-12, atol=1e-9)


def test_a_callers_smoothed_reading_gives_the_same_compensation() -> None:
    rng = np.random.default_rng(9)
    m = np.cumsum(rng.normal(size=(400, 3)), axis=0) * 20.0
    w = np.array([5.0, 20.0, 60.0])
    ms = hy.smoothed(m, 9)
    assert np.array_equal(hy.compensate(m, w, 0.5, 9, ms), hy.compensate(m, w, 0.5, 9))
    ws = np.stack([w, 2 * w], axis=1)
    want = hy.compensate_widths(m, ws, 0.5, 9)
    assert np.array_equal(hy.compensate_widths(m, ws, 0.5, 9, m_smooth=ms), want)


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(40, 3000),
    st.integers(1, 8),
    st.sampled_from([1, 3, 9, 21, 41]),
)
def test_compensation_by_column_equals_the_whole_bit_for_bit(
    seed: int, n_t: int, n_k: int, smooth: int
) -> None:
    """:func:`compensate_by_column` (and the smoothing by column) against :func:`compensate`
    on readings with gaps, a column without a reading and a column that starts with gaps: the
    same bits, not merely close."""
    rng = np.random.default_rng(seed)
    m = np.cumsum(rng.normal(size=(n_t, n_k)), axis=0) * 3 + rng.normal(size=n_k) * 100
    m[rng.random((n_t, n_k)) < 0.02] = np.nan
    m[: n_t // 10, 0] = np.nan
    if n_k > 2:
        m[:, 2] = np.nan
    w = rng.uniform(0.0, 10.0, n_k)
    whole = hy.compensate(m, w, hy.PLAY_WEIGHT, smooth)
    cols = hy.compensate_by_column(m, w, hy.PLAY_WEIGHT, smooth)
    np.testing.assert_array_equal(whole.view(np.uint64), cols.view(np.uint64))
    a, b = hy.smoothed(m, smooth), hy.smoothed(m, smooth, by_column=True)
    np.testing.assert_array_equal(a.view(np.uint64), b.view(np.uint64))
