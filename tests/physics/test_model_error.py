"""The unmodelled-field term (pipeline/physics/model_error.py, U6) against brute force."""

from __future__ import annotations

import math
import tomllib
from importlib import resources

import numpy as np

from pipeline.physics.fourier import batch_fit, design_matrix
from pipeline.physics.model_error import (
    MIN_VISIBILITY,
    model_variance,
    prior_fraction,
    visibility,
)
from pipeline.physics.uncertainty import force_weights

ALPHA = math.pi / 3


def _ring(n: int) -> np.ndarray:
    return np.asarray((2 * np.arange(n) + 1) * math.pi / n, dtype=np.float64)


def test_six_modules_sharing_ports_are_blind_and_eight_uneven_ones_see() -> None:
    """Item 5 of issue 23: six modules 60 degrees apart with alpha = 60 degrees have the
    all-ones vector as the only residual direction, orthogonal to every mode."""
    assert visibility(_ring(6), ALPHA, 3) < 1e-6
    gamma = np.sort(_ring(8) + np.random.default_rng(0).uniform(-0.2, 0.2, 8))
    assert visibility(gamma, ALPHA, 3) > MIN_VISIBILITY


def test_the_term_covers_an_aliased_mode_and_without_it_the_band_fails() -> None:
    """Eight uneven modules, a field of modes 1-2 plus a mode-4 part the 3-mode fit does not
    hold: the force error (aliasing) lies inside +-2 sigma of noise + model term for >= 90 %
    of the samples (measured: 100 %: the isotropic model overstates this aliasing); with the
    noise term alone 7.7 % (the test fails without U6)."""
    rng = np.random.default_rng(1)
    gamma = np.sort(_ring(8) + rng.uniform(-0.25, 0.25, 8))
    t = np.linspace(0.0, 40.0, 8000)
    quiet = t < 5.0
    env = np.where(quiet, 0.0, 1.0)
    n_modes, noise = 3, 2.0
    coef = np.zeros((t.size, 8))  # a1..a4, b1..b4
    coef[:, 0] = env * 200 * np.sin(2 * np.pi * 0.3 * t)
    coef[:, 5] = env * 60 * np.cos(2 * np.pi * 0.6 * t)
    # the unmodelled field: mode 4 with a slowly changing phase
    coef[:, 3] = env * 40 * np.sin(2 * np.pi * 0.05 * t)
    coef[:, 7] = env * 40 * np.cos(2 * np.pi * 0.07 * t)
    dyn_true = coef @ design_matrix(gamma, ALPHA, 4).T
    dyn = dyn_true + rng.normal(0.0, noise, dyn_true.shape)
    valid = np.ones(dyn.shape, dtype=bool)
    fit = batch_fit(dyn, valid, gamma, ALPHA, n_modes)
    a = design_matrix(gamma, ALPHA, n_modes)
    resid = dyn - fit.coefficients @ a.T
    dof = fit.n_valid - fit.rank
    mv, source = model_variance(
        resid, dof, quiet, dyn, 400, visibility(gamma, ALPHA, n_modes), 0.005
    )
    assert source == "residuals"
    wy, _ = force_weights(valid[:1], gamma, ALPHA, n_modes, 3, "observable", 0.1, 0.56, False)
    w = wy[0]
    fy = dyn @ w
    # the true force is the mode-1 part alone: the same weights on the field of mode 1
    truth = (coef[:, [0, 4]] @ design_matrix(gamma, ALPHA, 4)[:, [0, 4]].T) @ w
    err = fy - truth
    noise_var = noise**2 * float(w @ w)
    se_full = np.sqrt(noise_var + mv * float(w @ w))
    se_noise = np.sqrt(noise_var) * np.ones(t.size)
    d = ~quiet
    inside_full = float(np.mean(np.abs(err[d]) <= 2 * se_full[d]))
    inside_noise = float(np.mean(np.abs(err[d]) <= 2 * se_noise[d]))
    assert inside_full >= 0.90, inside_full
    assert inside_noise < 0.70, inside_noise


def test_a_blind_ring_takes_the_prior() -> None:
    gamma = _ring(6)
    dyn = np.full((100, 6), 100.0)
    resid = np.zeros((100, 6))
    mv, source = model_variance(
        resid, np.ones(100), np.zeros(100, bool), dyn, 10, visibility(gamma, ALPHA, 3), 0.01
    )
    assert source == "prior"
    np.testing.assert_allclose(mv, 1.0)  # (0.01 x 100 Pa)^2


def test_an_absolute_rings_prior_scales_its_non_mean_field_not_its_a0() -> None:
    """(M2): five absolute modules (a blind ring: no redundancy at rank 5) reading a 250 Pa
    a_0 wave plus a 40 Pa mode-1 field: the prior is f times the rms of the field without
    a_0 (brute force: the modules' rms about the fitted a_0), not of the readings, which the
    old form took (f^2 x (250^2 / 2 + 40^2 / 2)-ish, about 40 times the variance)."""
    gamma = np.sort(_ring(5) + np.random.default_rng(3).uniform(-0.2, 0.2, 5))
    t = np.linspace(0.0, 20.0, 2000)
    a0 = 250.0 * np.sin(2 * np.pi * 0.5 * t)
    field = 40.0 * np.sin(2 * np.pi * 0.5 * t + 0.7)[:, None] * np.cos(gamma)[None, :]
    dyn = a0[:, None] + field
    valid = np.ones(dyn.shape, dtype=bool)
    fit = batch_fit(dyn, valid, gamma, ALPHA, 2, absolute=True)
    assert fit.a0 is not None
    np.testing.assert_allclose(fit.a0, a0, atol=1e-6)
    dof = fit.n_valid - fit.rank
    assert not (dof > 0).any()  # no redundancy: the prior
    f = 0.01
    mv, source = model_variance(
        np.zeros_like(dyn), dof, np.zeros(t.size, bool), dyn, 1, 0.0, f, fit.a0
    )
    assert source == "prior"
    np.testing.assert_allclose(mv, f**2 * np.mean(field**2, axis=1), rtol=1e-9, atol=1e-12)
    old, _ = model_variance(np.zeros_like(dyn), dof, np.zeros(t.size, bool), dyn, 1, 0.0, f)
    assert np.mean(old) > 20 * np.mean(mv)


def test_prior_fraction_and_the_cp_shares_its_file_states() -> None:
    """The shares beyond modes 2, 3, 4 of the Achenbach Cp that model_error.toml cites,
    recomputed by quadrature of the tabulated points (linear between them)."""
    assert 0 < prior_fraction() < 0.05
    text = resources.files("pipeline").joinpath("data/hydrodynamics.toml").read_text("utf-8")
    cp = np.asarray(tomllib.loads(text)["cp"]["cp"], dtype=np.float64)
    th = np.linspace(0.0, math.pi, cp.size)
    fine = np.linspace(0.0, math.pi, 4001)
    c = np.interp(fine, th, cp)
    a = np.array([np.trapezoid(c * np.cos(n * fine), fine) * 2 / math.pi for n in range(13)])
    tot = float((a[1:] ** 2).sum())
    share = [math.sqrt(float((a[n + 1 :] ** 2).sum()) / tot) for n in (2, 3, 4)]
    np.testing.assert_allclose(share, [0.36, 0.11, 0.048], atol=0.006)
