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
