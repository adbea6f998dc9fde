"""Closed-form forces against brute-force integration of the pressure over the hull."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.physics import attitude, flow, forces, fourier, hydrostatics

RHO, G = 998.0, 9.81


def integrate_force(pressure, radius: float, length: float, n: int = 4096) -> tuple[float, float]:
    """F = -l R int P n d gamma, n = (0, sin, cos), by the periodic trapezoid rule."""
    gamma = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    p = pressure(gamma)
    w = 2 * np.pi / n
    return (
        float(-length * radius * np.sum(p * np.sin(gamma)) * w),
        float(-length * radius * np.sum(p * np.cos(gamma)) * w),
    )


@settings(max_examples=40, deadline=None)
@given(
    n_modes=st.integers(1, 6),
    radius=st.floats(0.02, 1.0),
    length=st.floats(0.05, 5.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_random_fourier_field_integrates_to_ring_force(
    n_modes: int, radius: float, length: float, seed: int
) -> None:
    c = np.random.default_rng(seed).normal(0, 50, 2 * n_modes)
    fy, fz = integrate_force(lambda g: fourier.field(c, g, a0=1e5), radius, length)
    cfy, cfz = forces.ring_force(c, radius, length)
    scale = np.pi * radius * length * np.abs(c).max()
    assert abs(fy - cfy) <= 1e-9 * scale
    assert abs(fz - cfz) <= 1e-9 * scale


def hydrostatic_pressure_from_geometry(q_wb: np.ndarray, up: np.ndarray, radius: float):
    """P(gamma) = rho g depth, depth of the hull point found by rotating it into the world."""
    r = attitude.rotation_matrices(q_wb)

    def pressure(gamma: np.ndarray) -> np.ndarray:
        p_body = np.stack([0 * gamma, radius * np.sin(gamma), radius * np.cos(gamma)])
        height = up @ (r @ p_body)
        return 2e5 - RHO * G * height

    return pressure


@settings(max_examples=40, deadline=None)
@given(
    roll=st.floats(-np.pi, np.pi),
    pitch=st.floats(-1.5, 1.5),
    yaw=st.floats(-np.pi, np.pi),
    up=st.sampled_from([(0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)]),
)
def test_hydrostatic_field_integrates_to_buoyancy(
    roll: float, pitch: float, yaw: float, up
) -> None:
    radius, length = 0.1, 1.12
    up_v = np.asarray(up)
    q = attitude.quaternion_from_roll_pitch_yaw(roll, pitch, yaw, up_v)
    fy, fz = integrate_force(hydrostatic_pressure_from_geometry(q, up_v, radius), radius, length)
    g_b = attitude.gravity_body(q, up_v)
    f = forces.buoyancy_force(g_b, RHO, G, np.pi * radius**2 * length)
    scale = RHO * G * np.pi * radius**2 * length
    assert abs(fy - f[1]) <= 1e-9 * scale
    assert abs(fz - f[2]) <= 1e-9 * scale
    # and the closed-form static coefficients give the same ring force
    sfy, sfz = forces.ring_force(
        hydrostatics.static_coefficients(g_b, RHO, G, radius), radius, length
    )
    assert abs(sfy - f[1]) <= 1e-9 * scale and abs(sfz - f[2]) <= 1e-9 * scale


@settings(max_examples=40, deadline=None)
@given(roll=st.floats(-np.pi, np.pi), pitch=st.floats(-1.5, 1.5), alpha=st.floats(0.1, 3.0))
def test_static_dp_equals_port_pressures_of_the_geometry(
    roll: float, pitch: float, alpha: float
) -> None:
    up = np.array([0.0, 0.0, 1.0])
    q = attitude.quaternion_from_roll_pitch_yaw(roll, pitch, 0.3, up)
    pressure = hydrostatic_pressure_from_geometry(q, up, 0.1)
    gamma = np.arange(1, 12, 2) * np.pi / 6
    expected = pressure(gamma + alpha / 2) - pressure(gamma - alpha / 2)
    got = hydrostatics.static_dp(attitude.gravity_body(q, up)[None], gamma, alpha, RHO, G, 0.1)[0]
    np.testing.assert_allclose(got, expected, atol=1e-9 * RHO * G * 0.1)


@settings(max_examples=40, deadline=None)
@given(
    vy=st.floats(-1.0, 1.0),
    vz=st.floats(-1.0, 1.0),
    ay=st.floats(-3.0, 3.0),
    az=st.floats(-3.0, 3.0),
)
def test_flow_field_integrates_to_modelled_force(
    vy: float, vz: float, ay: float, az: float
) -> None:
    """The corrected S(27) field integrates to -m_a dv_rel/dt + drag on the segment."""
    radius, seg, ratio = 0.1, 0.56, 0.1
    coeffs = flow.pressure_coefficients([vy, vz], [ay, az], radius, RHO, ratio)
    fy, fz = integrate_force(lambda g: fourier.field(coeffs, g), radius, seg)
    m_a_seg = ratio * RHO * np.pi * radius**2 * seg
    drag = flow.drag_force_plane(np.array([vy, vz]), RHO, 2 * radius, seg)
    assert abs(fy - (-m_a_seg * ay + drag[0])) < 1e-9 * (1 + abs(fy))
    assert abs(fz - (-m_a_seg * az + drag[1])) < 1e-9 * (1 + abs(fz))
