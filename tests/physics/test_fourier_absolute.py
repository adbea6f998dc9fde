"""Fit of absolute (one-port) modules: a_0 column, mode counting, force (docs/dynamic-forces.md)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics import fourier
from pipeline.physics.forces import ring_force


def brute_force(a0: float, c: np.ndarray, radius: float, length: float) -> tuple[float, float]:
    """F = -l R int_0^{2 pi} P(gamma) (sin gamma, cos gamma) d gamma, by the trapezoid rule."""
    n = c.size // 2
    g = np.linspace(0.0, 2 * np.pi, 20001)
    p = a0 + sum(c[j] * np.cos((j + 1) * g) + c[n + j] * np.sin((j + 1) * g) for j in range(n))
    fy = -length * radius * np.trapezoid(p * np.sin(g), g)
    fz = -length * radius * np.trapezoid(p * np.cos(g), g)
    return float(fy), float(fz)


def test_absolute_design_matrix_reads_the_field() -> None:
    rng = np.random.default_rng(0)
    c, a0 = rng.normal(size=6), 1234.5
    gamma = rng.uniform(0, 2 * np.pi, 9)
    a = fourier.design_matrix(gamma, 0.5, 3, absolute=True)
    assert a.shape == (9, 7)
    np.testing.assert_allclose(a @ np.r_[c, a0], fourier.field(c, gamma, a0), atol=1e-9)
    np.testing.assert_allclose(
        fourier.module_readings(c, gamma, 0.5, absolute=True, a0=a0), a @ np.r_[c, a0]
    )


def test_counting_rule_counts_a0() -> None:
    assert fourier.modes_for(6, 3) == 3
    assert fourier.modes_for(6, 3, absolute=True) == 2
    assert fourier.modes_for(7, 3, absolute=True) == 3
    # six absolute modules at 30 + k 60 degrees see a_0, a_1, b_1, a_2, b_2 (rank 5)
    gamma = np.arange(1, 12, 2) * np.pi / 6
    assert fourier.observable_modes(gamma, np.arange(6), 0.0, 3, absolute=True) == 2
    assert fourier.observable_modes(gamma, np.arange(5), 0.0, 3, absolute=True) == 2
    assert fourier.observable_modes(gamma, np.arange(4), 0.0, 3, absolute=True) == 1


@settings(max_examples=80, deadline=None)
@given(
    k=st.integers(3, 12),
    n_modes=st.integers(1, 4),
    seed=st.integers(0, 2**31 - 1),
    radius=st.floats(0.02, 0.5),
    length=st.floats(0.05, 2.0),
)
def test_absolute_fit_force_matches_the_integral_over_the_circle(
    k: int, n_modes: int, seed: int, radius: float, length: float
) -> None:
    rng = np.random.default_rng(seed)
    gamma = np.sort(rng.uniform(0, 2 * np.pi, k))
    if np.min(np.diff(np.r_[gamma, gamma[0] + 2 * np.pi])) < 0.1:
        return  # nearly coincident modules: ill-conditioned by construction
    m = fourier.modes_for(k, n_modes, absolute=True)
    if m < 1:
        return
    c = rng.normal(0, 50, 2 * m)
    a0 = float(rng.uniform(9e4, 1.2e5))  # atmosphere plus head, far above the modes
    p = fourier.module_readings(c, gamma, 0.0, absolute=True, a0=a0)
    bf = fourier.batch_fit(p[None, :], None, gamma, 0.0, m, min_modules=3, absolute=True)
    a = fourier.design_matrix(gamma, 0.0, m, absolute=True)
    if np.linalg.matrix_rank(a) < a.shape[1] or np.linalg.cond(a) > 1e6:
        return  # some mode unobservable: the pseudo-inverse sets it to zero (other tests)
    assert bf.a0 is not None
    assert bf.a0[0] == pytest.approx(a0, rel=1e-9)
    np.testing.assert_allclose(bf.coefficients[0], c, atol=1e-6 * a0)
    fy, fz = ring_force(bf.coefficients[0], radius, length)
    want = brute_force(a0, c, radius, length)
    scale = np.pi * radius * length * (np.abs(c).max() + 1e-6 * a0)
    assert float(fy) == pytest.approx(want[0], abs=1e-6 * scale)
    assert float(fz) == pytest.approx(want[1], abs=1e-6 * scale)


def test_absolute_batch_fit_with_failed_module_and_mixed_counting() -> None:
    gamma = np.arange(8) * np.pi / 4
    rng = np.random.default_rng(5)
    c = np.r_[rng.normal(0, 20, 3), rng.normal(0, 20, 3)]
    p = fourier.module_readings(c, gamma, 0.0, absolute=True, a0=1.0e5)
    x = np.tile(p, (4, 1))
    valid = np.ones_like(x, dtype=bool)
    valid[2, 3] = False  # seven modules: still three modes and a_0
    valid[3, :5] = False  # three modules: one mode and a_0
    bf = fourier.batch_fit(x, valid, gamma, 0.0, 3, absolute=True)
    assert bf.a0 is not None
    np.testing.assert_array_equal(bf.n_modes, [3, 3, 3, 1])
    np.testing.assert_allclose(bf.coefficients[:3], np.tile(c, (3, 1)), atol=1e-6)
    np.testing.assert_allclose(bf.a0[:3], 1.0e5)
    # differential fit reports no a_0
    diff = fourier.batch_fit(x, valid, gamma, 0.5, 3)
    assert diff.a0 is not None and np.isnan(diff.a0).all()


def test_differential_fit_unchanged_by_the_absolute_option() -> None:
    rng = np.random.default_rng(2)
    gamma = rng.uniform(0, 2 * np.pi, 7)
    dp = rng.normal(size=(50, 7))
    a = fourier.batch_fit(dp, None, gamma, 0.9, 3)
    np.testing.assert_array_equal(a.coefficients, fourier.fit(dp, gamma, 0.9, 3).coefficients)
