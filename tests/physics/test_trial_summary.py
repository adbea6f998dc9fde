"""SE of a trial's mean and RMS force (pipeline/physics/trial_summary.py, U7), by Monte Carlo."""

from __future__ import annotations

import numpy as np

from pipeline.physics.trial_summary import summary_se


def test_constant_errors_do_not_average_away_and_the_se_covers() -> None:
    """Force = truth + c g(t) (a constant-parameter error c ~ N(0, 1) times a known
    sensitivity g) + white noise: over 2000 simulated trials the stated +-2 SE of the mean
    and of the RMS hold 93-99 % of the errors; the mean's SE with the constant part summed as
    if independent (var / n) holds far fewer."""
    rng = np.random.default_rng(7)
    n = 2000
    t = np.linspace(0.0, 40.0, n)
    truth = 8.0 * np.sin(2 * np.pi * 0.3 * t) + 1.5
    g = 0.6 + 0.2 * np.sin(2 * np.pi * 0.05 * t)  # sensitivity [N per unit c]
    white = 0.5
    inside_mean = inside_rms = inside_naive = 0
    trials = 2000
    for _ in range(trials):
        c = rng.normal()
        f = truth + c * g + rng.normal(0.0, white, n)
        s = summary_se(f, np.full(n, white**2), g**2, np.zeros(n), 1.0)
        inside_mean += abs(s["mean_n"] - truth.mean()) <= 2 * s["mean_se_n"]
        rms_true = float(np.sqrt(np.mean(truth**2)))
        inside_rms += abs(s["rms_n"] - rms_true) <= 2 * s["rms_se_n"]
        naive = np.sqrt((white**2 + g**2).sum() / n**2)
        inside_naive += abs(s["mean_n"] - truth.mean()) <= 2 * naive
    assert 0.93 <= inside_mean / trials <= 0.99
    assert 0.93 <= inside_rms / trials <= 1.0
    assert inside_naive / trials < 0.2


def test_no_samples_give_nan() -> None:
    s = summary_se([np.nan], [1.0], [1.0], [1.0], 1.0)
    assert all(np.isnan(v) for v in s.values())
