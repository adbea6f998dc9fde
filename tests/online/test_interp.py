"""The online interpolation of another ring (pipeline/online/interp.py) is the offline one:
held two reference updates, it gives :func:`pipeline.estimation.forces.onto_reference` of the
whole record wherever the other ring's next sample has arrived by then."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.estimation.forces import align_to, onto_reference
from pipeline.online.interp import Held

PERIOD = 5_000_000


def _causal(t_ref: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Each reference time's row from the samples known one reference update later (those
    stamped at or before the next reference time), as the estimator feeds them."""
    held = Held(values.shape[1])
    out = np.full((t_ref.size, values.shape[1]), np.nan)
    row = np.zeros(values.shape[1])
    j = 0
    for i in range(t_ref.size):
        horizon = t_ref[min(i + 2, t_ref.size - 1)]
        while j < t.size and t[j] <= horizon:
            held.push(int(t[j]), values[j])
            j += 1
        out[i] = held.at(int(t_ref[i]), float(PERIOD), row)
    return out


@settings(max_examples=40, deadline=None)
@given(
    offset=st.integers(-PERIOD + 1, PERIOD - 1),
    jitter=st.integers(0, PERIOD // 5),
    seed=st.integers(0, 2**16),
    nan_at=st.integers(0, 59),
)
def test_held_one_update_is_the_offline_interpolation(
    offset: int, jitter: int, seed: int, nan_at: int
) -> None:
    rng = np.random.default_rng(seed)
    t_ref = 10**9 + PERIOD * np.arange(60, dtype=np.int64)
    t = t_ref + offset + rng.integers(-jitter, jitter + 1, t_ref.size)
    t = np.unique(t)
    values = rng.normal(size=(t.size, 3))
    values[min(nan_at, t.size - 1)] = np.nan  # a sample without a force
    nearest, ok = align_to(t_ref, t, float(PERIOD))
    want = np.column_stack(
        [onto_reference(v, t_ref, t, nearest, ok, float(PERIOD)) for v in values.T]
    )
    got = _causal(t_ref, t, values)
    # a bracket offline uses spans at most two periods, so its later sample is stamped by
    # t_ref[i + 2] and known then: every reference time but the last two is the offline one
    inner = slice(0, t_ref.size - 2)
    np.testing.assert_array_equal(np.isnan(got[inner]), np.isnan(want[inner]))
    np.testing.assert_allclose(got[inner], want[inner], rtol=0, atol=1e-12)


def test_a_linear_record_is_recovered_at_the_reference_times() -> None:
    """An independent construction: a force linear in time is exact on the chord (I2 = 0)."""
    t_ref = 10**9 + PERIOD * np.arange(40, dtype=np.int64)
    t = t_ref - PERIOD // 3
    f = 3.0 + 2e-9 * (t - t[0]).astype(float)
    got = _causal(t_ref, t, f[:, None])[:-2, 0]
    want = 3.0 + 2e-9 * (t_ref[:-2] - t[0]).astype(float)
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_a_gap_falls_back_to_the_nearest_sample_within_a_period() -> None:
    held = Held(1)
    for k, tk in enumerate((0, PERIOD, 2 * PERIOD)):
        held.push(tk, np.array([float(k)]))
    row = np.zeros(1)
    assert held.at(2 * PERIOD + PERIOD // 2, float(PERIOD), row)[0] == 2.0  # no later sample
    assert np.isnan(held.at(4 * PERIOD, float(PERIOD), row)[0])  # beyond one period
    assert held.at(PERIOD // 4, float(PERIOD), row)[0] == 0.25  # the chord


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**16),
    n=st.integers(1, 6),
    spread=st.sampled_from([PERIOD // 2, PERIOD, 3 * PERIOD]),
)
def test_held_is_onto_reference_of_the_held_samples_to_the_bit(
    seed: int, n: int, spread: int
) -> None:
    """Held.at writes align_to and onto_reference out for one time: on the rows it holds it
    gives the very numbers they give, for any query time around, inside and outside them."""
    rng = np.random.default_rng(seed)
    t = np.unique(10**9 + rng.integers(0, spread, n).cumsum() + np.arange(n))
    values = rng.normal(size=(t.size, 4)) * 10.0 ** rng.integers(-3, 4)
    values[rng.random(values.shape) < 0.15] = np.nan
    held = Held(4)
    for tk, row in zip(t, values, strict=True):
        held.push(int(tk), row)
    out = np.zeros(4)
    for q in rng.integers(int(t[0]) - 2 * PERIOD, int(t[-1]) + 2 * PERIOD, 25):
        t_q = np.array([q], dtype=np.int64)
        nearest, ok = align_to(t_q, t, float(PERIOD))
        want = onto_reference(values, t_q, t, nearest, ok, float(PERIOD))[0]
        np.testing.assert_array_equal(held.at(int(q), float(PERIOD), out), want)
