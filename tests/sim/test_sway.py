"""The 1-DOF hull: one model of the hydrodynamic force, drag sign, the oscillating flow."""

from dataclasses import replace

import numpy as np
import pytest

from pipeline.physics.flow import hydrodynamic_force as segment_force
from pipeline.sim.spec import default_vehicle
from pipeline.sim.sway import OscillatingFlow, SwayHull

HULL = SwayHull(
    mass_kg=998.0 * np.pi * 0.01 * 1.12,
    added_mass_ratio=0.1,
    radius_m=0.1,
    length_m=1.12,
    density_kg_m3=998.0,
)


def test_acceleration_is_newton_with_the_hydrodynamic_force() -> None:
    # m dv/dt = F_H + F_c, with F_H the integral of the S(27) field over the whole hull
    rng = np.random.default_rng(0)
    v, u, du, fc = (rng.normal(0, s, 50) for s in (0.2, 0.2, 0.6, 10.0))
    a = HULL.acceleration(v, u, du, fc)
    fh = HULL.hydrodynamic_force(v, u, a, du)
    np.testing.assert_allclose(HULL.mass_kg * a, fh + fc, rtol=1e-12, atol=1e-9)
    fy, _ = segment_force(
        np.stack([v - u, 0 * v], -1),
        np.stack([a - du, 0 * v], -1),
        HULL.radius_m,
        HULL.length_m,
        HULL.density_kg_m3,
        HULL.added_mass_ratio,
    )
    np.testing.assert_allclose(fh, fy, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("v_rel", [-0.3, -0.05, 0.05, 0.3])
def test_drag_opposes_the_relative_motion(v_rel: float) -> None:
    # S(24) as printed, -(rho/2) v^2 C_d, pushes the same way for both signs of v
    assert np.sign(HULL.drag(v_rel)) == -np.sign(v_rel)


def test_flow_acceleration_is_the_derivative_of_the_velocity() -> None:
    flow = OscillatingFlow(0.2, 0.5)
    t = np.linspace(0.0, 4.0, 4001)
    np.testing.assert_allclose(
        np.gradient(flow.velocity(t), t)[1:-1], flow.acceleration(t)[1:-1], atol=1e-5
    )
    assert np.max(np.abs(flow.velocity(t))) == pytest.approx(0.2, rel=1e-4)


def test_tapered_hull_sways_as_the_cylinder_of_its_volume() -> None:
    v = default_vehicle()
    assert SwayHull.from_vehicle(v).radius_m == v.radius_m
    aft = replace(v.rings[1], radius_m=0.06)
    tapered = replace(v, rings=(v.rings[0], aft))
    hull = SwayHull.from_vehicle(tapered)
    # the two 0.56 m segments cover the 1.12 m hull: V = pi (0.1^2 + 0.06^2) 0.56
    assert hull.mass_kg == pytest.approx(998.0 * np.pi * (0.1**2 + 0.06**2) * 0.56)
    assert hull.radius_m == pytest.approx(np.sqrt((0.1**2 + 0.06**2) / 2))
