"""The vehicle's force truth: the simulated pressure integrated over the whole hull surface.

The estimator (and the rings' truth ``fy_n``) uses the strip model: each ring stands for a
strip of length l, and its force is -pi R l (b_1, a_1) of the field at the ring's own axial
position. The truth here does not share that form. It integrates the pressure the simulation
puts on the hull,

    F = -int_{-L/2}^{L/2} int_0^{2 pi} P(gamma, x) n(gamma) R d gamma dx      (n = (sin, cos))

over the cylindrical surface, with P(gamma, x) the field of the hull-flow model for the flow
*at each axial station x* (the wave's phase, envelope delay and spreading at x, the ring's
incoherent turbulence over its strip, the wave pressure's Hessian at x), plus the two flat
ends, whose outward normals are axial (+-x): they carry no sway or heave force, so their
share is zero exactly. The end correction the model applies (Hoerner's drag factor and the
3-D added-mass factor) is the model's, applied uniformly along the strips, as the strip model
applies it. The hull is rigid and does not yaw relative to its sway, so v, dv/dt and the
attitude are the same at every station.

The integral in x is Gauss-Legendre over each ring's strip (``N_STATIONS`` = 4 nodes: exact for
polynomials of degree 2N - 1 in x; the flow varies over the strip on the wave's trace length
2 pi / (k sin beta) > 7 m), the one in gamma is exact for the field's trigonometric modes
(mode 1 carries the force). What the strip model then misses is the variation of the flow
along each strip (docs/synth.md "Truth").
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from pipeline.physics.forces import ring_force
from pipeline.physics.hydro import HullFlow
from pipeline.sim.field import ring_coefficients
from pipeline.sim.wavegen import (
    PlateRun,
    RingFlow,
    TankGeometry,
    flow_and_rate3,
    plate_flow,
    pressure_hessian_world,
)

FloatArray = npt.NDArray[np.float64]

#: Gauss-Legendre nodes per ring strip.
N_STATIONS = 4


def strip_stations(
    x_centre_m: float, length_m: float, n: int = N_STATIONS
) -> tuple[FloatArray, FloatArray]:
    """Gauss-Legendre nodes [m] and weights [m] over the strip x_centre +- length / 2."""
    nodes, weights = np.polynomial.legendre.leggauss(n)
    half = 0.5 * length_m
    return x_centre_m + half * nodes, half * weights


def station_flow(
    plate: PlateRun | None, tank: TankGeometry, x_m: float, ring_flow: RingFlow
) -> RingFlow:
    """The flow at axial station ``x_m`` of a ring's strip.

    The plate's wave (fundamental and bound harmonic, deterministic in x) at ``x_m``, plus
    the ring's own incoherent components (turbulence), taken as coherent over its strip.
    Without a plate (calibrations) the ring's flow, which does not depend on x.
    """
    if plate is None:
        return ring_flow
    wave = plate_flow(plate, tank, x_m, np.random.default_rng(0), n_turbulence=0).components
    return RingFlow(wave + ring_flow.components[len(wave) :])


def surface_force(
    models: tuple[HullFlow, ...],
    ring_flows: tuple[RingFlow, ...],
    x_rings_m: tuple[float, ...],
    segments_m: tuple[float, ...],
    radii_m: tuple[float, ...],
    plate: PlateRun | None,
    tank: TankGeometry,
    t_s: npt.ArrayLike,
    v_m_s: npt.ArrayLike,
    a_m_s2: npt.ArrayLike,
    r_world_body: npt.ArrayLike,
    density_kg_m3: float,
    n_stations: int = N_STATIONS,
) -> FloatArray:
    """Body (F_y, F_z) [N] of the pressure over the whole hull surface, shape (T, 2).

    Args:
        models: the hull-flow model of each ring's strip.
        ring_flows: each ring's flow (its turbulence is used over its strip).
        x_rings_m: body x of each ring (the strip's centre) [m].
        segments_m: strip lengths [m] (together the hull's length).
        radii_m: hull radius per strip [m].
        plate: the plate run (None: no wave).
        tank: the tank geometry.
        t_s: sample times [s], shape (T,).
        v_m_s: hull sway velocity (world y) [m/s], shape (T,).
        a_m_s2: its rate [m/s^2], shape (T,).
        r_world_body: rotation matrices R_wb, shape (T, 3, 3).
        density_kg_m3: rho [kg/m^3].
        n_stations: Gauss-Legendre nodes per strip.
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(v_m_s, dtype=np.float64)
    a = np.asarray(a_m_s2, dtype=np.float64)
    rot = np.asarray(r_world_body, dtype=np.float64)
    total = np.zeros((t.size, 2))
    for model, flow, x_r, seg, rad in zip(
        models, ring_flows, x_rings_m, segments_m, radii_m, strict=True
    ):
        xs, ws = strip_stations(x_r, seg, n_stations)
        for x, w in zip(xs, ws, strict=True):
            f_x = station_flow(plate, tank, float(x), flow)
            u, du = flow_and_rate3(f_x, t)
            rel = np.stack([-u[:, 0], v - u[:, 1], -u[:, 2]], axis=-1)
            drel = np.stack([-du[:, 0], a - du[:, 1], -du[:, 2]], axis=-1)
            hess = pressure_hessian_world(f_x, t, density_kg_m3)
            coef = ring_coefficients(model, rot, rel, drel, du, hess)
            fy, fz = ring_force(coef, rad, float(w))  # -pi R w (b_1, a_1): the gamma integral
            total += np.stack([fy, fz], axis=-1)
    return total
