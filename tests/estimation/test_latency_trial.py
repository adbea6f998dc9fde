"""A trial's clock check (pipeline.estimation.latency, "A trial's check"): an absolute ring's
ring mean out of the search (L4), the attitude rate that gates it, and the unequal margins of a
disagreement (L5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_latency import _ring, _rotating_log, _vehicle

from pipeline.estimation import latency
from pipeline.physics import attitude

LAGS = np.arange(-0.04, 0.12 + 1e-9, 0.004)


def _with_common_pressure(tau_s: float, seed: int, gain_pa_s: float):  # type: ignore[no-untyped-def]
    """An absolute ring's log (tests/estimation/test_latency.py) whose modules all read one
    more pressure, ``gain_pa_s`` times the rate of the ring's own mean static reading: what a
    wave driving the pitch and heave adds to every module alike, and exactly what a lag of
    -``gain_pa_s`` / slope would add to the ring mean, so a search on the raw counts is pulled
    away from ``tau_s``."""
    ring, v, t_p, g_pose, h_pose, rc = _rotating_log(tau_s, 1, seed)
    counts = np.nan_to_num(rc.counts, nan=30000.0)  # no gaps here: the ring mean sees them all
    t_true = rc.t_ns.astype(np.float64) - tau_s * 1e9
    g, _ = latency.gravity_at(t_p, g_pose, t_true, 1e9)
    h = np.interp(t_true, t_p, h_pose)
    mean_static = (latency.static_weights(ring, v) @ np.c_[g, h].T).mean(axis=0)
    common = gain_pa_s * np.gradient(mean_static, rc.t_ns * 1e-9)
    counts = counts + 4.0 * common[:, None]  # slope 4 counts/Pa, as the log's
    return ring, v, t_p, g_pose, h_pose, latency.RingCounts(ring, rc.t_ns, counts)


def test_an_absolute_rings_common_pressure_is_taken_out_of_the_trial_search() -> None:
    ring, v, t_p, g_pose, h_pose, rc = _with_common_pressure(0.03, seed=1, gain_pa_s=0.05)
    t_d, c_d = latency.decimate(rc.t_ns, rc.counts, latency.TRIAL_DECIMATE)
    raw = latency.estimate_offset(
        [latency.RingCounts(ring, t_d.astype(np.int64), c_d)],
        t_p,
        g_pose,
        v,
        1.0,
        LAGS,
        h_pose=h_pose,
    )
    # the common pressure reads as a lag on the raw counts ...
    assert abs(raw.offset_s - 0.03) > 0.01, raw.offset_s
    trial = latency.trial_ring_counts(ring, rc.t_ns, rc.counts, np.full(6, 4.0))
    assert trial is not None and trial.mean_free is not None and trial.mean_free.all()
    # ... and not once the ring mean is out (L4): no height needed either
    est = latency.estimate_offset([trial], t_p, g_pose, v, 1.0, LAGS, h_pose=h_pose)
    assert abs(est.offset_s - 0.03) < 2 * est.se_s, est
    assert abs(raw.offset_s - 0.03) > 0.02 > 2 * raw.se_s
    # the same estimate as on the log without the common pressure
    _, _, _, _, _, clean = _with_common_pressure(0.03, seed=1, gain_pa_s=0.0)
    alone = latency.trial_ring_counts(ring, clean.t_ns, clean.counts, np.full(6, 4.0))
    assert alone is not None
    again = latency.estimate_offset([alone], t_p, g_pose, v, 1.0, LAGS, h_pose=h_pose)
    assert abs(again.offset_s - est.offset_s) < 1e-6
    no_heights = latency.estimate_offset([trial], t_p, g_pose, v, 1.0, LAGS)
    assert abs(no_heights.offset_s - est.offset_s) < 1e-9


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31), shift=st.floats(-5000.0, 1000.0))
def test_the_trial_counts_of_an_absolute_ring_ignore_any_common_pressure(
    seed: int, shift: float
) -> None:
    """(L4): adding one pressure series to every module changes nothing (to rounding; the
    counts stay off the 16-bit rails)."""
    ring, _v, _t_p, _g, _h, rc = _rotating_log(0.0, 1, seed)
    counts = np.nan_to_num(rc.counts, nan=30000.0)
    rng = np.random.default_rng(seed)
    common = shift + 100.0 * np.clip(rng.normal(size=counts.shape[0]), -4, 4)
    slope = 4.0 * (1 + 0.01 * rng.normal(size=6))
    a = latency.trial_ring_counts(ring, rc.t_ns, counts, slope)
    b = latency.trial_ring_counts(ring, rc.t_ns, counts + slope * common[:, None], slope)
    assert a is not None and b is not None
    np.testing.assert_allclose(a.counts, b.counts, atol=1e-6 * (1 + abs(shift)))
    np.testing.assert_allclose(a.counts.sum(axis=1), 0.0, atol=1e-6)


def test_a_module_gone_for_part_of_the_trial_is_left_out_of_the_ring_mean() -> None:
    ring, v, t_p, g_pose, h_pose, rc = _with_common_pressure(0.03, seed=2, gain_pa_s=0.05)
    counts = rc.counts.copy()
    counts[counts.shape[0] // 2 :, 3] = np.nan  # module 4 fails half way
    trial = latency.trial_ring_counts(ring, rc.t_ns, counts, np.full(6, 4.0))
    assert trial is not None and trial.mean_free is not None
    assert trial.mean_free.tolist() == [True, True, True, False, True, True]
    assert np.isnan(trial.counts[:, 3]).all()
    assert np.isfinite(trial.counts[:, [0, 1, 2, 4, 5]]).mean() > 0.99
    est = latency.estimate_offset([trial], t_p, g_pose, v, 1.0, LAGS, h_pose=h_pose)
    assert abs(est.offset_s - 0.03) < 2 * est.se_s, est
    # fewer than three modules: the ring is not searched
    counts[:, 2:] = np.nan
    assert latency.trial_ring_counts(ring, rc.t_ns, counts, np.full(6, 4.0)) is None


def test_a_differential_ring_is_searched_on_its_counts() -> None:
    ring, _v, _t_p, _g, _h, rc = _rotating_log(0.0, 2, 3)
    trial = latency.trial_ring_counts(ring, rc.t_ns, rc.counts, np.full(6, 4.0))
    assert trial is not None and trial.mean_free is None
    t_d, c_d = latency.decimate(rc.t_ns, rc.counts, latency.TRIAL_DECIMATE)
    np.testing.assert_array_equal(trial.counts, c_d)


def test_the_mean_free_weights_drop_what_every_module_reads_alike() -> None:
    ring = _ring(6, 0.5, 0.1, 1, -0.3, 0.2)
    v = _vehicle(ring)
    full, cols = latency._weights(ring, v, True)
    assert cols.tolist() == [0, 1, 2, 3]
    keep = np.array([True, True, False, True, True, True])
    a, cols = latency._weights(ring, v, True, keep)
    assert cols.tolist() == [1, 2]  # g_x (x_r) and the height are the ring mean's
    np.testing.assert_allclose(a[keep].sum(axis=0), 0.0, atol=1e-9)
    assert (a[~keep] == 0).all()
    want = full[keep][:, [1, 2]] - full[keep][:, [1, 2]].mean(axis=0)
    np.testing.assert_allclose(a[keep], want, rtol=1e-12)


@pytest.mark.parametrize("rate", [0.1, 0.7, 2.0])
def test_the_attitude_rate_of_a_steady_roll_is_its_angular_rate(rate: float) -> None:
    t = np.arange(0, 20.0, 0.01)
    g = attitude.gravity_from_roll_pitch(rate * t, np.zeros_like(t))
    t_ns = (t * 1e9).astype(np.int64)
    stamps = (np.arange(0.5, 19.5, 0.02) * 1e9).astype(np.int64)
    got = latency.attitude_rate([stamps], t_ns, g, 1.0)
    # the chord of the unit circle between stamps: 2 sin(w dt / 2) / dt
    assert got == pytest.approx(2 * math.sin(rate * 0.01) / 0.02, rel=1e-6)
    assert latency.attitude_rate([stamps], t_ns[:1], g[:1], 1.0) == 0.0


def _estimate(offset_s: float, se_s: float, at_edge: bool = False) -> latency.LatencyEstimate:
    return latency.LatencyEstimate(offset_s, se_s, LAGS, np.zeros(LAGS.size), 0.0, 1, 12, at_edge)


@settings(max_examples=60, deadline=None)
@given(
    cal=st.floats(-0.1, 0.1),
    d=st.floats(-0.2, 0.2),
    se=st.floats(0.0, 0.03),
    cal_se=st.floats(0.0, 0.03),
)
def test_a_disagreement_has_the_flows_late_margin_and_the_smaller_early_one(
    cal: float, d: float, se: float, cal_se: float
) -> None:
    got = latency.disagrees(_estimate(cal + d, se), cal, cal_se)
    sig = latency.DISAGREE_SIGMAS * math.hypot(se, cal_se)
    margin = latency.DISAGREE_MIN_S if d > 0 else latency.DISAGREE_EARLY_S
    limit = max(sig, margin)
    if abs(abs(d) - limit) > 1e-9:  # off the boundary itself (rounding of cal + d)
        assert got == (abs(d) > limit)
    assert not latency.disagrees(_estimate(cal + d, se, at_edge=True), cal, cal_se)


def test_the_flows_late_bias_is_no_alarm_and_a_late_calibration_is() -> None:
    """A trial reading 35 ms late (the flow's bias, (L5)) agrees; a calibration 60 ms late
    (the trial then reads 25 ms early) does not."""
    assert not latency.disagrees(_estimate(0.035, 0.002), 0.0, 0.001)
    assert latency.disagrees(_estimate(0.035, 0.002), 0.06, 0.001)


@pytest.mark.parametrize(
    ("c_sign", "drive"), [(-1.0, 0.6), (-1.0, 0.3), (1.0, 0.6), (-1.0, None), (1.0, None)]
)
def test_a_flow_driven_roll_reads_the_flows_pressure_as_the_lag_of_l5(
    c_sign: float, drive: float | None
) -> None:
    """(L5) against a brute-force search: a roll phi'' + 2 zeta w phi' + w^2 phi = g_r a driven
    by a flow acceleration a, a reading B phi + C a at the true clock (lag 0), and the lag of
    least squares found lag by lag (phi interpolated at t - tau, a free slope and offset per
    lag): a wave of any one frequency reads -2 zeta w C / (g_r s) (s the slope it fits; to
    2 ms), a broadband drive (``None``) the same sign and within 50 % (the first-order
    formula: its phi'' part is no longer one slope's)."""
    from scipy import signal

    rng = np.random.default_rng(7)
    dt, n = 0.005, 40_000
    t = np.arange(n) * dt
    if drive is not None:
        a = 0.2 * np.sin(2 * np.pi * drive * t) * np.clip(t / 20.0, 0, 1)
    else:
        a = signal.lfilter(*signal.butter(2, 2.0, fs=1 / dt), rng.normal(size=n))
    zeta, w, g_r = 0.12, 2 * np.pi * 0.55, 5.858
    bd, ad, _ = signal.cont2discrete(([g_r], [1.0, 2 * zeta * w, w * w]), dt, method="zoh")
    phi = signal.lfilter(np.ravel(bd), ad, a)
    b_pa, c_pa = 981.0, c_sign * 200.0  # rho g R [Pa/rad]; (1 + C_a) rho R [Pa per m/s^2]
    y = b_pa * phi + c_pa * a
    keep = slice(8000, n - 200)
    lags = np.arange(-0.08, 0.08 + 1e-9, 0.001)
    rss, slopes = [], []
    for tau in lags:
        x = np.interp(t[keep] - tau, t, phi)
        s, o = np.polyfit(x, y[keep], 1)
        rss.append(float(np.sum((y[keep] - o - s * x) ** 2)))
        slopes.append(s)
    i = int(np.argmin(rss))
    assert 0 < i < lags.size - 1
    want = -2 * zeta * w * c_pa / (g_r * slopes[i])
    if drive is not None:
        assert lags[i] == pytest.approx(want, abs=0.002), (lags[i], want)
    else:
        assert lags[i] == pytest.approx(want, rel=0.5), (lags[i], want)
    assert np.sign(lags[i]) == -c_sign  # the sign is the vehicle's, -C / g_r
