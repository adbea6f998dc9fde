"""The width error's term through the play's state (U5'', pipeline/physics/uncertainty.py).

The error is built the way it arises, not from the stated form: a play-hysteretic reading
(H1) of a random oscillating pressure, with a random state in the quiet windows (a random
motion before the first, the disturbance's last reversal before the one after), compensated
(H4) with a width drawn around the true one; the error is the compensated reading at that
width minus the one at the true width, after the offset line through the two windows'
means (U2''), pushed through random force weights, and a trial's mean of it is compared with
the stated SE of :func:`pipeline.physics.trial_summary.summary_se` fed
:func:`pipeline.physics.uncertainty.constant_sensitivities`.
"""

from __future__ import annotations

import numpy as np

from pipeline.physics import hysteresis as hy
from pipeline.physics.trial_summary import summary_se
from pipeline.physics.uncertainty import ErrorModel, constant_sensitivities, force_variance

K = 6  # modules
DT = 0.02  # [s]
B = hy.PLAY_WEIGHT


def _trial(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """One trial's pressures: a random pre-motion that leaves each module's play in a
    random state for the quiet window (relaxed, or engaged up or down), a quiet window, an
    oscillating disturbance of random modes and phases, a quiet window after."""
    t = np.arange(0.0, 40.0, DT)
    x = np.zeros((t.size, K))
    width = rng.uniform(10.0, 60.0, K)
    se = rng.uniform(0.5, 4.0, K)
    pre = t < 2.0
    s0 = rng.integers(-1, 2, K)  # the quiet state: -1, 0 or +1
    up = np.clip(t[pre, None] / 1.0, 0, 1) * (width + 30.0)
    back = np.clip(t[pre, None] - 1.0, 0, 1) * 0.3 * width  # back into the dead band
    x[pre] = s0 * (up - back)
    x[t >= 2.0] = x[pre][-1]
    dist = (t >= 10.0) & (t < 32.0)
    td = t[dist, None] - 10.0
    f1, f2 = rng.uniform(0.3, 0.8, 2)
    # amplitudes well beyond the play (where a swing barely engages it, whether the state
    # turns depends on the width itself: the first order does not hold there)
    a1 = width * rng.uniform(1.5, 4.0, K)
    a2 = a1 * rng.uniform(0.0, 0.3, K)
    p1, p2 = rng.uniform(0, 2 * np.pi, K), rng.uniform(0, 2 * np.pi, K)
    ramp = np.clip(td / 2.0, 0, 1) * np.clip((22.0 - td) / 2.0, 0, 1)
    x[dist] += ramp * (
        a1 * np.sin(2 * np.pi * f1 * td + p1) + a2 * np.sin(2 * np.pi * f2 * td + p2)
    )
    m = hy.reading(x, width, B)
    quiet = (t >= 4.0) & (t < 9.0)
    after = (t >= 34.0) & (t < 39.0)
    return {"t": t, "x": x, "m": m, "width": width, "se": se, "quiet": quiet, "after": after}


def _offset_line(
    e: np.ndarray, lam: np.ndarray, quiet: np.ndarray, after: np.ndarray
) -> np.ndarray:
    return e - (1 - lam)[:, None] * e[quiet].mean(axis=0) - lam[:, None] * e[after].mean(axis=0)


def _model(tr: dict[str, np.ndarray], w_est: np.ndarray, lam: np.ndarray, new: bool) -> ErrorModel:
    n_t = tr["t"].size
    zero = np.zeros((n_t, K))
    kw: dict[str, np.ndarray] = {}
    if new:
        s = hy.play_state(tr["m"], w_est, B)
        kw = {
            "hysteresis_state": s,
            "hysteresis_amp": tr["se"] / 2.0,
            "hysteresis_state_quiet": s[tr["quiet"]].mean(axis=0),
            "hysteresis_state_after": s[tr["after"]].mean(axis=0),
        }
    else:  # the form before (U5): engaged h scaled, plus a dead-band term of fixed sign
        h = tr["m"] - hy.compensate(tr["m"], w_est, B)
        kw = {
            "hysteresis_rel_se": tr["se"] / w_est,
            "hysteresis_from_quiet": h - h[tr["quiet"]].mean(axis=0),
            "hysteresis_floor_var": (tr["se"] / 2.0) ** 2,
        }
    return ErrorModel(
        sigma_q=np.zeros((K, K)),
        n_quiet=np.ones(K),
        slope_rel_se=np.zeros(K),
        dp_from_quiet=zero,
        static_rate=zero,
        latency_se_s=0.0,
        drift_frac=lam,
        n_after=np.full(K, 1e12),  # (sigma_q = 0: no offset noise; the line through both)
        **kw,
    )


def _z(n_trials: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """z of the trial mean under the new (U5'') and the old (U5) forms."""
    rng = np.random.default_rng(seed)
    z_new, z_old = [], []
    for _ in range(n_trials):
        tr = _trial(rng)
        t = tr["t"]
        w_est = np.clip(tr["width"] + tr["se"] * rng.normal(size=K), 1.0, None)
        t_b, t_a = t[tr["quiet"]].mean(), t[tr["after"]].mean()
        lam = (t - t_b) / (t_a - t_b)
        err = hy.compensate(tr["m"], w_est, B) - hy.compensate(tr["m"], tr["width"], B)
        err = _offset_line(err, lam, tr["quiet"], tr["after"])
        w = rng.normal(0.0, 0.01, K)[None, :] * np.ones((t.size, 1))  # force weights [N/Pa]
        rows = np.flatnonzero((t >= 9.0) & (t < 34.0))
        mean_err = float(np.mean(err[rows] @ w[0]))
        for new, out in ((True, z_new), (False, z_old)):
            model = _model(tr, w_est, lam, new)
            sens = constant_sensitivities(w, model, rows)
            se = summary_se(np.zeros(rows.size), np.zeros(rows.size), sens, np.zeros(rows.size), 1)
            out.append(mean_err / se["mean_se_n"])
    return np.array(z_new), np.array(z_old)


def test_play_state_is_the_compensations_width_sensitivity() -> None:
    """d(compensated)/dw = s / 2 (U5''), by a finite difference of the compensation."""
    rng = np.random.default_rng(4)
    tr = _trial(rng)
    w, d = tr["width"], 1e-4
    fd = (hy.compensate(tr["m"], w + d, B) - hy.compensate(tr["m"], w - d, B)) / (2 * d)
    s = hy.play_state(tr["m"], w, B)
    assert set(np.unique(s)) <= {-1.0, 0.0, 1.0}
    np.testing.assert_allclose(fd, s / 2.0, atol=1e-6)
    # the same whatever the play weight (the weight changes r, not dx/dw)
    b2 = 0.3
    fd2 = (hy.compensate(tr["m"], w + d, b2) - hy.compensate(tr["m"], w - d, b2)) / (2 * d)
    np.testing.assert_allclose(fd2, hy.play_state(tr["m"], w, b2) / 2.0, atol=1e-6)


def test_trial_mean_covers_with_the_state_form_and_over_covers_with_the_old() -> None:
    z_new, z_old = _z(300, seed=11)
    cover2, cover1 = np.mean(np.abs(z_new) <= 2), np.mean(np.abs(z_new) <= 1)
    assert 0.91 <= cover2 <= 0.985, cover2
    assert 0.58 <= cover1 <= 0.78, cover1
    # the old form (engaged term plus a fixed-sign dead-band term, counting one width error
    # twice): the band far too wide, the direction the ensemble shows (sd of z 0.31)
    assert np.std(z_old) < 0.6, np.std(z_old)
    assert np.mean(np.abs(z_old) <= 1) > 0.9


def test_per_sample_variance_is_the_squared_state_term() -> None:
    """The per-sample hysteresis variance is sum_k w_k^2 (se_k / 2)^2 (s - sbar)^2, the sum of
    the columns' squares, and the same error's per-sample spread by Monte Carlo."""
    rng = np.random.default_rng(5)
    tr = _trial(rng)
    t = tr["t"]
    t_b, t_a = t[tr["quiet"]].mean(), t[tr["after"]].mean()
    lam = (t - t_b) / (t_a - t_b)
    model = _model(tr, tr["width"], lam, True)
    w = rng.normal(0.0, 0.01, (t.size, K))
    var = force_variance(w, model)
    sens = constant_sensitivities(w, model, np.arange(t.size))
    np.testing.assert_allclose(var.hysteresis, np.sum(sens * sens, axis=1), rtol=1e-9, atol=1e-15)
    assert not np.any(var.hysteresis_floor), "no part of the width's error is constant in time"
    draws = []
    for _ in range(300):
        w_est = tr["width"] + tr["se"] * rng.normal(size=K)
        e = hy.compensate(tr["m"], w_est, B) - hy.compensate(tr["m"], tr["width"], B)
        draws.append(np.sum(w * _offset_line(e, lam, tr["quiet"], tr["after"]), axis=1))
    got = np.var(np.array(draws), axis=0)
    sel = var.hysteresis > 1e-3 * var.hysteresis.max()
    ratio = np.median(got[sel] / var.hysteresis[sel])
    assert abs(ratio - 1) < 0.15, ratio


def test_a_width_not_identified_covers_through_the_state_of_a_play_of_half_the_bound() -> None:
    """U5' with the state: a play of width w ~ U[0, B] left uncompensated, its error m - x
    after the offset line; stated a_k = B / sqrt 12 times the state of a play of width B / 2
    on the reading. The old form (a fixed-sign B^2 / 12 per module) over-covers the mean."""
    rng = np.random.default_rng(21)
    z_new, z_old = [], []
    for _ in range(200):
        tr = _trial(rng)
        t = tr["t"]
        bound = rng.uniform(4.0, 12.0, K)
        x = tr["x"]  # swings of 15-240 Pa, well beyond the plays (a dead band of 2 w <= 24 Pa)
        m = hy.reading(x, rng.uniform(0.0, 1.0, K) * bound, B)
        t_b, t_a = t[tr["quiet"]].mean(), t[tr["after"]].mean()
        lam = (t - t_b) / (t_a - t_b)
        err = _offset_line(m - x, lam, tr["quiet"], tr["after"])
        w = rng.normal(0.0, 0.01, K)[None, :] * np.ones((t.size, 1))
        rows = np.flatnonzero((t >= 9.0) & (t < 34.0))
        mean_err = float(np.mean(err[rows] @ w[0]))
        s = hy.play_state(m, bound / 2.0, B)
        common = {
            "sigma_q": np.zeros((K, K)),
            "n_quiet": np.ones(K),
            "slope_rel_se": np.zeros(K),
            "dp_from_quiet": np.zeros((t.size, K)),
            "static_rate": np.zeros((t.size, K)),
            "latency_se_s": 0.0,
            "drift_frac": lam,
            "n_after": np.full(K, 1e12),
        }
        new = ErrorModel(
            **common,
            hysteresis_state=s,
            hysteresis_amp=bound / np.sqrt(12.0),
            hysteresis_state_quiet=s[tr["quiet"]].mean(axis=0),
            hysteresis_state_after=s[tr["after"]].mean(axis=0),
        )
        old = ErrorModel(**common, hysteresis_floor_var=bound**2 / 12.0)
        for model, out in ((new, z_new), (old, z_old)):
            sens = constant_sensitivities(w, model, rows)
            zero = np.zeros(rows.size)
            out.append(mean_err / summary_se(zero, zero, sens, zero, 1)["mean_se_n"])
    zn, zo = np.array(z_new), np.array(z_old)
    assert 0.9 <= np.mean(np.abs(zn) <= 2) <= 0.99, np.mean(np.abs(zn) <= 2)
    assert 0.55 <= np.mean(np.abs(zn) <= 1) <= 0.8, np.mean(np.abs(zn) <= 1)
    assert np.std(zo) < 0.6 * np.std(zn), (np.std(zo), np.std(zn))
