"""Each correction of the source (SPEC 3, docs/errata.md) fails under the printed form."""

import numpy as np
import pytest

from pipeline.physics import attitude, flow, forces, fourier, hydrostatics

RHO, G, R, L = 998.0, 9.81, 0.1, 1.12
V = np.pi * R**2 * L
GAMMA = np.arange(1, 12, 2) * np.pi / 6
ALPHA = np.pi / 3


def port_pressures_from_geometry(roll: float, pitch: float) -> np.ndarray:
    """Hydrostatic dP per module, from the depth of each port of the rotated hull."""
    q = attitude.quaternion_from_roll_pitch_yaw(roll, pitch, 0.0)
    r = attitude.rotation_matrices(q)

    def p(g: np.ndarray) -> np.ndarray:
        pts = np.stack([0 * g, R * np.sin(g), R * np.cos(g)])
        return -RHO * G * (np.array([0, 0, 1.0]) @ (r @ pts))

    return p(GAMMA + ALPHA / 2) - p(GAMMA - ALPHA / 2)


def printed_s1(theta: float, phi: float, with_g: bool) -> np.ndarray:
    """S(1) as printed (theta called roll, phi pitch), optionally with the missing g."""
    k = RHO * R * (G if with_g else 1.0) * np.cos(theta)
    cos_d = np.cos(GAMMA + ALPHA / 2) - np.cos(GAMMA - ALPHA / 2)
    sin_d = np.sin(GAMMA + ALPHA / 2) - np.sin(GAMMA - ALPHA / 2)
    return k * (np.cos(phi) * cos_d - np.sin(phi) * sin_d)


def test_item1_printed_s1_fails_and_ours_matches_the_geometry() -> None:
    roll, pitch = np.radians(52.0), np.radians(6.0)
    truth = port_pressures_from_geometry(roll, pitch)
    ours = hydrostatics.static_dp(
        attitude.gravity_from_roll_pitch(roll, pitch)[None], GAMMA, ALPHA, RHO, G, R
    )[0]
    np.testing.assert_allclose(ours, truth, atol=1e-9)
    scale = np.abs(truth).max()
    # printed: no g, and roll/pitch named the other way round
    assert np.abs(printed_s1(roll, pitch, with_g=False) - truth).max() > 0.5 * scale
    # even with g restored, reading theta as roll (as the text names it) is wrong
    assert np.abs(printed_s1(roll, pitch, with_g=True) - truth).max() > 0.1 * scale


def test_item2_printed_s3_is_heave_not_sway_and_sway_peaks_at_roll_90() -> None:
    def sway(roll: float, pitch: float) -> float:
        return float(
            forces.buoyancy_force(attitude.gravity_from_roll_pitch(roll, pitch), RHO, G, V)[1]
        )

    def printed_s3(roll: float, pitch: float) -> float:
        return RHO * G * L * np.pi * R**2 * np.cos(roll) * np.cos(pitch)

    roll, pitch = np.radians(30.0), np.radians(10.0)
    assert abs(printed_s3(roll, pitch) - abs(sway(roll, pitch))) > 100.0  # N: not the sway force
    heave = float(
        forces.buoyancy_force(attitude.gravity_from_roll_pitch(roll, pitch), RHO, G, V)[2]
    )
    assert printed_s3(roll, pitch) == pytest.approx(-heave, rel=1e-12)  # it is the heave component
    rolls = np.radians(np.linspace(-180, 180, 3601))
    s = np.array([abs(sway(r, 0.0)) for r in rolls])
    assert np.degrees(abs(rolls[s.argmax()])) == pytest.approx(90.0, abs=0.1)
    assert s.max() == pytest.approx(345.0, abs=1.0)
    assert abs(sway(np.pi, 0.0)) < 1e-9  # the printed "at roll +-pi" has zero sway force


def test_item3_drag_needs_area_and_sign() -> None:
    v = np.array([-0.3, 0.3])
    ours = flow.drag_force(v, RHO, 2 * R, L)
    assert ours[0] > 0 > ours[1]  # opposes the relative velocity
    re = np.abs(v) * 2 * R / flow.WATER_KINEMATIC_VISCOSITY_M2_S
    printed = RHO / 2 * v**2 * flow.drag_coefficient(re)
    assert printed[0] == printed[1]  # same sign either way: cannot oppose motion
    assert abs(printed[1] / ours[1]) == pytest.approx(1 / (2 * R * L))  # and lacks D L [m^2]


def _integrate_sway(pressure) -> float:
    g = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    return float(-L * R * np.sum(pressure(g) * np.sin(g)) * 2 * np.pi / g.size)


def test_item4_printed_s27_gives_the_wrong_added_mass_force_for_negative_flow() -> None:
    ratio, v_rel, dv_rel = 0.1, -0.2, 1.5
    cd = float(flow.drag_coefficient(abs(v_rel) * 2 * R / flow.WATER_KINEMATIC_VISCOSITY_M2_S))
    m_a = ratio * RHO * V
    modelled = -m_a * dv_rel + float(flow.drag_force(v_rel, RHO, 2 * R, L))
    ours = flow.pressure_coefficients([v_rel, 0.0], [dv_rel, 0.0], R, RHO, ratio)
    assert _integrate_sway(lambda g: fourier.field(ours, g)) == pytest.approx(modelled, rel=1e-9)

    def printed(theta: np.ndarray) -> np.ndarray:
        return ratio * RHO * R * dv_rel * np.cos(theta) + RHO * cd / np.pi * v_rel**2 * (
            np.cos(2 * theta) + np.cos(theta) - 0.5
        )

    psi = np.sign(v_rel) * np.pi / 2  # theta from the upstream stagnation point
    from_stagnation = _integrate_sway(lambda g: printed(g - psi))
    from_sway_axis = _integrate_sway(lambda g: printed(g - np.pi / 2))
    assert abs(from_stagnation - modelled) > 0.5 * abs(m_a * dv_rel)
    assert abs(from_sway_axis - modelled) > 0.5 * abs(float(flow.drag_force(v_rel, RHO, 2 * R, L)))
