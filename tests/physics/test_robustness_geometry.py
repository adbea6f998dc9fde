"""Leave-one-out geometry: noise gain, bias leak and its identity (R3), against direct refits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics import fourier
from pipeline.physics import robustness as rob

GAMMA = np.radians([30.0, 90.0, 150.0, 210.0, 270.0, 330.0])
ALPHA = math.radians(60.0)
N = 3


def direct_deviation(gamma: np.ndarray, alpha: float, dp: np.ndarray, j: int) -> np.ndarray:
    """b_1 without module j minus b_1 with all modules, by two independent fourier.fit calls."""
    k = gamma.size
    full = fourier.fit(dp, gamma, alpha, fourier.modes_for(k, N))
    keep = np.delete(np.arange(k), j)
    m = rob.reduced_modes(k, N)
    red = fourier.fit(dp[..., keep], gamma[keep], alpha, m)
    return fourier.first_mode(red.coefficients)[1] - fourier.first_mode(full.coefficients)[1]


def full_coefficients(gamma: np.ndarray, alpha: float, dp: np.ndarray) -> np.ndarray:
    """All-module coefficients in the N-mode layout (zero above modes_for(K, N))."""
    nf = fourier.modes_for(gamma.size, N)
    c = fourier.fit(dp, gamma, alpha, nf).coefficients
    out = np.zeros(c.shape[:-1] + (2 * N,))
    out[..., :nf] = c[..., :nf]
    out[..., N : N + nf] = c[..., nf:]
    return out


def test_reduced_modes_rule() -> None:
    assert rob.reduced_modes(6, 3) == 2  # the source: 5 modules, 2 modes
    assert rob.reduced_modes(5, 3) == 2
    assert rob.reduced_modes(10, 3) == 2
    assert rob.reduced_modes(4, 3) == 1
    assert rob.reduced_modes(10, 5) == 4
    assert rob.reduced_modes(6, 1) == 1


def test_higher_modes_bias_equals_observed_deviation() -> None:
    """Noise-free field with a_2, b_2, a_3, b_3 != 0: predicted bias = observed deviation."""
    rng = np.random.default_rng(1)
    c = rng.normal(size=(200, 2 * N))  # all six coefficients non-zero
    dp = fourier.port_differences(c, GAMMA, ALPHA)
    c_full = full_coefficients(GAMMA, ALPHA, dp)
    scale = np.max(np.abs(c))
    for j in range(GAMMA.size):
        rem = rob.removal(GAMMA, ALPHA, N, j)
        pred = rob.predicted_bias(rem, c_full)
        obs = direct_deviation(GAMMA, ALPHA, dp, j)
        np.testing.assert_allclose(pred, obs, rtol=0, atol=1e-9 * scale)
        # the brief's form (R4) from the unrepresented modes alone agrees (A_r has full rank)
        assert rem.rank == 2 * rem.n_modes
        np.testing.assert_allclose(
            rob.unrepresented_leak(GAMMA, ALPHA, N, j, c_full), pred, atol=1e-9 * scale
        )
        # and the deviation is non-trivial for the oblique modules, so the test can fail
        if j in (0, 2, 3, 5):
            assert np.std(obs) > 0.1 * scale


def test_source_geometry_leak_pattern() -> None:
    """Six modules at odd multiples of 30 deg: only a_3 leaks into b_1, and only for the
    oblique modules; the +-y modules carry no b_1 information at all."""
    for j in range(6):
        rem = rob.removal(GAMMA, ALPHA, N, j)
        expected = np.zeros(2 * N)
        if j not in (1, 4):
            # a_3 column at the kept rows is -2 sin(3 alpha/2) sin(3 gamma_k) = -+2
            expected[2] = math.sqrt(3.0) * math.copysign(1.0, math.cos(GAMMA[j]))
        np.testing.assert_allclose(np.abs(rem.b1_leak), np.abs(expected), atol=1e-12)
        if j in (1, 4):
            np.testing.assert_allclose(rem.deviation_row, 0.0, atol=1e-12)


def test_deviation_identity_with_modes_above_n() -> None:
    """(R2)/(R3) exactly: deviation = deviation_row . dP = L . c + p_r . r for any readings."""
    rng = np.random.default_rng(2)
    c6 = rng.normal(size=(50, 12))  # six modes: the all-module fit cannot represent 4..6
    dp = fourier.port_differences(c6, GAMMA, ALPHA) + rng.normal(0, 0.3, size=(50, 6))
    c_full = full_coefficients(GAMMA, ALPHA, dp)
    resid = dp - c_full @ fourier.design_matrix(GAMMA, ALPHA, N).T
    for j in range(6):
        rem = rob.removal(GAMMA, ALPHA, N, j)
        obs = direct_deviation(GAMMA, ALPHA, dp, j)
        np.testing.assert_allclose(dp @ rem.deviation_row, obs, atol=1e-10)
        np.testing.assert_allclose(
            rob.predicted_bias(rem, c_full) + resid @ rem.b1_row, obs, atol=1e-10
        )


def test_noise_gain_equals_empirical_std() -> None:
    """std of b_1 under white Gaussian module noise = noise gain * sigma (and a_1 too)."""
    rng = np.random.default_rng(3)
    sigma, t = 2.0, 20000
    noise = sigma * rng.standard_normal((t, GAMMA.size))
    full = rob.full_fit(GAMMA, ALPHA, N)
    b1_full = fourier.fit(noise, GAMMA, ALPHA, 3).coefficients[:, 3]
    assert np.std(b1_full) == pytest.approx(full.noise_gain_b1 * sigma, rel=0.03)
    gains = []
    for j in range(GAMMA.size):
        rem = rob.removal(GAMMA, ALPHA, N, j)
        keep = np.delete(np.arange(6), j)
        coef = fourier.fit(noise[:, keep], GAMMA[keep], ALPHA, 2).coefficients
        a1, b1 = fourier.first_mode(coef)
        assert np.std(b1) == pytest.approx(rem.noise_gain_b1 * sigma, rel=0.03)
        assert np.std(a1) == pytest.approx(rem.noise_gain_a1 * sigma, rel=0.03)
        # the deviation's part that the all-module coefficients do not carry
        resid = (
            noise
            - full_coefficients(GAMMA, ALPHA, noise) @ fourier.design_matrix(GAMMA, ALPHA, N).T
        )
        if rem.residual_gain_b1 > 0:
            assert np.std(resid @ rem.b1_row) == pytest.approx(
                rem.residual_gain_b1 * sigma, rel=0.03
            )
        gains.append(rem.noise_gain_b1)
    # losing an oblique module costs noise; losing a +-y module costs nothing for b_1
    assert gains[1] == pytest.approx(full.noise_gain_b1)
    assert gains[0] > 1.2 * full.noise_gain_b1


def test_residual_noise_estimate() -> None:
    rng = np.random.default_rng(4)
    k = 9
    gamma = np.linspace(0, 2 * np.pi, k, endpoint=False) + 0.1
    c = rng.normal(size=(5000, 6))
    dp = fourier.port_differences(c, gamma, 1.0) + 0.5 * rng.standard_normal((5000, k))
    fit = fourier.fit(dp, gamma, 1.0, 3)
    sigma = rob.residual_noise(dp, fit.coefficients, gamma, 1.0, fit.rank)
    assert sigma == pytest.approx(0.5, rel=0.02)
    # no residual degrees of freedom: unknown
    g4 = gamma[:4]
    fit4 = fourier.fit(dp[:, :4], g4, 1.0, 2)
    assert math.isnan(rob.residual_noise(dp[:, :4], fit4.coefficients, g4, 1.0, fit4.rank))


def test_bad_removal_index() -> None:
    with pytest.raises(ValueError, match="outside"):
        rob.removal(GAMMA, ALPHA, N, 6)


@st.composite
def geometries(draw: st.DrawFn) -> tuple[np.ndarray, float]:
    k = draw(st.integers(5, 10))
    # distinct angles at least 8 degrees apart on the circle (well-conditioned enough)
    gaps = np.asarray(draw(st.lists(st.floats(0.0, 1.0), min_size=k, max_size=k)))
    min_gap = math.radians(8.0)
    free = 2 * math.pi - k * min_gap
    spacing = min_gap + free * (gaps + 1e-3) / np.sum(gaps + 1e-3)
    start = draw(st.floats(0.0, 2 * math.pi))
    gamma = (start + np.cumsum(spacing) - spacing[0]) % (2 * math.pi)
    alpha = draw(st.floats(0.05, math.pi - 0.05))
    return gamma, alpha


@settings(max_examples=60, deadline=None)
@given(geometries(), st.integers(0, 2**31 - 1))
def test_bias_formula_matches_random_geometry(geom: tuple[np.ndarray, float], seed: int) -> None:
    """Over random geometries: the predicted bias equals the observed leave-one-out deviation
    for any noise-free field the all-module fit represents."""
    gamma, alpha = geom
    k = gamma.size
    nf = fourier.modes_for(k, N)
    rng = np.random.default_rng(seed)
    c = np.zeros((20, 2 * N))
    c[:, :nf] = rng.normal(size=(20, nf))
    c[:, N : N + nf] = rng.normal(size=(20, nf))
    dp = fourier.port_differences(c, gamma, alpha)
    c_full = full_coefficients(gamma, alpha, dp)
    full = rob.full_fit(gamma, alpha, N)
    for j in range(k):
        rem = rob.removal(gamma, alpha, N, j)
        obs = direct_deviation(gamma, alpha, dp, j)
        tol = 1e-9 * max(1.0, full.condition * rem.condition) * np.max(np.abs(c))
        np.testing.assert_allclose(rob.predicted_bias(rem, c_full), obs, rtol=0, atol=tol)
