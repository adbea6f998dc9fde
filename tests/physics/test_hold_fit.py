"""Hold-clustered calibration line: Huber IRLS, batch-means SE, delete-one-hold jackknife."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from pipeline.physics.hold_fit import (
    _median,
    fit_hold_line,
    fit_hold_lines,
    hold_means,
    huber_line,
    leverages,
    small_sample_factor,
)
from pipeline.physics.regression import fit_line

X_H = np.array([0.0, 300.0, 600.0, -300.0, -600.0, 150.0, -450.0])  # seven holds [Pa]


def _campaign(rng: np.random.Generator, hold_sd: float, n: int = 400) -> tuple[np.ndarray, ...]:
    hi = np.repeat(np.arange(X_H.size), n)
    b = rng.normal(0.0, hold_sd, X_H.size)
    y = 2100.0 + 0.6 * X_H[hi] + b[hi] + rng.normal(0.0, 3.0, hi.size)
    return hi, y


def test_huber_equals_least_squares_without_outliers() -> None:
    rng = np.random.default_rng(3)
    y = 2100.0 + 0.6 * X_H + rng.normal(0, 0.5, X_H.size)
    slope, offset, w = huber_line(X_H, y, scale_floor=10.0)  # floor above the scatter
    p = np.polyfit(X_H, y, 1)
    assert slope == pytest.approx(p[0], rel=1e-10)
    assert offset == pytest.approx(p[1], rel=1e-10)
    assert (w == 1.0).all()


def test_huber_resists_one_outlying_hold() -> None:
    rng = np.random.default_rng(4)
    y = 2100.0 + 0.6 * X_H + rng.normal(0, 0.3, X_H.size)
    y[2] += 40.0  # a hold spoiled by a grip on the hull
    slope, offset, w = huber_line(X_H, y)
    ols = np.polyfit(X_H, y, 1)
    assert abs(slope - 0.6) < 0.2 * abs(ols[0] - 0.6)
    assert abs(offset - 2100.0) < 0.2 * abs(ols[1] - 2100.0)
    assert w[2] < 0.1 and (np.delete(w, 2) > 0.9).all()


def test_batch_means_se_sees_correlated_samples() -> None:
    """An AR(1) sequence (rho = 0.99): the naive SE is ~10x too small, batch means are not."""
    rng = np.random.default_rng(5)
    means, naive, batch = [], [], []
    for _ in range(300):
        e = rng.normal(0, 1, 2000)
        y = np.empty_like(e)
        y[0] = e[0]
        for i in range(1, e.size):
            y[i] = 0.99 * y[i - 1] + e[i]
        m = hold_means(y, np.zeros(y.size, np.int64), 1)
        means.append(m.mean[0])
        batch.append(m.se[0])
        naive.append(y.std(ddof=1) / np.sqrt(y.size))
    true_sd = float(np.std(means))
    assert np.median(naive) < 0.2 * true_sd
    assert 0.6 * true_sd < np.median(batch) < 1.4 * true_sd


def test_jackknife_matches_brute_force_polyfit() -> None:
    """(J1) from delete-one polyfits equals the HC2 sandwich built from the full fit's
    residuals and hat matrix (an independent construction), times the t factor."""
    rng = np.random.default_rng(6)
    y = 2100.0 + 0.6 * X_H + rng.normal(0, 2.0, X_H.size)
    f = fit_hold_line(X_H, y, np.full(X_H.size, 100.0))  # floor: plain least squares
    a = np.column_stack([X_H, np.ones(X_H.size)])  # polyfit's order: slope, offset
    est = np.linalg.solve(a.T @ a, a.T)  # (2, H): theta = est @ y
    lev = np.diag(a @ est)
    e = y - a @ (est @ y)
    hc2 = (est * (e**2 / (1.0 - lev))) @ est.T * small_sample_factor(7) ** 2
    assert f.slope_se == pytest.approx(np.sqrt(hc2[0, 0]), rel=1e-8)
    assert f.offset_se == pytest.approx(np.sqrt(hc2[1, 1]), rel=1e-8)
    assert f.slope_offset_cov == pytest.approx(hc2[0, 1], rel=1e-8)
    theta = np.array([np.polyfit(np.delete(X_H, i), np.delete(y, i), 1) for i in range(7)])
    d = theta - np.polyfit(X_H, y, 1)
    wu = (d * (1.0 - lev)[:, None]).T @ d * small_sample_factor(7) ** 2
    assert np.allclose(wu, hc2, rtol=1e-8)


def test_leverages_sum_to_the_parameter_count() -> None:
    a = np.column_stack([np.ones(7), X_H, DIRS])
    w = np.array([1.0, 0.5, 1.0, 1.0, 0.3, 1.0, 1.0])
    lev = leverages(a, w)
    assert lev.sum() == pytest.approx(3.0, rel=1e-12)
    sw = np.sqrt(w)[:, None] * a
    assert np.allclose(lev, np.diag(sw @ np.linalg.pinv(sw)), rtol=1e-10)


@pytest.mark.parametrize("directions", [False, True], ids=["line", "line-and-eta"])
def test_weighted_jackknife_covers_at_one_and_two_sigma(directions: bool) -> None:
    """Seven holds scattering alike (normal, 2 counts), Huber fit as in the calibration: the
    offset's and slope's +-2 se hold about 95 % and +-1 se about 0.70-0.76 (Student t of H - P
    dof scaled to +-2). The ordinary jackknife (HC3-like, the form before) held the offset's
    +-1 se 0.85 and the slope's 0.86 with the eta column (measured, these 1500
    calibrations): the bound 0.80 fails it."""
    rng = np.random.default_rng(12)
    d = DIRS if directions else None
    # the 1500 calibrations' draws in the order one draw of 7 per calibration gives them
    y = 2100.0 + 0.6 * X_H + rng.normal(0.0, 2.0, (1500, 7)) - (3.0 * DIRS if directions else 0.0)
    f = fit_hold_lines(X_H, y, np.full(7, 2.0), d)  # the hold means' own SE
    az = np.abs(np.column_stack([(f.offset - 2100.0) / f.offset_se, (f.slope - 0.6) / f.slope_se]))
    for q in range(2):
        c1, c2 = float((az[:, q] < 1).mean()), float((az[:, q] < 2).mean())
        assert 0.66 <= c1 <= 0.80, (q, c1, c2)
        assert 0.90 <= c2 <= 0.98, (q, c1, c2)


def test_small_sample_factor_is_the_student_t_quantile() -> None:
    assert small_sample_factor(7) == pytest.approx(stats.t.ppf(0.97725, 5) / 2, rel=1e-3)
    assert small_sample_factor(7) > 1.25
    assert small_sample_factor(10_000) == pytest.approx(1.0, abs=1e-3)


def test_hold_clustered_errors_cover_the_truth_per_sample_errors_do_not() -> None:
    """Hold-level scatter of 2 counts (slosh, hysteresis) over 3 counts of white noise: the
    stated +-2 se covers slope and offset about 95 % of the time; per-sample OLS errors
    (independent samples assumed) cover the slope in under a third of the calibrations."""
    rng = np.random.default_rng(7)
    n_rep = 300
    hit_ols = 0
    means, ses = [], []
    for _ in range(n_rep):
        hi, y = _campaign(rng, hold_sd=2.0)
        m = hold_means(y, hi, X_H.size)
        means.append(m.mean)
        ses.append(m.se)
        ols = fit_line(X_H[hi], y)
        hit_ols += abs(float(ols.slope) - 0.6) <= 2 * float(ols.slope_se)
    f = fit_hold_lines(X_H, np.array(means), np.array(ses))
    hit_s = int(np.sum(np.abs(f.slope - 0.6) <= 2 * f.slope_se))
    hit_o = int(np.sum(np.abs(f.offset - 2100.0) <= 2 * f.offset_se))
    assert 0.90 <= hit_s / n_rep <= 0.99
    assert 0.90 <= hit_o / n_rep <= 0.99
    assert hit_ols / n_rep < 0.33


def test_too_few_holds_give_no_error_not_a_number() -> None:
    f = fit_hold_line(X_H[:2], 2100.0 + 0.6 * X_H[:2], np.ones(2))
    assert f.slope == pytest.approx(0.6) and np.isnan(f.slope_se)
    g = fit_hold_line([1.0, 1.0, 1.0], [1.0, 2.0, 3.0], np.ones(3))
    assert np.isnan(g.slope)


DIRS = np.array([0.0, 1.0, -1.0, 1.0, 1.0, 1.0, -1.0])  # approach from below (+1) / above (-1)


def test_direction_term_removes_the_hysteresis_bias_of_the_slope() -> None:
    """A play-type reading lags by eta d (eta = -5 counts): holds at positive dP approached
    from below and at negative dP from above tilt a plain line; the direction term does not,
    and its +-2 se covers slope and offset in about 95 % of calibrations."""
    rng = np.random.default_rng(8)
    x_h = np.array([0.0, 300.0, -600.0, 600.0, 150.0, 450.0, -300.0])
    n_rep, eta = 300, -5.0
    y = 2100.0 + 0.6 * x_h + eta * DIRS + rng.normal(0, 1.0, (n_rep, x_h.size))
    f = fit_hold_lines(x_h, y, np.full(x_h.size, 1.0), DIRS)
    hit_s = int(np.sum(np.abs(f.slope - 0.6) <= 2 * f.slope_se))
    hit_o = int(np.sum(np.abs(f.offset - 2100.0) <= 2 * f.offset_se))
    g = fit_hold_lines(x_h, y, np.full(x_h.size, 1.0))
    plain_bias = g.slope - 0.6
    plain_hit = int(np.sum(np.abs(g.slope - 0.6) <= 2 * g.slope_se))
    assert 0.90 <= hit_s / n_rep <= 0.995 and 0.90 <= hit_o / n_rep <= 0.995
    assert abs(np.mean(plain_bias)) > 5 * np.std(plain_bias) / np.sqrt(n_rep)  # biased
    assert plain_hit / n_rep < hit_s / n_rep
    one = fit_hold_line(x_h, 2100.0 + 0.6 * x_h + eta * DIRS, np.full(7, 0.1), DIRS)
    assert one.hysteresis == pytest.approx(eta, abs=1e-6)


def test_one_sided_holds_use_the_prior_and_carry_its_uncertainty() -> None:
    """Every hold but the first approached from below: eta is confounded with the offset, so
    the ring's pooled half-loop corrects the offset and its spread widens the offset's se."""
    x_h = np.array([0.0, 300.0, -600.0, 600.0, 150.0, 450.0, -300.0])
    d = np.array([0.0, 1, 1, 1, 1, 1, 1])
    rng = np.random.default_rng(9)
    y = 2100.0 + 0.6 * x_h - 5.0 * d + rng.normal(0, 0.5, 7)
    none = fit_hold_line(x_h, y, np.full(7, 0.1), d)  # no prior: plain line, biased offset
    assert np.isnan(none.hysteresis)
    wide = fit_hold_line(x_h, y, np.full(7, 0.1), d, eta_prior=(-5.0, 2.0))
    assert abs(wide.offset - 2100.0) < abs(none.offset - 2100.0)
    assert abs(wide.offset - 2100.0) <= 2 * wide.offset_se
    assert wide.offset_se > none.offset_se
    assert wide.hysteresis == -5.0 and wide.hysteresis_se == 2.0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=25))
def test_the_fit_median_is_np_median_bit_for_bit(values: list[float]) -> None:
    v = np.array(values)
    assert _median(v) == float(np.median(v))
    assert np.isnan(_median(np.append(v, np.nan)))


def test_absolute_ring_holds_slope_se_is_not_inflated_by_their_leverage() -> None:
    """The hold design of an absolute ring (issue 29: the absolute realistic campaign's cal-1
    ring 1 module 3, seven holds at seven depths whose heads span 4.4 kPa, directions
    alternating, so the eta column is fitted): its leverages reach 0.81, where the ordinary
    jackknife (HC3-like) multiplies a hold's share of the variance by 1 / (1 - l) = 5. On
    1500 calibrations with equal hold scatter it stated slope SEs 2.40 times the rms error
    (+-1 se 0.86; on the campaign itself 0.52 / 0.44 % against errors of 0.13 / 0.19 %);
    the weighted form (J1) 1.42, which is the t_4 factor 1.43 and no more (+-1 se 0.73)."""
    x = np.array([-396.0, 2245.0, -1915.0, 651.0, -2168.0, 1442.0, 141.0]) + 500.0
    d = np.array([0.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    assert leverages(np.column_stack([np.ones(7), x, d]), np.ones(7)).max() > 0.8
    rng = np.random.default_rng(5)
    f = fit_hold_lines(x, 1e5 + x + rng.normal(0.0, 3.0, (1500, 7)), np.full(7, 3.0), d)
    e, s = f.slope - 1.0, f.slope_se
    ratio = float(np.sqrt(np.mean(s**2) / np.mean(e**2)))
    assert ratio < 1.15 * small_sample_factor(7, 3), ratio
    assert 0.64 <= float(np.mean(np.abs(e) < s)) <= 0.80


@pytest.mark.parametrize("design", ["plain", "directions", "one-sided", "confounded"])
def test_the_batch_is_fit_hold_line_row_by_row(design: str) -> None:
    """:func:`fit_hold_lines` (the Monte Carlos' batch entry point above) gives what
    :func:`fit_hold_line` gives for each calibration, with outlying holds (Huber weights below
    1) and hold SEs of their own: to 1e-8 relative (the IRLS stops within its tolerance after
    a step more or less), the NaNs where it has them; a direction confounded with x (rank
    deficient with the eta column) falls back to the plain line as the single fit does."""
    rng = np.random.default_rng(21)
    x = X_H if design != "confounded" else np.array([-3.0, -3, 3, 3, -3, 3, 3]) * 100.0
    d = {
        "plain": None,
        "directions": DIRS,
        "one-sided": np.array([0.0, 1, 1, 1, 1, 1, 1]),
        "confounded": np.sign(x),
    }[design]
    y = 2100.0 + 0.6 * x + rng.normal(0.0, 2.0, (30, 7)) + (rng.random((30, 7)) < 0.1) * 40.0
    se = rng.uniform(0.5, 3.0, (30, 7))
    batch = fit_hold_lines(x, y, se, d)
    single = [fit_hold_line(x, y[i], se[i], d) for i in range(y.shape[0])]
    assert (batch.weights < 1).any()
    for name in ("slope", "offset", "slope_se", "offset_se", "slope_offset_cov", "hysteresis"):
        got = getattr(batch, name)
        want = np.array([getattr(f, name) for f in single])
        np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(batch.hysteresis_se, [f.hysteresis_se for f in single], rtol=1e-8)
    np.testing.assert_allclose(batch.weights, [f.weights for f in single], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(batch.residual, [f.residual for f in single], rtol=1e-8, atol=1e-8)
    with pytest.raises(ValueError, match="finite"):
        fit_hold_lines(x, np.full((2, 7), np.nan), se[:2], d)
