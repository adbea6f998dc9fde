"""Leave-one-out geometry of absolute modules: a_0 counted, (R3) against direct refits."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics import fourier
from pipeline.physics import robustness as rob

N = 3


def direct_deviation(gamma: np.ndarray, p: np.ndarray, j: int) -> np.ndarray:
    """b_1 without module j minus b_1 with all modules, two independent absolute fits."""
    k = gamma.size
    full = fourier.fit(p, gamma, 0.0, fourier.modes_for(k, N, True), absolute=True)
    keep = np.delete(np.arange(k), j)
    red = fourier.fit(p[..., keep], gamma[keep], 0.0, rob.reduced_modes(k, N, True), True)
    return fourier.first_mode(red.coefficients)[1] - fourier.first_mode(full.coefficients)[1]


def test_reduced_modes_count_a0() -> None:
    assert rob.reduced_modes(8, 3, absolute=True) == 2
    assert rob.reduced_modes(6, 3, absolute=True) == 2
    assert rob.reduced_modes(5, 3, absolute=True) == 1
    assert rob.reduced_modes(5, 3) == 2


@settings(max_examples=40, deadline=None)
@given(k=st.integers(5, 11), seed=st.integers(0, 2**31 - 1))
def test_absolute_bias_formula_matches_direct_refits(k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    gamma = np.sort(rng.uniform(0, 2 * np.pi, k))
    if np.min(np.diff(np.r_[gamma, gamma[0] + 2 * np.pi])) < 0.15:
        return
    nf = fourier.modes_for(k, N, True)
    c = rng.normal(0, 30, (20, 2 * nf))
    a0 = rng.uniform(9e4, 1.1e5, 20)
    p = fourier.module_readings(c, gamma, 0.0, absolute=True, a0=a0)
    full = fourier.batch_fit(p, None, gamma, 0.0, N, mode_rule="count", absolute=True)
    assert full.a0 is not None
    c_full = np.c_[full.coefficients, full.a0]
    assert rob.full_fit(gamma, 0.0, N, True).pinv.shape == (2 * N + 1, k)
    for j in range(k):
        rem = rob.removal(gamma, 0.0, N, j, absolute=True)
        assert rem.b1_leak.shape == (2 * N + 1,)
        assert abs(rem.b1_leak[-1]) < 1e-9  # a_0 never leaks into b_1
        obs = direct_deviation(gamma, p, j)
        np.testing.assert_allclose(rob.predicted_bias(rem, c_full), obs, atol=1e-7 * 30 * k)
        leak = rob.unrepresented_leak(gamma, 0.0, N, j, c_full, absolute=True)
        if rem.rank == 2 * rem.n_modes + 1:
            np.testing.assert_allclose(leak, obs, atol=1e-7 * 30 * k)
