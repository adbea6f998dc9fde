"""tests/flow_truth.py: the truth's flow in the ring plane keeps the axial component."""

from __future__ import annotations

import numpy as np
from flow_truth import ring_plane
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.estimation.flow import to_body
from pipeline.physics.attitude import rotation_matrices
from pipeline.sim.motion import attitude_quaternions


def _about_y(pitch: float) -> np.ndarray:
    """Body-to-world rotation by ``pitch`` about the y axis, written out (not from quaternions)."""
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([[[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]])


def test_a_pitched_hull_sees_the_axial_flow_in_heave() -> None:
    """A purely axial world flow (the oblique wave's x component) on a hull pitched by 10
    degrees has body heave w_x sin(pitch); the (y, z)-only projection the flow test used
    before (``to_body`` of (w_y, w_z)) gives zero there."""
    pitch, wx = np.radians(10.0), 0.15
    r = _about_y(pitch)
    body = ring_plane(r, np.array([[wx, 0.0, 0.0]]))
    np.testing.assert_allclose(body[0], [0.0, wx * np.sin(pitch)], atol=1e-15)
    assert abs(to_body(r, np.array([[0.0, 0.0]]))[0, 1] - body[0, 1]) > 0.02


@settings(max_examples=60, deadline=None)
@given(
    roll=st.floats(-0.6, 0.6),
    pitch=st.floats(-0.6, 0.6),
    yaw=st.floats(-3.1, 3.1),
    w=st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))),
)
def test_ring_plane_is_the_body_frame_vector(
    roll: float, pitch: float, yaw: float, w: tuple[float, float, float]
) -> None:
    """Against the rotation applied to each body axis: body component i = e_i . R^T w =
    (R e_i) . w, with R from the campaign's own quaternions (Z-up world)."""
    q = attitude_quaternions(np.array([roll]), np.array([pitch]), np.array([yaw]), [0, 0, 1])
    r = rotation_matrices(q)
    wv = np.asarray(w)
    expect = [float((r[0] @ e) @ wv) for e in np.eye(3)[1:]]
    np.testing.assert_allclose(ring_plane(r, wv[None, :])[0], expect, atol=1e-12)
    # with no axial component it is the old (y, z) projection
    np.testing.assert_allclose(
        ring_plane(r, np.array([[0.0, w[1], w[2]]])),
        to_body(r, np.array([[w[1], w[2]]])),
        atol=1e-12,
    )
