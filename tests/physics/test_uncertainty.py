"""Force standard errors: linear propagation through the fit, checked by Monte Carlo.

Each error source is simulated the way it arises (noise drawn with a known covariance; a
slope and offset drawn from the calibration covariance and applied through the exact
counts -> Pa conversion and quiet-window offset; a clock error applied as a time shift of
the attitude), pushed through the very fit the forces stage uses, and the spread of the
resulting forces is compared with :func:`pipeline.physics.uncertainty.force_variance`.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.physics.attitude import gravity_from_roll_pitch
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import batch_fit
from pipeline.physics.hydrostatics import static_dp
from pipeline.physics.uncertainty import (
    ErrorModel,
    alignment_error,
    batch_means_inflation,
    force_rate,
    force_variance,
    force_weights,
    quiet_covariance,
    reading_terms,
    scaled_square,
)

GAMMA = np.array([np.pi / 6 * (2 * k + 1) for k in range(6)])
ALPHA = np.pi / 3
R, L = 0.1, 0.56


def _forces(dp: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    fit = batch_fit(dp, valid, GAMMA, ALPHA, 3, 3)
    return ring_force(fit.coefficients, R, L)


def _weights(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return force_weights(valid, GAMMA, ALPHA, 3, 3, "observable", R, L)


def _model(t: int, k: int = 6, **kw: object) -> ErrorModel:
    base: dict[str, object] = {
        "sigma_q": np.zeros((k, k)),
        "n_quiet": np.full(k, np.inf),
        "slope_rel_se": np.zeros(k),
        "dp_from_quiet": np.zeros((t, k)),
        "static_rate": np.zeros((t, k)),
        "latency_se_s": 0.0,
    }
    base.update(kw)
    return ErrorModel(**base)  # type: ignore[arg-type]


def test_weights_reproduce_the_fit() -> None:
    rng = np.random.default_rng(1)
    dp = rng.normal(0, 30, (500, 6))
    valid = np.ones((500, 6), bool)
    valid[250:, 2] = False  # a module fails half-way
    valid[400:, :4] = False  # too few modules: no force
    fy, fz = _forces(dp, valid)
    wy, wz = _weights(valid)
    np.testing.assert_allclose(np.einsum("tk,tk->t", wy, np.where(valid, dp, 0)), fy, atol=1e-9)
    np.testing.assert_allclose(np.einsum("tk,tk->t", wz, np.where(valid, dp, 0)), fz, atol=1e-9)
    assert np.isnan(wy[400:]).all() and np.isnan(fy[400:]).all()
    assert (wy[250:400, 2] == 0).all()


def test_weights_per_pattern_equal_the_unit_fits_of_every_sample() -> None:
    """One fit per distinct mask gives, sample by sample, the weights of K fits of the unit
    readings over all samples (the definition)."""
    rng = np.random.default_rng(3)
    valid = rng.random((300, 6)) > 0.25
    wy, wz = _weights(valid)
    for j in range(6):
        unit = np.zeros((300, 6))
        unit[:, j] = 1.0
        fy, fz = _forces(unit, valid)
        np.testing.assert_array_equal(wy[:, j], fy)
        np.testing.assert_array_equal(wz[:, j], fz)


def test_variance_by_pattern_equals_the_per_sample_variance() -> None:
    rng = np.random.default_rng(4)
    t = 200
    rows = rng.normal(size=(3, 12))
    rows[1, :6] = 0.0  # a ring's force: zeros outside its modules
    rows[2, 3] = np.nan  # a sample without a force
    pattern = rng.integers(0, 3, t)
    a = rng.normal(size=(12, 12))
    model = _model(
        t,
        12,
        sigma_q=a @ a.T,
        n_quiet=np.full(12, 50.0),
        slope_rel_se=np.full(12, 0.01),
        dp_from_quiet=rng.normal(0, 20, (t, 12)),
        static_rate=rng.normal(0, 5, (t, 12)),
        latency_se_s=1e-3,
        hysteresis_rel_se=np.full(12, 0.1),
        hysteresis_from_quiet=rng.normal(0, 2, (t, 12)),
        hysteresis_floor_var=np.full(12, 0.5),
    )
    want = force_variance(rows[pattern], model)
    got = force_variance(rows, model, pattern=pattern)
    own = force_variance(rows[1:2], model, pattern=np.zeros(t, np.int64), columns=slice(6, 12))
    ring = force_variance(np.repeat(rows[1:2], t, axis=0), model)
    for part in ("noise", "offset", "calibration", "latency", "hysteresis"):
        np.testing.assert_allclose(getattr(got, part), getattr(want, part), rtol=1e-12)
        np.testing.assert_allclose(getattr(own, part), getattr(ring, part), rtol=1e-12)
    assert np.isnan(got.total[pattern == 2]).all() and np.isfinite(got.total[pattern < 2]).all()


def test_reading_terms_of_one_sample_are_force_variances_row() -> None:
    """The online estimator calls reading_terms on one sample (K,): the same numbers as the
    forces stage's force_variance at that sample, written out as sums here."""
    rng = np.random.default_rng(7)
    t, k = 40, 6
    w = rng.normal(size=(t, k))
    dq, rate, hq = rng.normal(0, 20, (t, k)), rng.normal(0, 5, (t, k)), rng.normal(0, 2, (t, k))
    dq[3, 2] = np.nan  # a reading without a value counts 0
    rel, h_rel = np.full(k, 0.01), np.full(k, 0.1)
    model = _model(
        t,
        k,
        slope_rel_se=rel,
        dp_from_quiet=dq,
        static_rate=rate,
        latency_se_s=1e-3,
        hysteresis_rel_se=h_rel,
        hysteresis_from_quiet=hq,
    )
    var = force_variance(w, model)
    for i in (0, 3, 17):
        cal, lat, hyst = reading_terms(
            w[i], scaled_square(dq[i], rel), rate[i], scaled_square(hq[i], h_rel)
        )
        want_cal = sum(
            w[i, j] ** 2 * (dq[i, j] * rel[j]) ** 2 for j in range(k) if np.isfinite(dq[i, j])
        )
        assert cal == pytest.approx(want_cal, rel=1e-12) and cal == var.calibration[i]
        assert lat == pytest.approx(sum(w[i] * rate[i]), rel=1e-12)
        assert lat**2 * 1e-6 == var.latency[i]
        assert hyst == pytest.approx(sum(w[i] ** 2 * (hq[i] * h_rel) ** 2), rel=1e-12)
        assert hyst == var.hysteresis[i]


