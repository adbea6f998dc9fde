"""The after-window offset (U2''), the drift's random walk between the windows (U8) and the
stamp jitter (U9) of pipeline/physics/uncertainty.py, each against a brute-force Monte Carlo
that builds the error the way it arises, and each shown to matter: without it the +-2 sigma
band of the same Monte Carlo misses.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.physics.trial_summary import summary_se
from pipeline.physics.uncertainty import (
    BRIDGE_TERMS,
    ErrorModel,
    bridge_remainder,
    bridge_terms,
    constant_sensitivities,
    drift_shape,
    force_variance,
    force_weights,
    spacing_histogram,
    stamp_jitter_s,
    walk_variance,
)

GAMMA = np.array([np.pi / 6 * (2 * k + 1) for k in range(6)])
ALPHA = np.pi / 3
FS = 50.0  # samples per second of the Monte Carlo trials


def _zero_walks(
    rng: np.random.Generator, n_trials: int, t: np.ndarray, k: int, diffusion: float
) -> np.ndarray:
    """Random-walk zeros (n_trials, T, K) [Pa] of diffusion ``diffusion`` [Pa^2/s]."""
    scale = np.sqrt(diffusion * np.diff(t, prepend=t[0]))[None, :, None]
    steps = scale * rng.normal(0.0, 1.0, (n_trials, t.size, k))
    return np.cumsum(steps, axis=1)


def _line_offsets(
    zero: np.ndarray,
    noise: np.ndarray,
    t: np.ndarray,
    before: tuple[float, float],
    after: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What ``dynamic`` does (estimation/dynamic.py ``_drifting_offsets``): each window's mean
    of the reading, the line through both at their mid-times; returns the offset's error
    (n, T, K), the drifts (n, K) and lambda (T,)."""
    reading = zero + noise
    inb = (t >= before[0]) & (t <= before[1])
    ina = (t >= after[0]) & (t <= after[1])
    o_b = reading[:, inb].mean(axis=1)
    o_a = reading[:, ina].mean(axis=1)
    t_b, t_a = np.mean(before), np.mean(after)
    lam = (t - t_b) / (t_a - t_b)
    line = o_b[:, None, :] + lam[None, :, None] * (o_a - o_b)[:, None, :]
    return line - zero, o_a - o_b, lam


