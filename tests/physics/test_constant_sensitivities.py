"""Signed sensitivities of the constant parameters (pipeline/physics/uncertainty.py, U7').

Two independent constructions: their squares summed per sample are the offset, calibration,
latency and hysteresis variances of ``force_variance``; and a Monte Carlo that draws each
parameter's error the way it arises (an offset vector from Sigma_q / n_q, slope errors, one
clock error, width errors), builds the reading errors and pushes them through the force
weights gives a trial mean whose spread is ``sqrt(sum_p (mean_t S_p)^2)``.
"""

from __future__ import annotations

import numpy as np

from pipeline.physics.uncertainty import (
    ErrorModel,
    constant_sensitivities,
    force_variance,
    force_weights,
)

GAMMA = np.array([np.pi / 6 * (2 * k + 1) for k in range(6)])
ALPHA = np.pi / 3


def _case(seed: int = 3) -> tuple[np.ndarray, np.ndarray, ErrorModel, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 30.0, 3000)
    valid = np.ones((t.size, 6), bool)
    valid[2000:, 4] = False  # a module fails: a second pattern
    wy, _ = force_weights(valid, GAMMA, ALPHA, 3, 3, "observable", 0.1, 0.56)
    a = rng.normal(size=(6, 6))
    sigma = a @ a.T + 6 * np.eye(6)
    n_q = np.full(6, 400.0)
    phase = rng.uniform(0, 2 * np.pi, 6)
    dq = 80 * np.sin(2 * np.pi * 0.4 * t[:, None] + phase) + 10.0
    rate = 300 * np.cos(2 * np.pi * 0.6 * t[:, None] + phase)
    hq = 12 * np.sign(np.sin(2 * np.pi * 0.4 * t[:, None] + phase)) + 3.0
    parts = {
        "rel": rng.uniform(0.001, 0.01, 6),
        "hrel": rng.uniform(0.05, 0.2, 6),
        "floor": rng.uniform(1.0, 9.0, 6),
        "dq": dq,
        "rate": rate,
        "hq": hq,
        "sigma": sigma,
        "n_q": n_q,
    }
    model = ErrorModel(
        sigma_q=sigma,
        n_quiet=n_q,
        slope_rel_se=parts["rel"],
        dp_from_quiet=dq,
        static_rate=rate,
        latency_se_s=0.002,
        hysteresis_rel_se=parts["hrel"],
        hysteresis_from_quiet=hq,
        hysteresis_floor_var=parts["floor"],
    )
    return t, wy, model, parts


def test_squares_sum_to_the_per_sample_constant_variance() -> None:
    t, wy, model, _ = _case()
    var = force_variance(wy, model)
    s = constant_sensitivities(wy, model, np.arange(t.size))
    want = var.offset + var.calibration + var.latency + var.hysteresis
    np.testing.assert_allclose(np.sum(s * s, axis=1), want, rtol=1e-9, atol=1e-12)


def test_the_trial_mean_of_drawn_parameter_errors_has_the_stated_spread() -> None:
    t, wy, model, p = _case()
    rows = np.arange(500, t.size)
    s = constant_sensitivities(wy, model, rows)
    stated = float(np.sqrt(np.sum(s.mean(axis=0) ** 2)))
    rng = np.random.default_rng(9)
    chol = np.linalg.cholesky(p["sigma"] / 400.0)
    w = wy[rows]
    means = []
    for _ in range(4000):
        e_off = chol @ rng.normal(size=6)  # the quiet-window offset error, one per trial
        d_s = rng.normal(size=6) * p["rel"]  # relative slope errors
        d_tau = rng.normal() * 0.002  # clock error [s]
        d_w = rng.normal(size=6) * p["hrel"]  # relative width errors
        d_f = rng.normal(size=6) * np.sqrt(p["floor"])  # dead-band errors [Pa]
        e = (
            e_off[None, :]
            + p["dq"][rows] * d_s
            + p["rate"][rows] * d_tau
            + p["hq"][rows] * d_w
            + d_f[None, :]
        )
        means.append(float(np.mean(np.sum(w * e, axis=1))))
    got = float(np.std(means))
    assert abs(got / stated - 1) < 0.05, (got, stated)
    # the bound it replaces (mean of the per-sample SEs) is larger (1.32 times here)
    bound = float(np.sqrt(np.sum(s * s, axis=1)).mean())
    assert bound > 1.2 * stated
