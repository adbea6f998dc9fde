"""The numpy Savitzky-Golay filters (pipeline.physics.savgol) against scipy.signal's."""

from __future__ import annotations

import numpy as np
from scipy import signal

from pipeline.physics import savgol


def test_smooth_equals_scipys_quadratic_filter() -> None:
    rng = np.random.default_rng(3)
    for n in (5, 9, 21):
        for n_t in (n, n + 3, 400):
            x = np.cumsum(rng.normal(size=(n_t, 3)), axis=0) * 50.0 + 1e4
            ref = signal.savgol_filter(x, n, 2, axis=0, mode="interp")
            np.testing.assert_allclose(savgol.smooth(x, n), ref, rtol=1e-12, atol=0)


def test_slope_equals_scipys_first_derivative() -> None:
    rng = np.random.default_rng(4)
    for n in (5, 9, 21):
        for n_t in (n, n + 3, 400):
            for delta in (0.005, 1.0):
                x = np.cumsum(rng.normal(size=(n_t, 2)), axis=0) * 50.0 + 1e4
                ref = signal.savgol_filter(x, n, 2, deriv=1, delta=delta, axis=0, mode="interp")
                tol = 1e-9 * np.abs(ref).max()
                np.testing.assert_allclose(savgol.slope(x, n, delta), ref, rtol=1e-9, atol=tol)
                one = savgol.slope(x[:, 0], n, delta)
                np.testing.assert_allclose(one, ref[:, 0], rtol=1e-9, atol=tol)


def test_the_slope_of_a_quadratic_is_exact() -> None:
    t = np.arange(50) * 0.01
    x = 3.0 + 2.0 * t - 7.0 * t * t
    np.testing.assert_allclose(savgol.slope(x, 11, 0.01), 2.0 - 14.0 * t, atol=1e-9)
