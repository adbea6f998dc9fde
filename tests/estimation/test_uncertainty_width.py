"""A loop width not identified: its bound enters the force uncertainty (issue 23 fix a)."""

from __future__ import annotations

import math

import numpy as np

from pipeline.estimation.hysteresis_fit import WIDTH_GRID_PA, width_bound
from pipeline.estimation.uncertainty import _missed_width, width_floor_var
from pipeline.physics import hysteresis as hy
from pipeline.physics.width_prior import truncated_moments


def test_a_width_set_to_zero_has_a_bound_and_an_identified_one_none() -> None:
    w = np.array([0.0, 12.0, 0.0])
    se = np.array([3.0, 2.0, np.nan])
    raw = np.array([8.0, 12.0, -4.0])
    b = width_bound(w, se, raw)
    assert b[0] == 8.0 + 2 * 3.0
    assert np.isnan(b[1])
    assert b[2] == float(WIDTH_GRID_PA[1] - WIDTH_GRID_PA[0])  # at least the grid step


def test_the_bound_term_covers_the_play_a_missed_width_leaves() -> None:
    """A module whose play of width w <= B was not compensated: the reading's error after the
    quiet-window offset, h(t) - mean_q h, lies within +-2 sqrt(width_floor_var) for >= 90 % of
    samples for every w up to the bound; without the bound (the SE's (se/2)^2 alone, or
    nothing) it does not."""
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 60.0, 12000)
    quiet = t < 6.0
    x = np.where(quiet, 0.0, 1.0) * (
        150 * np.sin(2 * np.pi * 0.3 * t) + 40 * np.sin(2 * np.pi * 1.1 * t + 1.0)
    )
    x = (x + rng.normal(0.0, 3.0, t.size))[:, None]
    bound, se = 30.0, 4.0
    var = width_floor_var(0.0, se, bound)
    # the missed width N(c, se^2) on w >= 0 (U5'''), c = B - 2 se recovered from the bound
    assert var == truncated_moments(bound - 2 * se, se)[1] / 4
    for w in (5.0, 15.0, 30.0):
        h = (hy.reading(x, np.array([w]), hy.PLAY_WEIGHT) - x)[:, 0]
        err = h - h[quiet].mean()
        d = ~quiet
        assert np.mean(np.abs(err[d]) <= 2 * math.sqrt(var)) >= 0.90, w
    h = (hy.reading(x, np.array([bound]), hy.PLAY_WEIGHT) - x)[:, 0]
    err = (h - h[quiet].mean())[~quiet]
    assert np.mean(np.abs(err) <= 2 * math.sqrt(width_floor_var(0.0, se, None))) < 0.5


def test_the_bound_term_is_the_mean_square_of_a_missed_play_below_the_bound() -> None:
    """U5''' by brute force: plays of widths spread as N(c, se^2) on w >= 0 (the 40 quantiles
    at the bin centres of that distribution, c = B - 2 se), simulated through the play model
    and left uncompensated, leave after the quiet-window offset a reading error whose mean
    square over the disturbance and the widths is E[w^2] / 4 within 5 % where the play is
    engaged all the time (a noise-free square-wave pressure), and below it (never above: the
    term is not understated) where reversals and noise take the play into its dead band (a
    smooth two-tone pressure with 3 Pa of noise); the state's width is E[w]. Both for a
    centre far above 0 and for one at 0 (the half-normal, an absent play fitted 0 +- se)."""
    from scipy.stats import truncnorm

    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 60.0, 12000)
    quiet = t < 6.0
    smooth = 150 * np.sin(2 * np.pi * 0.3 * t) + 40 * np.sin(2 * np.pi * 1.1 * t + 1.0)
    square = 150 * np.sign(np.sin(2 * np.pi * 0.3 * t))
    for bound, se in ((30.0, 4.0), (6.0, 3.0)):
        c = bound - 2 * se
        q = (np.arange(40) + 0.5) / 40
        widths = truncnorm.ppf(q, -c / se, np.inf, loc=c, scale=se)
        stated = width_floor_var(0.0, se, bound)
        assert math.isclose(_missed_width(se, bound), truncated_moments(c, se)[0])
        brute = {}
        for name, sig, noise in (("square", square, 0.0), ("smooth", smooth, 3.0)):
            x = (np.where(quiet, 0.0, 1.0) * sig + rng.normal(0.0, noise, t.size))[:, None]
            sq = []
            for w in widths:
                h = (hy.reading(x, np.array([w]), hy.PLAY_WEIGHT) - x)[:, 0]
                sq.append(np.mean((h - h[quiet].mean())[~quiet] ** 2))
            brute[name] = float(np.mean(sq))
        assert abs(stated / brute["square"] - 1) < 0.05, (bound, se, stated, brute)
        assert 0.4 * stated < brute["smooth"] <= stated, (bound, se, stated, brute)
