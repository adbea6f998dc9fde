"""Linear interpolation onto the reference times and its remainder (pipeline/physics/resample.py,
pipeline/physics/uncertainty.py "Alignment")."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics.resample import brackets, chord
from pipeline.physics.uncertainty import alignment_error, interpolation_error

NS = 1_000_000_000


def _clocks(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t_ref = np.arange(0, 20.0, 0.005) + rng.uniform(0, 1e-4, 4000)
    t_r = np.sort(np.arange(0, 20.0, 0.005) + 0.0024 + rng.uniform(0, 1e-4, 4000))
    return t_ref, t_r


def test_chord_is_exact_on_a_line_and_brackets_skip_gaps() -> None:
    t = np.array([0, 10, 20, 40, 200], dtype=np.int64)
    ref = np.array([-5, 0, 5, 15, 30, 100, 200, 250], dtype=np.int64)
    b = brackets(ref, t, 25.0)
    v = 3.0 * t + 1.0
    got, use = chord(v, b)
    assert use.tolist() == [False, True, True, True, True, False, False, False]  # 40..200: gap
    np.testing.assert_allclose(got[use], 3.0 * ref[use] + 1.0)
    v[2] = np.nan  # a NaN end: no chord there
    _, use2 = chord(v, b)
    assert use2.tolist() == [False, True, True, False, False, False, False, False]


def test_remainder_states_the_chord_error_of_a_sine() -> None:
    """(I2) against the actual error of the chord of a 0.6 Hz, 20 N force sampled at 200 Hz
    by another clock 2.4 ms late; the nearest sample's error is orders of magnitude larger."""
    t_ref, t_r = _clocks(3)

    def force(t: np.ndarray) -> np.ndarray:
        return np.asarray(20.0 * np.sin(2 * np.pi * 0.6 * t), dtype=np.float64)

    ref_ns, r_ns = np.round(t_ref * NS).astype(np.int64), np.round(t_r * NS).astype(np.int64)
    b = brackets(ref_ns, r_ns, 2 * 5e6)
    line, use = chord(force(t_r), b)
    actual = line - force(t_ref)
    idx = np.clip(np.searchsorted(t_r, t_ref), 0, t_r.size - 1)
    stated = interpolation_error(force(t_r), r_ns, idx, ref_ns)
    inner = use.copy()
    inner[:50] = inner[-50:] = False
    assert np.sqrt(np.mean(actual[inner] ** 2)) < 1e-3  # below 1 mN
    rms = np.sqrt(np.mean(actual[inner] ** 2))
    assert np.sqrt(np.mean((stated - actual)[inner] ** 2)) < 0.03 * rms  # F'' at t_a, not xi
    nearest = alignment_error(force(t_r), r_ns, idx, ref_ns)
    assert np.sqrt(np.mean(nearest[inner] ** 2)) > 100 * np.sqrt(np.mean(actual[inner] ** 2))


def test_remainder_is_zero_on_the_reference_times() -> None:
    t = np.cumsum(np.full(400, 5_000_000)).astype(np.int64)
    f = np.sin(np.arange(400) * 0.05)
    got = interpolation_error(f, t, np.arange(400), t)
    assert (got == 0.0).all()


@settings(max_examples=40, deadline=None)
@given(
    shift=st.floats(0.0, 1.0),
    freq=st.floats(0.1, 3.0),
    seed=st.integers(0, 2**16),
)
def test_chord_error_stays_within_the_remainder_bound(shift: float, freq: float, seed: int) -> None:
    """|chord - F| <= (t_b - t_a)^2 / 8 max|F''| for any offset and frequency (I2)."""
    rng = np.random.default_rng(seed)
    t_r = np.sort(np.arange(0, 5.0, 0.005) + rng.uniform(0, 4e-4, 1000))
    t_ref = np.arange(0.1, 4.9, 0.005) + shift * 0.005
    b = brackets(np.round(t_ref * NS), np.round(t_r * NS), 1e7)
    w = 2 * np.pi * freq
    line, use = chord(np.sin(w * t_r), b)
    span = t_r[b.hi] - t_r[b.lo]
    assert use.all()
    assert (np.abs(line - np.sin(w * t_ref)) <= span**2 / 8 * w**2 * 1.001 + 1e-9).all()


def test_forces_interpolates_a_ring_on_another_clock() -> None:
    """onto_reference: the chord where a pair brackets the reference time, the nearest sample
    at the ends, NaN beyond one period."""
    from pipeline.estimation.forces import align_to, onto_reference

    t = np.array([10, 20, 30, 40], dtype=np.int64)
    ref = np.array([5, 12, 25, 41, 100], dtype=np.int64)
    v = np.array([1.0, 2.0, 4.0, 8.0])
    idx, ok = align_to(ref, t)
    got = onto_reference(v, ref, t, idx, ok)
    assert got[1] == pytest.approx(1.2) and got[2] == pytest.approx(3.0)
    assert got[0] == 1.0 and got[3] == 8.0  # nearest within one period (ends)
    assert np.isnan(got[4])