def test_walk_bridge_and_window_errors_match_a_monte_carlo() -> None:
    """Per module: Var(offset error) = (1 - l)^2 V_b + l^2 V_a + D T shape(l) (U2'', U8 with
    the windows' lengths), and walk_variance recovers D T from the drifts."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 70.0, 1.0 / FS)
    before, after = (0.0, 4.0), (66.0, 68.0)  # a short window after: V_a = 2 V_b
    sigma, diffusion = 3.0, 0.05  # Pa, Pa^2/s
    zero = _zero_walks(rng, 3000, t, 1, diffusion)
    err, drift, lam = _line_offsets(zero, rng.normal(0, sigma, zero.shape), t, before, after)
    n_b = np.sum((t >= before[0]) & (t <= before[1]))
    n_a = np.sum((t >= after[0]) & (t <= after[1]))
    v_b, v_a = sigma**2 / n_b, sigma**2 / n_a
    span = np.mean(after) - np.mean(before)
    lengths = (4.0 / span, 2.0 / span)
    walk = diffusion * span * drift_shape(lam, lengths)
    want = (1 - lam) ** 2 * v_b + lam**2 * v_a + walk
    got = err[:, :, 0].var(axis=0)
    middle = (t > before[1]) & (t < after[0])
    # 3000 draws: 2.6 % rms sampling error of a variance
    np.testing.assert_allclose(got[middle], want[middle], rtol=0.1)
    assert abs(np.mean(got[middle] / want[middle]) - 1) < 0.03
    # the point-window form |l (1 - l)| is 40 % high just after the window before
    point = (1 - lam) ** 2 * v_b + lam**2 * v_a + diffusion * span * np.abs(lam * (1 - lam))
    first = np.flatnonzero(middle)[0]
    assert point[first] > 1.25 * got[first]
    est = np.mean([walk_variance(d, [v_b], [v_a], lengths) for d in drift])
    assert abs(est / (diffusion * span) - 1) < 0.08  # the clip adds a little


def _model(t: np.ndarray, lam: np.ndarray, k: int = 6, **kw: object) -> ErrorModel:
    base: dict[str, object] = {
        "sigma_q": np.zeros((k, k)),
        "n_quiet": np.full(k, np.inf),
        "slope_rel_se": np.zeros(k),
        "dp_from_quiet": np.zeros((t.size, k)),
        "static_rate": np.zeros((t.size, k)),
        "latency_se_s": 0.0,
    }
    base.update(kw)
    return ErrorModel(**base)  # type: ignore[arg-type]


def _coverage(err: np.ndarray, se: np.ndarray) -> float:
    return float(np.mean(np.abs(err) <= 2 * se[None, :]))


def test_force_offset_and_drift_terms_cover_a_monte_carlo_and_matter() -> None:
    """The force of a ring whose zeros wander and whose window after is short: the stated
    offset + drift variance equals the Monte Carlo's, with a module failing mid-trial (a
    second pattern) and one without a drift line; the band without U2'' and U8 misses."""
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 60.0, 1.0 / FS)
    before, after = (0.0, 3.0), (57.0, 58.0)
    valid = np.ones((t.size, 6), bool)
    valid[1500:, 4] = False
    wy, _ = force_weights(valid, GAMMA, ALPHA, 3, 3, "observable", 0.1, 0.56)
    a = rng.normal(size=(6, 6))
    sigma = 0.3 * (a @ a.T) + 4.0 * np.eye(6)  # correlated (attitude) and own noise [Pa^2]
    chol = np.linalg.cholesky(sigma)
    n_draws, diffusion = 1500, 0.2
    zero = _zero_walks(rng, n_draws, t, 6, diffusion)
    zero[:, :, 2] = 0.0  # module 3 keeps o_b all trial (no line): its zero does not wander
    noise = rng.normal(size=(n_draws, t.size, 6)) @ chol.T
    err, drift, lam = _line_offsets(zero, noise, t, before, after)
    inb = (t >= before[0]) & (t <= before[1])
    err[:, :, 2] = noise[:, inb, 2].mean(axis=1)[:, None]  # its o_b's error alone
    n_b = float(np.sum((t >= before[0]) & (t <= before[1])))
    n_a = float(np.sum((t >= after[0]) & (t <= after[1])))
    span = np.mean(after) - np.mean(before)
    n_after = np.full(6, n_a)
    n_after[2] = 0.0
    walk = np.full(6, diffusion * span)
    walk[2] = 0.0
    model = _model(
        t,
        lam,
        sigma_q=sigma,
        n_quiet=np.full(6, n_b),
        drift_frac=lam,
        n_after=n_after,
        walk_var=walk,
        drift_shape=drift_shape(lam, (3.0 / span, 1.0 / span)),
    )
    w = np.where(np.isfinite(wy), wy, 0.0)
    f_err = np.einsum("tk,ntk->nt", w, err)
    var = force_variance(wy, model)
    assert var.drift is not None
    stated = var.offset + var.drift
    middle = (t > before[1]) & (t < after[0])
    got = f_err.var(axis=0)
    np.testing.assert_allclose(got[middle], stated[middle], rtol=0.15)
    assert abs(np.mean(got[middle] / stated[middle]) - 1) < 0.04
    se = np.sqrt(stated[middle])
    assert 0.93 <= _coverage(f_err[:, middle], se) <= 0.97
    # without the window after's own error and the walk (the offset as before: V_b alone)
    old = force_variance(wy, replace(model, drift_frac=None, n_after=None, walk_var=None))
    assert _coverage(f_err[:, middle], np.sqrt(old.offset[middle])) < 0.8


def test_bridge_terms_hold_its_variance_and_its_mean() -> None:
    """The Karhunen-Loeve terms of U8: with the remainder, the per-sample variance
    lambda (1 - lambda); a trial mean of the bridge has variance 1/12 (the double integral
    of min(s, u) - s u), which the kept terms give within 0.05 % (and this grid's mean within
    0.2 %)."""
    lam = np.linspace(0.0, 1.0, 2001)
    kept = np.sum(bridge_terms(lam) ** 2, axis=1)
    full = lam * (1 - lam)
    np.testing.assert_allclose(kept + bridge_remainder(lam) * full, full, atol=1e-12)
    mean_var = float(np.sum(bridge_terms(lam).mean(axis=0) ** 2))
    assert abs(mean_var * 12 - 1) < 2e-3
    rng = np.random.default_rng(2)
    steps = rng.normal(0, np.sqrt(1 / 2000), (4000, 2000))
    walk = np.concatenate([np.zeros((4000, 1)), np.cumsum(steps, axis=1)], axis=1)
    bridge = walk - lam[None, :] * walk[:, -1:]
    assert abs(bridge.mean(axis=1).var() * 12 - 1) < 0.07


def test_trial_mean_keeps_the_walk_coherent() -> None:
    """A trial mean of a force whose modules' zeros wander: the signed KL terms give the
    Monte Carlo's spread of the mean; treated as independent between 2 s blocks (slow) the
    SE would be several times too small."""
    rng = np.random.default_rng(8)
    t = np.arange(0.0, 60.0, 1.0 / FS)
    before, after = (0.0, 3.0), (57.0, 60.0)
    valid = np.ones((t.size, 6), bool)
    wy, _ = force_weights(valid, GAMMA, ALPHA, 3, 3, "observable", 0.1, 0.56)
    diffusion = 0.5
    zero = _zero_walks(rng, 1500, t, 6, diffusion)
    err, _, lam = _line_offsets(zero, np.zeros_like(zero), t, before, after)
    sel = (t > before[1]) & (t < after[0])
    f_err = np.einsum("tk,ntk->nt", wy, err)[:, sel]
    span = np.mean(after) - np.mean(before)
    model = _model(
        t,
        lam,
        sigma_q=1e-12 * np.eye(6),
        n_quiet=np.full(6, 150.0),
        drift_frac=lam,
        n_after=np.full(6, 150.0),
        walk_var=np.full(6, diffusion * span),
        drift_shape=drift_shape(lam, (3.0 / span, 3.0 / span)),
    )
    var = force_variance(wy, model)
    assert var.drift is not None
    rows = np.flatnonzero(sel)
    sens = constant_sensitivities(wy, model, rows)
    slow = var.drift[sel] * bridge_remainder(lam[sel])
    out = summary_se(np.ones(rows.size), np.zeros(rows.size), sens, slow, sel.sum() / FS / 2.0)
    actual = float(f_err.mean(axis=1).std())
    assert abs(out["mean_se_n"] / actual - 1) < 0.08
    as_slow = np.sqrt(np.mean(var.drift[sel]) / (sel.sum() / FS / 2.0))
    assert as_slow < 0.5 * actual


def test_stamp_jitter_from_the_spacings() -> None:
    """sigma_j from the stamps' spacing histogram, with dropouts, within 4 %."""
    rng = np.random.default_rng(3)
    for sj in (2e-4, 1e-3, 2e-3):
        grid = np.arange(0, 60.0, 1 / 200.0)
        keep = rng.random(grid.size) > 0.02  # dropouts: spacings of two periods and more
        stamps = np.round((grid + rng.normal(0, sj, grid.size))[keep] * 1e9).astype(np.int64)
        est = stamp_jitter_s(spacing_histogram(np.sort(stamps)))
        assert abs(est / sj - 1) < 0.04, (sj, est)
    assert stamp_jitter_s(spacing_histogram(np.arange(0, 10**9, 5 * 10**6))) < 1e-6


