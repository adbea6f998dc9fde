"""The hull's velocity and acceleration from noisy mocap positions."""

from __future__ import annotations

import math

import numpy as np

from pipeline.physics.body_kinematics import body_kinematics


def _track(rng: np.random.Generator, fast: float = 0.0, noise: float = 1e-4):  # type: ignore[no-untyped-def]
    t = np.cumsum(rng.uniform(0.9, 1.1, 7200) / 120.0)
    w, wf = 2 * math.pi * 0.6, 2 * math.pi * 7.0
    y = 0.02 * np.sin(w * t) + fast * np.sin(wf * t)
    acc = -0.02 * w * w * np.sin(w * t) - fast * wf * wf * np.sin(wf * t)
    vel = 0.02 * w * np.cos(w * t) + fast * wf * np.cos(wf * t)
    pos = np.stack([0 * t, y, 0 * t], 1) + rng.normal(0.0, noise, (t.size, 3))
    return t, pos, vel, acc


def test_acceleration_and_its_standard_error() -> None:
    rng = np.random.default_rng(2)
    t, pos, vel, acc = _track(rng)
    q = np.arange(2.0, t[-1] - 2.0, 1 / 200.0)
    k = body_kinematics(t, pos, q)
    a_true = np.interp(q, t, acc)
    err = k.acceleration[:, 1] - a_true
    assert abs(k.position_noise[1] - 1e-4) < 1e-5
    # the stated standard error is the error's RMS (noise only here), within 15 %
    assert abs(np.sqrt(np.mean(err**2)) / k.acceleration_se[1] - 1.0) < 0.15
    assert np.sqrt(np.mean((k.velocity[:, 1] - np.interp(q, t, vel)) ** 2)) < 2e-3


def test_motion_faster_than_the_window_enters_the_standard_error() -> None:
    rng = np.random.default_rng(3)
    t, pos, _, acc = _track(rng, fast=2e-4)  # 7 Hz, 0.39 m/s^2: the window smooths it away
    q = np.arange(2.0, t[-1] - 2.0, 1 / 200.0)
    k = body_kinematics(t, pos, q)
    rms = np.sqrt(np.mean((k.acceleration[:, 1] - np.interp(q, t, acc)) ** 2))
    assert rms > 0.1  # the bias is real ...
    assert k.acceleration_se[1] > 0.5 * rms  # ... and stated
    _, pos0, _, _ = _track(np.random.default_rng(3))
    assert body_kinematics(t, pos0, q).acceleration_se[1] < 0.2 * k.acceleration_se[1]


def test_gaps_and_outside_are_nan() -> None:
    rng = np.random.default_rng(5)
    t, pos, _, _ = _track(rng)
    keep = (t < 20.0) | (t > 21.0)
    q = np.array([-1.0, 10.0, 20.5, t[-1] + 1.0])
    k = body_kinematics(t[keep], pos[keep], q)
    assert np.isnan(k.acceleration[[0, 2, 3], 1]).all()
    assert np.isfinite(k.acceleration[1]).all()


def test_velocity_standard_error() -> None:
    """The velocity's stated SE is its error's RMS (noise only) within 15 %."""
    rng = np.random.default_rng(4)
    t, pos, vel, _ = _track(rng, noise=1e-3)
    q = np.arange(2.0, t[-1] - 2.0, 1 / 200.0)
    k = body_kinematics(t, pos, q)
    err = k.velocity[:, 1] - np.interp(q, t, vel)
    assert abs(np.sqrt(np.mean(err**2)) / k.velocity_se[1] - 1.0) < 0.15


def test_no_bias_stated_on_pure_noise_of_a_short_log() -> None:
    """On 30 s of a slow motion plus white noise the window-minus-half-window excess is
    sampling error only: no seed of ten states a bias (before the significance test, the
    clean campaign's 30 s logs stated up to 0.011 m/s^2 of it in an axis without motion)."""
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        t, pos, _, _ = _track(rng)
        keep = t < 30.0
        k = body_kinematics(t[keep], pos[keep], np.arange(2.0, 28.0, 1 / 200.0))
        np.testing.assert_allclose(k.acceleration_se, k.acceleration_noise_se, rtol=1e-12)


def test_lowpassed_noise_share_against_brute_force() -> None:
    """The share of the Savitzky-Golay acceleration noise that the flow stage's zero-phase
    low-pass keeps, against white noise put through both filters."""
    from scipy import signal

    from pipeline.physics.body_kinematics import lowpassed_noise_share
    from pipeline.physics.lowpass import lowpass

    dt, n = 1 / 120.0, 49
    w = signal.savgol_coeffs(n, 4, deriv=2, delta=dt)
    x = np.random.default_rng(7).normal(size=200_000)
    a = np.convolve(x, w, mode="same")
    t_ns = np.round(np.arange(a.size) * dt * 1e9).astype(np.int64)
    for cutoff in (4.0, 8.0, 20.0):
        lp = lowpass(a[:, None], np.ones((a.size, 1), bool), t_ns, cutoff)[:, 0]
        inner = slice(5000, -5000)
        ratio = np.var(lp[inner]) / np.var(a[inner])
        assert abs(lowpassed_noise_share(w, dt, cutoff) / ratio - 1.0) < 0.03, cutoff


def test_lowpassed_standard_error_is_the_filtered_error() -> None:
    """The stated SE of the low-passed acceleration is the RMS error of the low-passed
    acceleration (noise only), within 15 %, and below the unfiltered one."""
    from pipeline.physics.lowpass import lowpass

    rng = np.random.default_rng(8)
    t, pos, _, acc = _track(rng)
    q = np.arange(2.0, t[-1] - 2.0, 1 / 200.0)
    k = body_kinematics(t, pos, q)
    q_ns = np.round(q * 1e9).astype(np.int64)
    err = k.acceleration[:, 1] - np.interp(q, t, acc)
    lp = lowpass(err[:, None], np.ones((q.size, 1), bool), q_ns, 8.0)[:, 0]
    se = k.acceleration_se_lowpassed(8.0)[1]
    assert se < k.acceleration_se[1]
    assert abs(np.sqrt(np.mean(lp[400:-400] ** 2)) / se - 1.0) < 0.15
    assert np.array_equal(k.acceleration_se_lowpassed(None), k.acceleration_se)
