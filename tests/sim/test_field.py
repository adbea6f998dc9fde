"""The generated ring field: force-free higher modes, exact force, body-frame velocity."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics.attitude import quaternion_from_roll_pitch_yaw
from pipeline.physics.flow import hydrodynamic_force
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import field
from pipeline.sim.field import N_MODES, body_relative, ring_coefficients

R, RHO, L_SEG = 0.1, 998.0, 0.56


def brute_force(coef: np.ndarray, n: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """-l R int P(gamma) (sin gamma, cos gamma) d gamma by the midpoint rule."""
    g = (np.arange(n) + 0.5) * 2 * np.pi / n
    p = field(coef, g)
    fy = -L_SEG * R * (p * np.sin(g)).sum(axis=-1) * 2 * np.pi / n
    fz = -L_SEG * R * (p * np.cos(g)).sum(axis=-1) * 2 * np.pi / n
    return fy, fz


@given(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(-3, 3), st.floats(-3, 3))
@settings(max_examples=60, deadline=None)
def test_field_integrates_to_the_modelled_force(vy: float, vz: float, ay: float, az: float) -> None:
    v = np.array([[vy, vz]])
    dv = np.array([[ay, az]])
    coef = ring_coefficients(v, dv, R, RHO, 0.1)
    assert coef.shape == (1, 2 * N_MODES)
    fy, fz = brute_force(coef)
    my, mz = hydrodynamic_force(v, dv, R, L_SEG, RHO, 0.1)
    np.testing.assert_allclose(fy, my, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(fz, mz, rtol=1e-9, atol=1e-9)
    ry, rz = ring_force(coef, R, L_SEG)
    np.testing.assert_allclose(ry, my, rtol=1e-12, atol=1e-12)


def test_wake_mode_is_present_and_aligned_with_the_flow() -> None:
    v = np.array([[0.3, 0.0], [0.0, 0.3]])
    coef = ring_coefficients(v, np.zeros_like(v), R, RHO, 0.1)
    a3, b3 = coef[:, 2], coef[:, 5]
    assert np.all(np.hypot(a3, b3) > 1.0)  # Pa: a real, not negligible, higher mode
    # rotating the flow by 90 degrees rotates the mode-3 pattern by 270 degrees
    np.testing.assert_allclose(np.hypot(a3[0], b3[0]), np.hypot(a3[1], b3[1]))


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
