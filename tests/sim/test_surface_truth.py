"""The surface-integral vehicle truth against an independent brute-force surface quadrature."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.config import Vehicle
from pipeline.physics.attitude import quaternion_from_roll_pitch_yaw, rotation_matrices
from pipeline.physics.fourier import field
from pipeline.sim.field import ring_coefficients, ring_flow_model
from pipeline.sim.spec import RING_X_M, default_vehicle
from pipeline.sim.surface_truth import surface_force
from pipeline.sim.wavegen import (
    PlateRun,
    RingFlow,
    TankGeometry,
    flow_and_rate3,
    plate_flow,
    pressure_hessian_world,
)


def _setup(
    f_hz: float, amp_m: float
) -> tuple[Vehicle, PlateRun, TankGeometry, tuple[RingFlow, ...]]:
    vehicle = default_vehicle()
    plate = PlateRun(f_hz, amp_m, 1.0, 60.0)
    tank = TankGeometry()
    rng = np.random.default_rng(5)
    flows = tuple(plate_flow(plate, tank, x, rng) for x in RING_X_M)
    return vehicle, plate, tank, flows


@pytest.mark.parametrize(("f_hz", "amp_m"), [(0.3, 0.05), (0.6, 0.022)])
def test_surface_force_against_a_brute_force_surface_quadrature(f_hz: float, amp_m: float) -> None:
    vehicle, plate, tank, flows = _setup(f_hz, amp_m)
    rho = vehicle.fluid_density_kg_m3
    t = np.array([30.0, 31.37, 33.1])
    v = np.array([0.03, -0.05, 0.01])
    a = np.array([0.2, -0.1, 0.05])
    q = quaternion_from_roll_pitch_yaw(
        np.radians([10.0, -20.0, 5.0]), np.radians([15.0, 3.0, -25.0]), np.full(3, np.pi)
    )
    rot = rotation_matrices(q)
    rings = vehicle.rings
    models = tuple(
        ring_flow_model("measured", vehicle, tank, plate, x, r.radius_m)
        for x, r in zip(RING_X_M, rings, strict=True)
    )
    segs = tuple(r.segment_length_m for r in rings)
    radii = tuple(r.radius_m for r in rings)
    args = (models, flows, RING_X_M, segs, radii, plate, tank, t, v, a, rot, rho)
    truth = surface_force(*args)
    # brute force: midpoint rule over x on each strip and over gamma, P evaluated on the mesh,
    # F = -sum P n R d gamma dx, n = (sin gamma, cos gamma) in body (y, z)
    gamma = (np.arange(720) + 0.5) * 2 * math.pi / 720
    brute = np.zeros((t.size, 2))
    for model, flow, x_r, seg, rad in zip(models, flows, RING_X_M, segs, radii, strict=True):
        n_x = 240
        xs = x_r - seg / 2 + (np.arange(n_x) + 0.5) * seg / n_x
        for x in xs:
            wave = plate_flow(plate, tank, float(x), np.random.default_rng(1), n_turbulence=0)
            local = RingFlow(wave.components + flow.components[2:])
            u, du = flow_and_rate3(local, t)
            rel = np.stack([-u[:, 0], v - u[:, 1], -u[:, 2]], -1)
            drel = np.stack([-du[:, 0], a - du[:, 1], -du[:, 2]], -1)
            coef = ring_coefficients(
                model, rot, rel, drel, du, pressure_hessian_world(local, t, rho)
            )
            p = field(coef, gamma)  # (T, G)
            da = rad * (2 * math.pi / 720) * (seg / n_x)
            brute[:, 0] -= np.sum(p * np.sin(gamma), axis=-1) * da
            brute[:, 1] -= np.sum(p * np.cos(gamma), axis=-1) * da
    np.testing.assert_allclose(truth, brute, rtol=2e-5, atol=1e-5)
    # and the strip model (each ring's field at its own axis) is a different number
    strip = surface_force(*args, n_stations=1)
    miss = np.abs(strip[:, 0] - truth[:, 0])
    assert miss.max() > 1e-3 * np.abs(truth[:, 0]).max()