def test_correlated_noise_propagates_as_w_sigma_w() -> None:
    rng = np.random.default_rng(2)
    a = rng.normal(0, 1, (6, 6))
    sigma = a @ a.T + np.diag(rng.uniform(1, 4, 6))  # correlated (attitude) + own noise
    n = 40_000
    valid = np.ones((n, 6), bool)
    valid[n // 2 :, 4] = False
    e = rng.multivariate_normal(np.zeros(6), sigma, n)
    fy, fz = _forces(e, valid)
    wy, wz = _weights(valid)
    for w, f in ((wy, fy), (wz, fz)):
        var = force_variance(w, _model(n, sigma_q=sigma)).total
        for half in (slice(0, n // 2), slice(n // 2, n)):
            assert np.var(f[half]) == pytest.approx(var[half][0], rel=0.03)
    # the quiet-window estimate of the covariance is the sample covariance
    np.testing.assert_allclose(quiet_covariance(e, valid | True, np.ones(n, bool)), np.cov(e.T))


def test_calibration_errors_through_the_exact_conversion() -> None:
    """counts -> Pa with a slope and offset drawn from their covariance, quiet offset removed:
    the offset and its covariance with the slope cancel; the slope term is as stated."""
    rng = np.random.default_rng(3)
    t = 400
    quiet = np.arange(t) < 100
    dp_true = np.where(quiet[:, None], 0.0, 1.0) * rng.normal(0, 150, (t, 6)) + 40.0
    slope = rng.uniform(0.55, 0.66, 6)
    offset = rng.uniform(2100, 2200, 6)
    counts = offset + slope * dp_true
    se_s = 0.01 * slope
    se_o, rho = 1.5, -0.6
    valid = np.ones((t, 6), bool)
    draws = 4000
    fys = np.empty((draws, t))
    for i in range(draws):
        z1, z2 = rng.normal(size=(2, 6))
        ds = se_s * z1
        do = se_o * (rho * z1 + np.sqrt(1 - rho**2) * z2)
        dp = (counts - offset - do) / (slope + ds)
        dyn = dp - dp[quiet].mean(axis=0)
        true_dyn = dp_true - dp_true[quiet].mean(axis=0)
        fys[i] = _forces(dyn - true_dyn, valid)[0]
    wy, _ = _weights(valid)
    model = _model(
        t,
        slope_rel_se=se_s / slope,
        dp_from_quiet=dp_true - dp_true[quiet].mean(axis=0),
    )
    var = force_variance(wy, model)
    loud = ~quiet
    ratio = fys[:, loud].var(axis=0) / var.calibration[loud]
    assert np.median(ratio) == pytest.approx(1.0, abs=0.06)
    assert np.allclose(var.calibration[quiet], 0.0)


def test_latency_error_as_a_time_shift_of_the_attitude() -> None:
    rng = np.random.default_rng(4)
    t_s = np.arange(0, 10, 0.005)
    roll = np.radians(20) * np.sin(2 * np.pi * 0.4 * t_s)
    pitch = np.radians(5) * np.cos(2 * np.pi * 0.3 * t_s)

    def dps(shift: float) -> np.ndarray:
        g = gravity_from_roll_pitch(
            np.interp(t_s - shift, t_s, roll), np.interp(t_s - shift, t_s, pitch)
        )
        return static_dp(g, GAMMA, ALPHA, 998.0, 9.81, R)

    se_tau = 2e-3
    ref = dps(0.0)
    valid = np.ones((t_s.size, 6), bool)
    f = np.array([_forces(dps(d) - ref, valid)[0] for d in rng.normal(0, se_tau, 1500)])
    wy, _ = _weights(valid)
    var = force_variance(
        wy, _model(t_s.size, static_rate=np.gradient(ref, t_s, axis=0), latency_se_s=se_tau)
    )
    inner = slice(200, -200)
    ratio = f[:, inner].var(axis=0) / var.latency[inner]
    assert np.median(ratio) == pytest.approx(1.0, abs=0.1)


def test_hysteresis_width_error_through_the_play_compensation() -> None:
    """A play hysteresis compensated with a width drawn around the true one (H4): the force
    error's spread is the stated (se_w / w)^2 (h - mean_q h)^2 term to within 15 %."""
    from pipeline.physics import hysteresis as hy

    rng = np.random.default_rng(5)
    t_s = np.arange(0, 12, 0.01)
    quiet = t_s < 2.0
    swing = np.where(quiet, 0.0, 1.0)[:, None]
    x = 300.0 * swing * np.sin(2 * np.pi * 0.3 * t_s[:, None] + GAMMA[None, :])  # [Pa]
    w_true = rng.uniform(20, 50, 6)
    b = 0.5
    m = hy.reading(x, w_true, b)
    h = m - x  # the play term the compensation removes
    se_w = 0.1 * w_true
    valid = np.ones(x.shape, bool)
    draws = 600
    f = np.empty((draws, t_s.size))
    for i in range(draws):
        est = hy.compensate(m, w_true + se_w * rng.normal(size=6), b)
        err = est - x
        f[i] = _forces(err - err[quiet].mean(axis=0), valid)[0]
    wy, _ = _weights(valid)
    model = _model(
        t_s.size,
        hysteresis_rel_se=se_w / w_true,
        hysteresis_from_quiet=h - h[quiet].mean(axis=0),
    )
    var = force_variance(wy, model).hysteresis
    loud = t_s > 4.0
    ratio = f[:, loud].var(axis=0) / var[loud]
    assert np.median(ratio) == pytest.approx(1.0, abs=0.15)


def test_alignment_error_is_the_force_change_between_the_reference_and_the_nearest_sample() -> None:
    """A ring sampled with its own jittered clock: its force at its nearest sample minus its
    force at the reference time is what :func:`alignment_error` states, to within the rate
    fit's noise (a 1 Hz sway of 20 N, 0.2 N noise, 200 Hz)."""
    rng = np.random.default_rng(4)
    t_ref = np.arange(0, 20.0, 0.005)
    t_r = np.sort(t_ref + rng.uniform(0.0, 0.005, t_ref.size))  # another clock's samples

    def force(t: np.ndarray) -> np.ndarray:
        return np.asarray(20.0 * np.sin(2 * np.pi * 1.0 * t), dtype=np.float64)

    measured = force(t_r) + rng.normal(0.0, 0.2, t_r.size)
    idx = np.clip(np.searchsorted(t_r, t_ref), 0, t_r.size - 1)
    ns = 1_000_000_000
    stated = alignment_error(
        measured, np.round(t_r * ns).astype(np.int64), idx, np.round(t_ref * ns).astype(np.int64)
    )
    actual = force(t_r[idx]) - force(t_ref)
    inner = slice(50, -50)
    assert np.sqrt(np.mean(actual[inner] ** 2)) > 0.1  # the term matters at this rate
    assert (
        np.sqrt(np.mean((stated - actual)[inner] ** 2))
        < 0.02 * np.sqrt(np.mean(actual[inner] ** 2)) + 0.005
    )


def test_force_rate_keeps_gaps_and_follows_a_ramp() -> None:
    t = np.arange(0, 2.0, 0.005)
    f = 3.0 * t
    f[100:110] = np.nan
    rate = force_rate(f, t)
    assert np.isnan(rate[100:110]).all()
    np.testing.assert_allclose(rate[np.isfinite(f)], 3.0, rtol=1e-9)


def test_alignment_adds_its_square_to_the_variance() -> None:
    n = 50
    w = np.full((n, 6), 0.01)
    model = _model(n, sigma_q=np.eye(6))
    base = force_variance(w, model)
    a = np.linspace(-0.3, 0.3, n)
    var = force_variance(w, model, a)
    assert var.alignment is not None
    np.testing.assert_allclose(var.total - base.total, a * a)


@pytest.mark.parametrize("n_known", [0, 1, 2, 400])
def test_alignment_error_of_the_reference_samples_is_the_rate_times_zero(n_known: int) -> None:
    """The shortcut for a ring on the reference times (no rate computed) gives what
    rate * (t_r - t) does: 0 where the force has a rate, NaN where it has none."""
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.integers(4_000_000, 6_000_000, 400)).astype(np.int64)
    f = np.full(t.size, np.nan)
    f[rng.permutation(t.size)[:n_known]] = rng.normal(0.0, 5.0, n_known)
    idx = np.arange(t.size)
    got = alignment_error(f, t, idx, t)
    rate = force_rate(f, (t - t[0]) * 1e-9)
    want = rate[idx] * ((t[idx] - t) * 1e-9)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert (got[~np.isnan(got)] == 0.0).all()


def test_batch_means_inflation_is_the_variance_of_a_correlated_mean() -> None:
    """U2' by Monte Carlo: quiet windows of AR(1) readings (lag-one correlation 0.9, as
    low-passed noise is): the variance of the window mean over 2000 windows is the
    white-noise s^2 / n times the stated inflation to within 20 % (measured: 15 % low, the
    batch-means bias of batches of 80 samples against a correlation time of 19; the white
    value is 19 times lower); white readings give an inflation near 1 (never below 1)."""
    rng = np.random.default_rng(12)
    n, k, phi = 800, 6, 0.9
    means, stated = [], []
    for _ in range(2000):
        e = rng.normal(size=(n, k))
        x = np.empty_like(e)
        x[0] = e[0] / np.sqrt(1 - phi**2)
        for i in range(1, n):
            x[i] = phi * x[i - 1] + e[i]
        means.append(x.mean(axis=0))
        r = batch_means_inflation(x, np.ones_like(x, dtype=bool))
        stated.append(r * x.var(axis=0, ddof=1).mean() / n)
    got = float(np.var(np.array(means), axis=0).mean())
    assert 0.8 < float(np.mean(stated)) / got < 1.05, (np.mean(stated), got)
    assert got > 10 * (1 / (1 - phi**2)) / n  # far above the white-noise value
    white = rng.normal(size=(n, k))
    assert 1.0 <= batch_means_inflation(white, np.ones((n, k), bool)) < 2.0
