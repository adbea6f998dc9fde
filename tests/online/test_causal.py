"""The online estimator's causal steps against independent constructions (issue 26):
the trailing mean against a window recomputed each sample, the play step against the offline
compensation (pipeline.physics.hysteresis.compensate), the low-pass against scipy's
``sosfilt``, the stuck tracker against the offline stuck mask, the attitude look-back against
``np.interp``."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal

from pipeline.online.causal import (
    CausalLowpass,
    History,
    PlayInverse,
    QuietSums,
    StuckTracker,
    TrailingMean,
)
from pipeline.physics import hysteresis as hy
from pipeline.physics.failures import GAP_PERIODS, stuck_mask
from pipeline.physics.lowpass import sos
from pipeline.physics.uncertainty import quiet_covariance


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 9))
def test_trailing_mean_is_the_mean_of_the_last_n_readings(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(60, 3))
    ok = rng.random((60, 3)) > 0.2
    tm = TrailingMean(3, n)
    for i in range(60):
        got = tm.push(x[i], ok[i]).copy()
        for k in range(3):
            seen = x[: i + 1, k][ok[: i + 1, k]]
            want = seen[-n:].mean() if seen.size else np.nan
            np.testing.assert_allclose(got[k], want, rtol=1e-12, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.1, 0.9))
def test_play_step_is_the_offline_compensation(seed: int, weight: float) -> None:
    rng = np.random.default_rng(seed)
    m = np.cumsum(rng.normal(scale=3.0, size=(300, 4)), axis=0)
    m[rng.random((300, 4)) < 0.05] = np.nan  # no reading: the state holds
    widths = np.array([0.0, 2.0, 7.5, 20.0])
    play = PlayInverse(widths, weight)
    got = np.zeros_like(m)
    for i in range(m.shape[0]):
        ok = np.isfinite(m[i])
        got[i] = play.step(m[i], ok)
    comp = hy.compensate(m, widths, weight)  # x = m - h (H4), smooth = 1
    want = np.where(np.isfinite(comp), m - comp, 0.0)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_causal_lowpass_is_sosfilt_started_at_rest() -> None:
    rng = np.random.default_rng(3)
    fs = 200.0
    sections = sos(5.0, fs)
    x = 40.0 + np.cumsum(rng.normal(size=(400, 2)), axis=0)
    lp = CausalLowpass(sections, 2)
    got = np.array([lp.step(x[i], np.ones(2, bool)).copy() for i in range(400)])
    for k in range(2):
        zi = signal.sosfilt_zi(sections) * x[0, k]
        want, _ = signal.sosfilt(sections, x[:, k], zi=zi)
        np.testing.assert_allclose(got[:, k], want, rtol=1e-10, atol=1e-9)


def test_stuck_flags_are_the_offline_ones_once_the_run_is_long_enough() -> None:
    rng = np.random.default_rng(5)
    n, k = 2000, 4
    t = (np.arange(n) * 5_000_000).astype(np.int64)  # 200 Hz
    t[1200:] += 400_000_000  # a gap: runs restart
    c = np.round(rng.normal(2000, 1.5, size=(n, k)))
    c[300:900, 1] = 2001.0  # 3 s frozen
    c[1100:1500, 2] = 1999.0  # frozen across the gap
    c[500:1000, :] = 2003.0  # every module constant: nobody changed, not stuck
    window = 1.0
    offline = stuck_mask(c, t, window)
    tr = StuckTracker(k, window, GAP_PERIODS)
    online = np.array([tr.step(int(t[i]), c[i]).copy() for i in range(n)])
    assert online.any()
    # online never flags what offline does not, and flags every offline sample that lies at
    # least one window into its run
    assert not (online & ~offline).any()
    run_start = np.zeros((n, k), dtype=np.int64)
    for j in range(k):
        for i in range(1, n):
            same = c[i, j] == c[i - 1, j] and t[i] - t[i - 1] <= GAP_PERIODS * 5_000_000
            run_start[i, j] = run_start[i - 1, j] if same else t[i]
        run_start[0, j] = t[0]
    late = offline & (t[:, None] - run_start >= int(window * 1e9))
    assert (online[late]).all()


def test_history_interpolates_like_np_interp_and_holds_the_newest() -> None:
    h = History(32)
    t = np.arange(20, dtype=np.int64) * 10_000_000
    g = np.column_stack(
        [np.zeros(20), np.sin(np.linspace(0, 1, 20)), np.cos(np.linspace(0, 1, 20))]
    )
    for i in range(20):
        h.push(int(t[i]), g[i], float(i))
    q = float(t[-1] - 37_000_000)
    got = h.at(q, 1e9).copy()
    want = np.array([np.interp(q, t, g[:, j]) for j in range(3)])
    np.testing.assert_allclose(got[:3], want / np.linalg.norm(want), rtol=1e-12)
    np.testing.assert_allclose(got[3], np.interp(q, t, np.arange(20.0)), rtol=1e-12)
    np.testing.assert_array_equal(h.at(float(t[-1] + 5), 1e9), [*g[-1], 19.0])
    assert np.isnan(h.at(float(t[0] - 1), 1e9)).all()  # older than the history holds
    assert np.isnan(h.at(q, 5e6)).all()  # across a gap wider than allowed


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_quiet_sums_give_the_offline_quiet_covariance(seed: int) -> None:
    """Sample by sample, the covariance and means the forces stage computes over the window."""
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(3, 80)), 5
    mix = rng.normal(size=(m, m))
    x = rng.normal(size=(n, m)) @ mix + rng.normal(0, 50, m)
    ok = rng.random((n, m)) > 0.2
    ok[:, 4] = False  # a module without a valid sample
    q = QuietSums(m)
    q.add(np.full(m, 7.0), np.ones(m))
    q.reset()  # a window restarted: the sample before is forgotten
    for i in range(n):
        q.add(np.where(ok[i], x[i], 0.0), ok[i].astype(np.float64))
    want = quiet_covariance(np.where(ok, x, np.nan), ok, np.ones(n, dtype=bool))
    np.testing.assert_allclose(q.covariance(), want, rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(q.count(), ok.sum(axis=0))
    mean = np.where(ok, x, 0.0).sum(axis=0)[:4] / ok.sum(axis=0)[:4]
    np.testing.assert_allclose(q.mean()[:4], mean, rtol=1e-12)
    assert np.isnan(q.mean()[4])
