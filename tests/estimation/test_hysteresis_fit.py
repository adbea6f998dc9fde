"""Hysteresis widths: the jackknife bound (W2) and the fit on every sample (W3)."""

from __future__ import annotations

import math

import numpy as np

from pipeline.estimation.hysteresis_fit import (
    MIN_WEIGHT_FRACTION,
    WIDTH_GRID_PA,
    HoldSeries,
    _deleted_line_change,
    _hold_means,
    bounded_away,
    hold_means_allow,
    hold_rows,
    hold_widths,
    reading_noise,
    ring_hold_widths,
    sample_widths,
    segment_weights,
    width_bound,
)
from pipeline.physics import hysteresis as hy
from pipeline.physics.fourier import design_matrix, port_differences
from pipeline.physics.hydrostatics import static_dp


def test_a_sharp_width_is_kept_and_a_loose_or_small_one_is_not() -> None:
    # merged example campaign, cal-1 ring1 module 2: 19.7 +- 3.1 Pa from 7 holds (true 21.9)
    assert bounded_away(19.7, 3.1, 7, 5.0)
    # cal-1 ring1 module 5: 17.6 +- 8.4 Pa, lower bound 1.3 Pa
    assert not bounded_away(17.6, 8.4, 7, 5.0)
    # below the grid's resolution, however tight
    assert not bounded_away(4.0, 0.0, 7, 5.0)
    assert not bounded_away(math.nan, 1.0, 7, 5.0)
    assert not bounded_away(20.0, math.nan, 7, 5.0)
    assert not bounded_away(20.0, 1.0, 1, 5.0)