def test_jitter_term_matches_the_static_part_at_jittered_stamps_and_matters() -> None:
    """Readings stamped with jitter: the static part taken at the stamp instead of the
    sampling instant errs by rate x jitter, shared by the ring's modules (U9); two rings on
    their own stamps add independently. The stated jitter variance is the Monte Carlo's, and
    without it the band of a trial whose attitude swings fast misses."""
    rng = np.random.default_rng(4)
    t = np.arange(0.0, 20.0, 1 / 200.0)
    sj = 2e-3
    valid = np.ones((t.size, 6), bool)
    wy, _ = force_weights(valid, GAMMA, ALPHA, 3, 3, "observable", 0.1, 0.56)
    amp = 800.0 * np.cos(GAMMA)  # static dP of differential modules, roll at 0.6 Hz [Pa]
    om = 2 * np.pi * 0.6

    def static(tt: np.ndarray) -> np.ndarray:
        return amp[None, :] * np.sin(om * tt)[..., None]

    rate = amp[None, :] * om * np.cos(om * t)[:, None]
    n = 2000
    two = np.zeros((t.size, 12))
    two[:, :6], two[:, 6:] = wy, wy  # a vehicle of two such rings
    f_err = np.zeros((n, t.size))
    for _ring in range(2):
        j = rng.normal(0, sj, (n, t.size))
        e = static(t[None, :] + j) - static(t)[None]  # the static part at the stamp
        f_err += np.einsum("tk,ntk->nt", wy, e)
    noise_var = 1.0  # Pa^2 of own noise per module
    f_err += np.einsum("tk,ntk->nt", two, rng.normal(0, 1, (n, t.size, 12)))
    model = _model(
        t,
        t,
        12,
        sigma_q=noise_var * np.eye(12),
        n_quiet=np.full(12, np.inf),
        static_rate=np.hstack([rate, rate]),
        jitter_s=np.full(12, sj),
        jitter_group=np.repeat([0, 1], 6),
    )
    var = force_variance(two, model)
    assert var.jitter is not None
    busy = np.abs(np.cos(om * t)) > 0.3
    got = f_err.var(axis=0)
    np.testing.assert_allclose(got[busy], var.total[busy], rtol=0.15)
    assert abs(np.mean(got[busy] / var.total[busy]) - 1) < 0.03
    assert 0.93 <= _coverage(f_err, np.sqrt(var.total)) <= 0.97
    shared = force_variance(two, replace(model, jitter_group=np.zeros(12, np.int64)))
    assert shared.jitter is not None and np.mean(shared.jitter) > 1.8 * np.mean(var.jitter)
    assert _coverage(f_err, np.sqrt(var.noise)) < 0.8


def test_constant_sensitivities_of_no_sample_keep_their_columns() -> None:
    """A chunk of a long trial may hold no finite sample: its sensitivities are (0, P) with
    the P of any other chunk (the trial summary's sums need the same P), not a reshape
    error (a 1-hour trial's forces failed so)."""
    t = np.arange(0.0, 10.0, 1.0 / FS)
    lam = np.clip((t - 1.0) / 8.0, 0.0, 1.0)
    valid = np.ones((t.size, 6), bool)
    wy, _ = force_weights(valid, GAMMA, ALPHA, 3, 3, "observable", 0.1, 0.56)
    model = _model(
        t,
        lam,
        sigma_q=np.eye(6),
        n_quiet=np.full(6, 200.0),
        drift_frac=lam,
        n_after=np.full(6, 200.0),
        walk_var=np.full(6, 0.5),
    )
    some = constant_sensitivities(wy, model, np.arange(5))
    none = constant_sensitivities(wy, model, np.arange(0))
    assert none.shape == (0, some.shape[1]) and some.shape[1] > 6 * BRIDGE_TERMS
