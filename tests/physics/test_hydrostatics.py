"""Hydrostatic readings of absolute and differential modules (pipeline/physics/hydrostatics.py)."""

import numpy as np
import scipy.spatial.transform as sst
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics import hydrostatics as hs
from pipeline.physics.attitude import gravity_body

RHO, G = 998.0, 9.81


def direct_pressure(q: np.ndarray, p: np.ndarray, up: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """rho g times the depth below world height 0 of each module, built in the world frame.

    Independent of the model: scipy's rotation of the body positions, no g_b at all.
    """
    world = p[:, None, :] + np.einsum("tij,kj->tki", sst.Rotation.from_quat(q).as_matrix(), r_b)
    return RHO * G * -(world @ up)


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    k=st.integers(1, 9),
    radius=st.floats(0.01, 1.0),
    x_m=st.floats(-2.0, 2.0),
    tilt_up=st.booleans(),
    off=st.tuples(*[st.floats(-0.5, 0.5)] * 3),
)
def test_absolute_head_is_the_pressure_at_the_module_world_position(
    seed: int, k: int, radius: float, x_m: float, tilt_up: bool, off: tuple[float, float, float]
) -> None:
    """Also with the mocap reference point off the hull axis (``vehicle.mocap_offset_m``,
    issue 29): the module sits at r_k - m from it."""
    rng = np.random.default_rng(seed)
    t = 5
    q = sst.Rotation.random(t, random_state=seed).as_quat()
    p = rng.uniform(-3, 3, (t, 3))
    up = np.array([0.0, 0.0, 1.0]) if not tilt_up else rng.normal(size=3)
    up = up / np.linalg.norm(up)
    gamma = rng.uniform(0, 2 * np.pi, k)
    r_b = np.stack([np.full(k, x_m), radius * np.sin(gamma), radius * np.cos(gamma)], -1)
    r_b = r_b - np.asarray(off)
    got = hs.static_head(
        gravity_body(q, up), hs.height_m(p, up), gamma, x_m, RHO, G, radius, offset_m=off
    )
    np.testing.assert_allclose(got, direct_pressure(q, p, up, r_b), atol=1e-6 * RHO * G)


def test_pitch_and_depth_move_an_absolute_ring_and_cancel_in_a_differential_one() -> None:
    gamma = np.array([0.0, np.pi / 2, np.pi, 3 * np.pi / 2])
    # upright at two depths: the head grows by rho g per metre, differences do not move
    g_up = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    h = np.array([-0.2, -1.2])
    head = hs.static_head(g_up, h, gamma, 0.4, RHO, G, 0.1)
    np.testing.assert_allclose(head[1] - head[0], RHO * G * 1.0)
    np.testing.assert_allclose(head[0], RHO * G * (0.2 + 0.1 * np.cos(gamma)))
    dp = hs.static_reading(g_up, h, gamma, 1.0, RHO, G, 0.1, absolute=False)
    np.testing.assert_allclose(dp[0], dp[1])
    # nose up by 90 degrees (g_b = -x): a ring 0.4 m ahead of the reference is 0.4 m higher
    nose_up = np.array([[-1.0, 0.0, 0.0]])
    head = hs.static_head(nose_up, np.array([-1.0]), gamma, 0.4, RHO, G, 0.1)
    np.testing.assert_allclose(head[0], RHO * G * (1.0 - 0.4))


def test_absolute_head_minus_its_mean_is_the_differential_field() -> None:
    rng = np.random.default_rng(3)
    g = rng.normal(size=(6, 3))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    gamma = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    head = hs.static_head(g, np.zeros(6), gamma, 0.3, RHO, G, 0.12)
    a1, b1 = hs.static_coefficients(g, RHO, G, 0.12).T
    a0 = RHO * G * g[:, 0] * 0.3
    np.testing.assert_allclose(
        head, a0[:, None] + a1[:, None] * np.cos(gamma) + b1[:, None] * np.sin(gamma), atol=1e-9
    )


def test_ring_static_reading_is_static_reading_with_the_manifest_ring() -> None:
    from dataclasses import replace

    from pipeline.sim.spec import default_vehicle

    v = replace(default_vehicle(), fluid_density_kg_m3=1025.0, gravity_m_s2=9.79)
    rng = np.random.default_rng(3)
    g = rng.normal(size=(20, 3))
    g *= 9.79 / np.linalg.norm(g, axis=1, keepdims=True)
    h = rng.normal(size=20)
    ring = replace(v.rings[1], port_separation_rad=0.9, radius_m=0.12)
    got = hs.ring_static_reading(g, None, ring, v)
    want = hs.static_reading(g, None, ring.gamma, 0.9, 1025.0, 9.79, 0.12)
    assert np.array_equal(got, want) and np.ptp(got) > 0
    ab = replace(ring, ports=1, x_m=0.3)
    got = hs.ring_static_reading(g, h, ab, v)
    want = hs.static_reading(g, h, ab.gamma, 0.9, 1025.0, 9.79, 0.12, True, 0.3)
    assert np.array_equal(got, want)
    assert not np.allclose(got, hs.ring_static_reading(g, h + 1.0, ab, v))
