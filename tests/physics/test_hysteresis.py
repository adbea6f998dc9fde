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
