"""The generated ring field: force-free higher modes, exact force, body-frame velocity."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics.attitude import quaternion_from_roll_pitch_yaw, rotation_matrices
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import field
from pipeline.physics.hydro import MEASURED, SOURCE, HullFlow
from pipeline.sim.field import body_relative, ring_coefficients

R, L, RHO, L_SEG = 0.1, 1.12, 998.0, 0.56


def brute_force(coef: np.ndarray, n: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """-l R int P(gamma) (sin gamma, cos gamma) d gamma by the midpoint rule."""
    g = (np.arange(n) + 0.5) * 2 * np.pi / n
    p = field(coef, g)
    fy = -L_SEG * R * (p * np.sin(g)).sum(axis=-1) * 2 * np.pi / n
    fz = -L_SEG * R * (p * np.cos(g)).sum(axis=-1) * 2 * np.pi / n
    return fy, fz


@given(
    st.floats(-0.6, 0.6),
    st.floats(-0.6, 0.6),
    st.floats(-3, 3),
    st.floats(-3, 3),
    st.floats(-0.6, 0.6),
    st.sampled_from([SOURCE, MEASURED]),
)
@settings(max_examples=60, deadline=None)
def test_field_integrates_to_the_modelled_force(
    vy: float, vz: float, ay: float, az: float, roll: float, kind: str
) -> None:
    flow = HullFlow.build(kind, R, L, RHO, kc=7.0)
    q = quaternion_from_roll_pitch_yaw(np.array([roll]), np.zeros(1), np.full(1, np.pi))
    rot = rotation_matrices(q)
    v, dv, du = np.array([[vy, vz]]), np.array([[ay, az]]), np.array([[az, -ay]])
    coef = ring_coefficients(flow, rot, v, dv, du)
    assert coef.shape == (1, 2 * flow.n_modes)
    fy, fz = brute_force(coef)
    m = flow.pressure_force(body_relative(q, v), body_relative(q, dv), body_relative(q, du), L_SEG)
    np.testing.assert_allclose(fy, m[:, 0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fz, m[:, 1], rtol=1e-9, atol=1e-9)
    ry, _ = ring_force(coef, R, L_SEG)
    np.testing.assert_allclose(ry, m[:, 0], rtol=1e-9, atol=1e-9)


def test_higher_modes_are_present_and_aligned_with_the_flow() -> None:
    rot = rotation_matrices(
        quaternion_from_roll_pitch_yaw(np.zeros(2), np.zeros(2), np.full(2, np.pi))
    )
    v = np.array([[0.3, 0.0], [0.0, 0.3]])
    for kind in (SOURCE, MEASURED):
        flow = HullFlow.build(kind, R, L, RHO)
        coef = ring_coefficients(flow, rot, v, np.zeros_like(v), np.zeros_like(v))
        n = flow.n_modes
        a3, b3 = coef[:, 2], coef[:, n + 2]
        assert np.all(np.hypot(a3, b3) > 1.0)  # Pa: a real, not negligible, higher mode
        np.testing.assert_allclose(np.hypot(a3[0], b3[0]), np.hypot(a3[1], b3[1]))
    assert HullFlow.build(MEASURED, R, L, RHO).n_modes >= 6


def test_body_relative_rotates_by_roll() -> None:
    roll = np.radians([0.0, 30.0])
    q = quaternion_from_roll_pitch_yaw(roll, np.zeros(2), np.full(2, np.pi))
    w = np.array([[1.0, 0.0], [1.0, 0.0]])  # world +y
    b = body_relative(q, w)
    # upright with yaw = pi: body y = world y
    np.testing.assert_allclose(b[0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(np.hypot(*b[1]), 1.0)
    np.testing.assert_allclose(b[1, 0], np.cos(roll[1]), atol=1e-12)
    # world up in the body of an upright vehicle is body -z
    np.testing.assert_allclose(body_relative(q[:1], [[0.0, 1.0]]), [[0.0, -1.0]], atol=1e-12)