def _rotating_ring(
    widths: np.ndarray, flow_pa: float, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A six-module ring rolled between holds while a mode-1 'stirred flow' sloshes.

    Returns stamps [ns], counts, static dP [Pa], the mode-1 design and the slopes.
    """
    rng = np.random.default_rng(seed)
    gamma = np.radians(30.0 + 60.0 * np.arange(6))
    alpha = np.radians(60.0)
    t = np.arange(0.0, 98.0, 0.01)
    targets = np.radians([0.0, 30.0, -58.0, -84.0, 52.0])
    roll = np.full(t.size, targets[0])
    for i in range(1, targets.size):
        t0 = 14.0 + 21.0 * (i - 1)
        s = np.clip((t - t0) / 7.0, 0.0, 1.0)
        s = s * s * (3 - 2 * s)
        roll = np.where(t >= t0, targets[i - 1] + s * (targets[i] - targets[i - 1]), roll)
    g = np.stack([np.zeros(t.size), np.sin(roll), np.cos(roll)], axis=1)
    x = static_dp(g, gamma, alpha, 1000.0, 9.81, 0.1)
    # mode-1 slosh at 0.6 Hz with a rotating phase, amplitude ``flow_pa``
    coef = np.stack(
        [flow_pa * np.sin(2 * np.pi * 0.6 * t), flow_pa * np.cos(2 * np.pi * 0.47 * t)], axis=1
    )
    flow = port_differences(coef, gamma, alpha)
    slope = np.full(6, 1.9)
    counts = 2000.0 + slope * hy.reading(x + flow, widths, hy.PLAY_WEIGHT)
    counts = counts + rng.normal(0.0, 0.5, counts.shape)
    return (t * 1e9), counts, x, design_matrix(gamma, alpha, 1), slope


def test_sample_widths_see_through_a_mode_1_stirred_flow() -> None:
    widths = np.array([36.0, 23.0, 0.0, 28.0, 42.0, 26.0])
    t_ns, counts, x, a, slope = _rotating_ring(widths, flow_pa=60.0)
    fit = sample_widths(t_ns, counts, x, a, np.zeros(6), slope, 4, 9)
    assert np.all(np.abs(fit.width_pa - widths) < 2.0), fit
    assert fit.width_pa[2] == 0.0
    assert np.all(fit.width_se_pa[widths > 0] < 2.0), fit


def test_sample_widths_leave_a_linear_sensor_alone() -> None:
    t_ns, counts, x, a, slope = _rotating_ring(np.zeros(6), flow_pa=60.0, seed=1)
    fit = sample_widths(t_ns, counts, x, a, np.zeros(6), slope, 4, 9)
    assert np.all(fit.width_pa == 0.0), fit


def _hold_index(t_ns: np.ndarray) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Holds of :func:`_rotating_ring`: 14 s each, 7 s rotations between them."""
    t = t_ns * 1e-9
    idx = np.full(t.size, -1, dtype=np.int64)
    spans = [(21.0 * i, 21.0 * i + 14.0) for i in range(5)]
    for h, (a, b) in enumerate(spans):
        idx[(t >= a + 2.0) & (t < b)] = h
    return idx, spans


def test_hold_means_reject_a_width_on_a_linear_sensor_and_allow_the_true_one() -> None:
    widths = np.array([36.0, 23.0, 0.0, 28.0, 42.0, 26.0])
    for true, tried, allowed in ((np.zeros(6), np.full(6, 20.0), False), (widths, widths, True)):
        t_ns, counts, x, _a, slope = _rotating_ring(true, flow_pa=0.0)
        idx, spans = _hold_index(t_ns)
        xh = np.stack([x[idx == h].mean(axis=0) for h in range(len(spans))])
        ok = hold_means_allow(xh, counts, idx, slope, tried, 9)
        assert np.all(ok[tried > 0] == allowed), (true, ok)


def _plain_hold_curves(
    xh: np.ndarray, counts: np.ndarray, idx: np.ndarray, slope: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """hold_widths' hold means by their plain construction: every sample compensated at every
    width, then one boolean mask per hold."""
    cw = hy.compensate_widths(counts, np.abs(slope)[:, None] * WIDTH_GRID_PA, hy.PLAY_WEIGHT, 9)
    ok = (idx >= 0) & np.isfinite(counts[:, k])
    holds = np.unique(idx[ok])
    holds = holds[np.isfinite(xh[holds, k])]
    return holds, np.stack([cw[ok & (idx == h), k, :].mean(axis=0) for h in holds])


def test_hold_means_of_the_hold_samples_equal_the_plain_construction_bit_for_bit() -> None:
    widths = np.array([36.0, 23.0, 0.0, 28.0, 42.0, 26.0])
    t_ns, counts, x, _a, slope = _rotating_ring(widths, flow_pa=20.0)
    counts[3000:3100, 1] = np.nan  # a gap inside a hold of one module
    idx, spans = _hold_index(t_ns)
    idx[(t_ns * 1e-9 > 44.0) & (t_ns * 1e-9 < 46.0)] = 0  # a hold out of time order
    xh = np.stack([x[idx == h].mean(axis=0) for h in range(len(spans))])
    rows = hold_rows(idx)
    cw = hy.compensate_widths(counts, np.abs(slope)[:, None] * WIDTH_GRID_PA, 0.5, 9, rows)
    for k in range(6):
        holds, cm = _hold_means(cw[:, k, :], idx[rows], np.isfinite(counts[rows, k]))
        want_h, want = _plain_hold_curves(xh, counts, idx, slope, k)
        keep = np.isfinite(xh[holds, k])
        assert np.array_equal(holds[keep], want_h)
        assert np.array_equal(cm[keep], want)
    # every module at once (where every hold sample is usable): the same sums per column
    use = np.ones(rows.size, bool)
    h_all, m_all = _hold_means(cw.reshape(rows.size, -1), idx[rows], use)
    for k in range(6):
        holds, cm = _hold_means(cw[:, k, :], idx[rows], use)
        assert np.array_equal(h_all, holds)
        assert np.array_equal(m_all.reshape(holds.size, 6, -1)[:, k, :], cm, equal_nan=True)


def test_the_widths_of_two_rings_at_once_equal_one_ring_at_a_time() -> None:
    rings = []
    for seed, true in ((0, np.array([36.0, 23.0, 0.0, 28.0, 42.0, 26.0])), (1, np.zeros(6))):
        t_ns, counts, x, _a, slope = _rotating_ring(true, flow_pa=10.0, seed=seed)
        idx, spans = _hold_index(t_ns)
        xh = np.stack([x[idx == h].mean(axis=0) for h in range(len(spans))])
        cut = 200 * seed  # histories of different lengths
        rings.append(HoldSeries(xh, counts[cut:], idx[cut:], slope))
    both = ring_hold_widths(rings, WIDTH_GRID_PA, 9)
    for s, (w, se) in zip(rings, both, strict=True):
        w1, se1 = hold_widths(s.x_hold_pa, s.counts, s.hold_index, s.slope, WIDTH_GRID_PA, 9)
        assert np.array_equal(w, w1, equal_nan=True) and np.array_equal(se, se1, equal_nan=True)


def _rotations(t_ns: np.ndarray, n_holds: int) -> tuple[np.ndarray, np.ndarray]:
    """The rotation (one jackknife block: a rotation and the hold after it, split at the hold
    midpoints) and the hold (-1 while rotating) of every sample of a ring rolled between
    ``n_holds`` holds of 14 s, 7 s apart (:func:`_rotating_ring`, :func:`_stirred_ring`)."""
    t = t_ns * 1e-9
    rot = np.searchsorted(np.array([21.0 * i + 17.5 for i in range(n_holds - 1)]), t)
    idx = np.full(t.size, -1, dtype=np.int64)
    for h in range(n_holds):
        idx[(t >= 21.0 * h + 2.0) & (t < 21.0 * h + 14.0)] = h
    return rot.astype(np.int64), idx


def test_the_smallest_width_resolved_at_the_noise_floor() -> None:
    # docs/calibration.md "The smallest width resolved": 0.5 counts of noise (0.26 Pa at
    # 1.9 counts/Pa), five holds: 2 Pa is identified, 0.3 Pa (below one count, 0.53 Pa) is
    # not, with a bound above it; a sensor without play is not identified either
    widths = np.array([2.0, 0.0, 0.3, 2.0, 8.0, 0.3])
    t_ns, counts, x, a, slope = _rotating_ring(widths, flow_pa=60.0)
    rot, idx = _rotations(t_ns, 5)
    fit = sample_widths(
        t_ns, counts, x, a, np.zeros(6), slope, 4, 9, blocks=rot, segments=2 * rot + (idx >= 0)
    )
    ident = fit.width_pa > 0
    assert ident.tolist() == [True, False, False, True, True, False], fit
    assert np.all(np.abs(fit.width_pa - widths)[ident] < 0.1 * widths[ident] + 0.05), fit
    bound = width_bound(fit.width_pa, fit.width_se_pa, fit.raw_width_pa)
    assert np.all(bound[~ident] >= widths[~ident]), bound
    # the same design at 8 counts of noise (4.2 Pa): 2 Pa is below its floor (not
    # identified, under its bound), 8 Pa is still seen (low by the play the noise engages);
    # with the noise doubled the fit loses it, so its stated SE (the noise term, W8) is the
    # size of the loop, while the keep rule, on the jackknife alone, keeps it
    rng = np.random.default_rng(5)
    noisy = counts + rng.normal(0.0, 8.0, counts.shape)
    lost = sample_widths(t_ns, noisy, x, a, np.zeros(6), slope, 4, 9, blocks=rot)
    small = widths <= 2.0
    assert np.all(lost.width_pa[small] == 0.0), lost
    assert np.all(width_bound(lost.width_pa, lost.width_se_pa, lost.raw_width_pa)[small] >= 2.0)
    assert 5.0 < lost.width_pa[4] < 9.0, lost
    assert lost.noise_term_pa is not None and lost.noise_term_pa[4] > 0.5 * lost.width_pa[4]


def _stirred_ring(
    widths: np.ndarray, stir_pa: float, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A six-module ring rolled between nine holds while the rotations stir a mode-2 flow
    (the separated flow's, which the mode-1 projection of (W3) leaves in) of amplitude
    ``stir_pa``, still in the holds. Returns stamps [ns], counts, static dP [Pa], the mode-1
    design and the slopes."""
    rng = np.random.default_rng(seed)
    gamma = np.radians(30.0 + 60.0 * np.arange(6))
    alpha = np.radians(60.0)
    targets = np.radians([0.0, 30.0, -58.0, -84.0, 52.0, 75.0, -20.0, -70.0, 40.0])
    t = np.arange(0.0, 21.0 * (targets.size - 1) + 14.0, 0.01)
    roll = np.full(t.size, targets[0])
    moving = np.zeros(t.size, dtype=bool)
    for i in range(1, targets.size):
        t0 = 14.0 + 21.0 * (i - 1)
        moving |= (t >= t0) & (t < t0 + 7.0)
        s = np.clip((t - t0) / 7.0, 0.0, 1.0)
        s = s * s * (3 - 2 * s)
        roll = np.where(t >= t0, targets[i - 1] + s * (targets[i] - targets[i - 1]), roll)
    g = np.stack([np.zeros(t.size), np.sin(roll), np.cos(roll)], axis=1)
    x = static_dp(g, gamma, alpha, 1000.0, 9.81, 0.1)
    phase = rng.uniform(0.0, 2 * np.pi, 2)
    coef = np.stack(
        [np.sin(2 * np.pi * 0.9 * t + phase[0]), np.sin(2 * np.pi * 0.7 * t + phase[1])]
    )
    flow = stir_pa * moving[:, None] * (coef.T @ design_matrix(gamma, alpha, 2)[:, 2:4].T)
    slope = np.full(6, 1.9)
    counts = 2000.0 + slope * hy.reading(x + flow, widths, hy.PLAY_WEIGHT)
    counts = counts + rng.normal(0.0, 0.5, counts.shape)
    return t * 1e9, counts, x, design_matrix(gamma, alpha, 1), slope


def test_sample_widths_weigh_out_a_stirred_flow_beyond_mode_1() -> None:
    # (W3'): 30 Pa of mode-2 flow while rotating takes the widths of the unweighted fit
    # towards 0 (as in the ensemble member with 0.9 m/s of stirred flow per rad/s); weighted
    # by each stretch's residual the holds carry the fit
    widths = np.array([36.0, 23.0, 0.0, 28.0, 42.0, 26.0])
    t_ns, counts, x, a, slope = _stirred_ring(widths, stir_pa=30.0)
    rot, idx = _rotations(t_ns, 9)
    plain = sample_widths(t_ns, counts, x, a, 0.7 * widths, slope, 4, 9, blocks=rot)
    weighed = sample_widths(
        t_ns, counts, x, a, 0.7 * widths, slope, 4, 9, blocks=rot, segments=2 * rot + (idx >= 0)
    )
    err_plain = float(np.mean(np.abs(plain.raw_width_pa - widths)))
    err_weighed = float(np.mean(np.abs(weighed.raw_width_pa - widths)))
    assert err_plain > 15.0, plain
    assert err_weighed < 10.0, weighed


def test_segment_weights_are_the_inverse_residual_variance_per_stretch() -> None:
    e2 = np.array([1.0, 3.0, 100.0, 300.0, 0.0, 0.0])
    seg = np.array([0, 0, 1, 1, 2, 2])
    w = segment_weights(e2, seg)
    # stretch 0: mean 2 -> 1/2, stretch 1: mean 200 -> 1/200, normalised to a largest of 1;
    # a stretch without residual (exactly fitted) gets the floor, not an infinite weight
    assert np.allclose(w[:4], [1.0, 1.0, 0.01, 0.01])
    assert np.all(w[4:] == MIN_WEIGHT_FRACTION)


def test_the_noise_term_covers_the_noise_bias_the_jackknife_misses() -> None:
    # (W8), a Monte Carlo: 3 counts of noise (1.6 Pa) on widths of 12-40 Pa under a weak
    # mode-1 slosh (10 Pa): the noise opens the compensating play and every width comes out
    # high by 1-2.5 Pa, the same way in every rotation, so the rotation jackknife (0.2-1.3 Pa)
    # covers few of them; with the noise term in quadrature they lie inside +-2 SE
    widths = np.array([12.0, 20.0, 30.0, 16.0, 25.0, 40.0])
    t_ns, counts, x, a, slope = _rotating_ring(widths, flow_pa=10.0)
    rot, idx = _rotations(t_ns, 5)
    z_new, z_jk = [], []
    for seed in range(3):
        noisy = counts + np.random.default_rng(100 + seed).normal(0.0, 3.0, counts.shape)
        fit = sample_widths(
            t_ns, noisy, x, a, widths, slope, 4, 9, blocks=rot, segments=2 * rot + (idx >= 0)
        )
        assert fit.noise_term_pa is not None and fit.line_term_pa is not None
        jk = np.sqrt(fit.width_se_pa**2 - fit.noise_term_pa**2 - fit.line_term_pa**2)
        err = fit.raw_width_pa - widths
        assert np.all(err > 0.5), fit  # the noise's bias: high
        z_new += list(np.abs(err / fit.width_se_pa))
        z_jk += list(np.abs(err / jk))
    assert np.mean(np.array(z_jk) <= 2.0) < 0.5, z_jk
    assert np.mean(np.array(z_new) <= 2.0) >= 0.9, z_new
    # without blocks (the refits that need only the raw widths) no term is computed
    plain = sample_widths(t_ns, noisy, x, a, widths, slope, 4, 9)
    assert plain.noise_term_pa is None and plain.line_term_pa is None


def test_the_noise_refits_without_a_jackknife_give_the_same_raw_widths() -> None:
    # (W8)'s refits need only the raw widths: without the deleted solutions they are the same
    # bit for bit, with no SE (so nothing kept); the term built on them is unchanged
    widths = np.array([12.0, 20.0, 30.0, 16.0, 25.0, 40.0])
    t_ns, counts, x, a, slope = _rotating_ring(widths, flow_pa=10.0)
    rot, idx = _rotations(t_ns, 5)
    noisy = counts + np.random.default_rng(7).normal(0.0, 3.0, counts.shape)
    seg = 2 * rot + (idx >= 0)
    args = (t_ns, noisy, x, a, widths, slope, 4, 9)
    full = sample_widths(*args, blocks=rot, segments=seg, noise_term=False)
    bare = sample_widths(*args, blocks=rot, segments=seg, noise_term=False, jackknife=False)
    assert np.array_equal(bare.raw_width_pa, full.raw_width_pa)
    assert np.all(np.isnan(bare.width_se_pa)) and np.all(bare.width_pa == 0.0)
    assert np.all(np.isfinite(full.width_se_pa)) and np.all(full.width_pa > 0.0)


def test_reading_noise_recovers_white_noise_under_a_slow_signal() -> None:
    # (W8)'s sigma: white noise of 0.7 and 2.5 counts on a slow 0.3 Hz swing of 400 counts,
    # through the compensation's 9-sample smoothing and without smoothing
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 60.0, 0.01)
    sigma = np.array([0.7, 2.5])
    values = (
        400.0 * np.sin(2 * np.pi * 0.3 * t)[:, None] + rng.normal(0.0, 1.0, (t.size, 2)) * sigma
    )
    for smooth in (9, 1):
        got, h0 = reading_noise(values, smooth)
        assert np.allclose(got, sigma, rtol=0.05), (smooth, got)
    # the centre weight of a 9-point quadratic Savitzky-Golay fit is 59 / 231
    assert math.isclose(reading_noise(values, 9)[1], 59.0 / 231.0, rel_tol=1e-9)


def test_the_deleted_line_change_is_the_line_refitted_without_the_rows() -> None:
    rng = np.random.default_rng(4)
    x = rng.normal(0.0, 300.0, (200, 3))
    c0 = 1000.0 + 1.9 * x + rng.normal(0.0, 2.0, x.shape)
    y = np.stack(
        [
            (c0[:, m] - np.polyval(np.polyfit(x[:, m], c0[:, m], 1), 0.0))
            / np.polyfit(x[:, m], c0[:, m], 1)[0]
            - x[:, m]
            for m in range(3)
        ],
        axis=1,
    )
    keep = np.arange(200) >= 50
    dy = _deleted_line_change(c0, x, y, keep)
    for m in range(3):
        s_m, o_m = np.polyfit(x[keep, m], c0[keep, m], 1)
        assert np.allclose(y[:, m] + dy[:, m], (c0[:, m] - o_m) / s_m - x[:, m])


def test_the_bound_floor_is_the_resolution_of_the_fit_that_made_the_raw_width() -> None:
    # W5: the hold-mean grid's 5 Pa step by default; one ADC count (1 / |slope| Pa) for the
    # continuous sample fit: a raw width of 0 with SE 0.5 Pa at 1.9 counts/Pa is bounded by
    # 0.53 + 1.0 Pa, not 5 + 1.0 Pa; a raw width above the floor keeps its own value; an
    # identified width has no bound
    w = np.array([0.0, 0.0, 12.0])
    se = np.array([0.5, 0.5, 1.0])
    raw = np.array([0.0, 3.0, 12.0])
    grid = width_bound(w, se, raw)
    count = width_bound(w, se, raw, floor_pa=1.0 / np.full(3, 1.9))
    assert np.allclose(grid[:2], [6.0, 6.0]) and np.isnan(grid[2])
    assert np.allclose(count[:2], [1.0 / 1.9 + 1.0, 4.0]) and np.isnan(count[2])
    assert np.allclose(width_bound(w, se, raw, floor_pa=2.0)[:2], [3.0, 4.0])


def _upper_quantile(centre: np.ndarray, se: np.ndarray, p: float) -> np.ndarray:
    """The p-quantile of N(centre, se^2) truncated to w >= 0 (U5''')."""
    from scipy.stats import norm

    lo = norm.cdf(-centre / se)
    return np.asarray(centre + se * norm.ppf(lo + p * (1.0 - lo)), dtype=np.float64)


def test_a_width_not_identified_is_covered_by_its_truncated_normal_and_the_noise_floor() -> None:
    # U5''' (docs/dynamic-forces.md): a Monte Carlo over this fit (the calibration's: 100 Hz,
    # 9-sample smoothing, W8 terms) with sub-count loops on quantised readings. At 0.5 counts
    # of noise raw +- se covers them (the signal's sweep dithers the quantisation) and the
    # noise floor is negligible; at 3 counts the fit loses about a count of every loop with a
    # small SE (a 1-count loop fitted 0 +- 0.2 counts), so raw +- se misses it and only the
    # floor of the width the noise hides, 0.12 sigma^2 counts, covers it (measured: at 0.5
    # counts 20 of 20 missed loops under the 97.5 % point of N+(raw, se); at 3 counts 2 of 16
    # under N+(raw, se)'s, 16 of 16 under N+(max(raw, floor), se)'s)
    from pipeline.physics.width_prior import hidden_width

    counts_pa = 1.0 / 1.9
    for noise, widths_counts, raw_cover_at_least, raw_cover_below in (
        (0.5, np.array([0.0, 0.25, 0.5, 1.0, 0.5, 0.25]), 0.9, None),
        (3.0, np.array([0.0, 1.0, 0.5, 1.0, 0.0, 1.0]), None, 0.5),
    ):
        hits_raw, hits_floor, n = 0, 0, 0
        for seed in range(4):
            widths = widths_counts * counts_pa
            t_ns, counts, x, a, slope = _rotating_ring(widths, flow_pa=60.0, seed=seed)
            extra = np.random.default_rng(100 + seed).normal(
                0.0, math.sqrt(noise**2 - 0.25), counts.shape
            )
            counts = np.round(counts + extra)
            rot, idx = _rotations(t_ns, 5)
            fit = sample_widths(
                t_ns,
                counts,
                x,
                a,
                np.zeros(6),
                slope,
                4,
                9,
                blocks=rot,
                segments=2 * rot + (idx >= 0),
            )
            floor = hidden_width(reading_noise(counts, 9)[0], slope)
            missed = (fit.width_pa == 0) & (widths > 0)
            raw = fit.raw_width_pa[missed]
            se = fit.width_se_pa[missed]
            hits_raw += int(np.sum(widths[missed] <= _upper_quantile(raw, se, 0.975)))
            centre = np.maximum(raw, floor[missed])
            hits_floor += int(np.sum(widths[missed] <= _upper_quantile(centre, se, 0.975)))
            n += int(missed.sum())
            if noise < 1.0:
                assert np.all(floor < 0.05 * counts_pa), floor
        assert n >= 8, n
        assert hits_floor / n >= 0.9, (noise, hits_floor, n)
        if raw_cover_at_least is not None:
            assert hits_raw / n >= raw_cover_at_least, (noise, hits_raw, n)
        if raw_cover_below is not None:
            assert hits_raw / n < raw_cover_below, (noise, hits_raw, n)
