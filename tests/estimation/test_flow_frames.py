"""The flow inversion's frames and segments (pipeline/estimation/flow.py): the ring plane in
the tank's y-z plane, fit patterns (docs/flow.md "Velocity")."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.estimation.flow import (
    from_body,
    near_change,
    segment_means,
    to_body,
    to_world,
)
from pipeline.physics.attitude import quaternion_from_roll_pitch_yaw, rotation_matrices
from pipeline.physics.flow_inversion import integrate


def _rot(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    q = quaternion_from_roll_pitch_yaw(roll, pitch, yaw, (0.0, 0.0, 1.0))
    return rotation_matrices(q)


@settings(max_examples=40, deadline=None)
@given(
    roll=st.floats(-0.5, 0.5), pitch=st.floats(-0.5, 0.5), yaw=st.floats(-0.9, 0.9),
    wy=st.floats(-1, 1), wz=st.floats(-1, 1),
)  # fmt: skip
def test_from_body_inverts_to_body(
    roll: float, pitch: float, yaw: float, wy: float, wz: float
) -> None:
    r = _rot(np.array([roll]), np.array([pitch]), np.array([yaw]))
    w = np.array([[wy, wz]])
    np.testing.assert_allclose(from_body(r, to_body(r, w)), w, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(
    roll=st.floats(-0.5, 0.5), pitch=st.floats(-0.5, 0.5), yaw=st.floats(-0.9, 0.9),
    wy=st.floats(-1, 1), wz=st.floats(-1, 1), k=st.floats(-1.5, 1.5),
)  # fmt: skip
def test_the_axial_ratio_maps_the_whole_flow(
    roll: float, pitch: float, yaw: float, wy: float, wz: float, k: float
) -> None:
    """With an axial ratio k, to_body is the ring-plane part of the three-component world
    vector (k w_y, w_y, w_z), written here as R_wb^T w from the full matrix (an independent
    construction), and from_body inverts it wherever the map's |det| is large enough."""
    r = _rot(np.array([roll]), np.array([pitch]), np.array([yaw]))
    w = np.array([[wy, wz]])
    whole = np.einsum("tij,ti->tj", r, np.array([[k * wy, wy, wz]]))[:, 1:]
    np.testing.assert_allclose(to_body(r, w, k), whole, atol=1e-12)
    back = from_body(r, whole, k)
    if np.isfinite(back).all():
        np.testing.assert_allclose(back, w, atol=1e-9)
    if abs(k) > 0.3 and abs(pitch) > 0.05 and abs(wy) > 0.1:  # the old map misses it
        assert np.abs(to_body(r, w) - whole).max() > 5e-4


def _amp(x: np.ndarray) -> float:
    return float(np.std(x[:, 1]))


def test_a_pitching_hull_keeps_the_heave() -> None:
    """A heave flow seen by a hull pitching 11 degrees rms: the integral of the ring-plane
    acceleration through from_body gives the heave back; through the transpose (to_world) it
    loses the part along the hull's axis (2.1 % of the heave here, cos^2 pitch where the
    pitch peaks with the flow), the error the stage made before."""
    fs = 200.0
    t = np.arange(0.0, 60.0, 1 / fs)
    w = 2 * math.pi * 0.6
    pitch = math.radians(11.0) * math.sqrt(2) * np.sin(w * t + 0.3)
    r = _rot(0 * t, pitch, 0 * t)
    u = np.stack([0 * t, 0.05 * np.sin(w * t)], -1)  # world (y, z)
    du = np.stack([0 * t, 0.05 * w * np.cos(w * t)], -1)
    g_ring = to_body(r, du)  # what the ring sees
    good = integrate(from_body(r, g_ring), t)
    bad = integrate(to_world(r, g_ring), t)
    assert abs(_amp(good) / _amp(u) - 1.0) < 0.002
    assert _amp(bad) / _amp(u) < 0.985


def test_pattern_segments() -> None:
    t = np.arange(20.0)
    p = np.array([0] * 5 + [1] * 10 + [0] * 5)
    near = near_change(t, p, 2.5)
    assert near.tolist() == [False] * 3 + [True] * 5 + [False] * 5 + [True] * 5 + [False] * 2
    assert not near_change(t, 0 * p, 2.5).any()
    means = segment_means(np.stack([t, -t], -1), p)
    assert means[0, 0] == 2.0 and means[10, 0] == 9.5 and means[-1, 1] == -17.0


def test_mean_removal_bias_against_random_phases() -> None:
    """(F4') Removing g's mean over a record that starts at rest and ends mid-wave biases g by
    u(T) / T; the stated variance, from the estimate's mean square over the last period, is
    the realised bias's mean square over random end phases within 15 % (and zero for a run
    that starts and ends at rest)."""
    from pipeline.estimation.flow import mean_removal_variance

    fs, f = 200.0, 0.6
    rng = np.random.default_rng(5)
    bias2, stated = [], []
    for _ in range(200):
        dur = rng.uniform(15.0, 25.0)
        t = np.arange(0.0, dur, 1 / fs)
        om = 2 * math.pi * f
        u = 0.07 * np.sin(om * np.clip(t - 5.0, 0.0, None) + rng.uniform(0, 2 * math.pi))
        u[t < 5.0] = 0.0
        g = np.gradient(u, t)
        bias2.append(float(np.mean(g)) ** 2)  # what the removal takes out of the true g
        uu = np.stack([u, 0 * u], -1)
        stated.append(float(mean_removal_variance(uu, t, np.zeros(t.size, np.int64), 1 / f)[0, 0]))
    assert abs(np.mean(stated) / np.mean(bias2) - 1.0) < 0.15, (np.mean(stated), np.mean(bias2))
    t = np.arange(0.0, 20.0, 1 / fs)
    rest = np.stack([np.where((t > 3) & (t < 17), np.sin(t), 0.0), 0 * t], -1)
    assert np.all(mean_removal_variance(rest, t, np.zeros(t.size, np.int64), 1.0) == 0.0)
