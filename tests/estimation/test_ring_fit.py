"""The ring fit with the campaign's settings and the mode count most samples are fitted with."""

from __future__ import annotations

import math

import numpy as np

from pipeline.config import Processing, Ring
from pipeline.estimation.ring_fit import fitted_modes, ring_fit
from pipeline.physics.fourier import batch_fit

GAMMA = tuple(float(g) for g in np.arange(8) * 2 * math.pi / 8 + 0.1)
RING = Ring("ring1", 0.5, math.pi / 3, GAMMA, "/ll/ring1", radius_m=0.1)


def _masks() -> np.ndarray:
    full = np.ones(8, bool)
    short = full.copy()
    short[[0, 1, 2, 3]] = False  # 4 of 8 left: fewer modes
    none = np.zeros(8, bool)  # no fit
    return np.array([full, short, short, none, none, none])


def test_ring_fit_is_the_batch_fit_with_the_campaigns_settings() -> None:
    proc = Processing(fourier_modes=2, min_modules=3, mode_rule="count")
    masks = _masks()
    dp = np.random.default_rng(0).normal(size=masks.shape)
    got = ring_fit(RING, proc, dp, masks)
    ref = batch_fit(dp, masks, RING.gamma, RING.port_separation_rad, 2, 3, mode_rule="count")
    np.testing.assert_array_equal(got.n_modes, ref.n_modes)
    np.testing.assert_array_equal(got.coefficients, ref.coefficients)


def test_fitted_modes_counts_samples_with_a_fit_and_their_weights() -> None:
    fit = ring_fit(RING, Processing(fourier_modes=3), np.zeros((6, 8)), _masks())
    full, short = int(fit.n_modes[0]), int(fit.n_modes[1])
    assert full > short > 0 and fit.n_modes[3] == 0
    # three samples without a fit are the most, but do not count: the short pattern wins
    assert fitted_modes(fit) == short
    # a pattern's weight is its sample count: the full pattern standing for 5 samples wins
    assert fitted_modes(fit, [5.0, 1.0, 1.0, 9.0, 9.0, 9.0]) == full
    assert fitted_modes(ring_fit(RING, Processing(), np.zeros((2, 8)), np.zeros((2, 8), bool))) == 0
