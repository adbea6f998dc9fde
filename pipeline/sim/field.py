"""The dynamic pressure field on each ring, from the shared hull-flow model.

The field is :meth:`pipeline.physics.hydro.HullFlow.coefficients` of the hull's velocity
relative to the local flow, its rate and the flow's own acceleration, all expressed in body
axes (y starboard, z down): ``v_rel = R_wb^T (v_hull - U)``, ``dv_rel = R_wb^T (a_hull - dU/dt)``
and ``du = R_wb^T dU/dt`` (the accelerations in the body axes of the moment).

With the ``measured`` hydrodynamics the field has 8 modes (a_1..a_8, b_1..b_8): the potential
flow's inertia (Froude-Krylov plus added mass) in mode 1, the measured separated-flow Cp(theta)
oriented along the relative flow in modes 1-8, the twice-frequency lift in mode 1 and, in a
wave, the curvature of the ambient wave pressure across the hull (the shear) in mode 2. With
``source`` it has 3: the corrected S(27) modes 1-2 plus a force-free wake mode
c_3 (rho C_d / pi) |v_rel|^2 cos 3 (gamma - psi), c_3 = 0.2. Only mode 1 carries force
(``F_y = -pi R l b_1``, ``F_z = -pi R l a_1``), so the ring force is exactly the model's strip
force whatever the higher modes are. With six modules at odd multiples of 30 degrees b_3 is
unobservable and modes above 3 alias into the 3-mode fit (mode 5 into mode 1 with the opposite
sign, mode 7 with the same): the realistic effect the measured field brings.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from pipeline.config import Vehicle
from pipeline.physics.attitude import rotation_matrices
from pipeline.physics.hydro import HullFlow
from pipeline.sim.wavegen import PlateRun, TankGeometry, plate_kc

FloatArray = npt.NDArray[np.float64]

#: Fourier modes the vehicle fits from six modules (S(23) discussion).
FIT_MODES = 3


def body_relative(q_world_body: npt.ArrayLike, world_yz: npt.ArrayLike) -> FloatArray:
    """Body (y, z) components of a world vector lying in the world (y, up) plane, shape (T, 2).

    Args:
        q_world_body: body-to-world quaternions ``[x, y, z, w]``, shape (T, 4).
        world_yz: world (y, z) components [any unit], shape (T, 2); world x component is zero.
    """
    return body_relative_r(rotation_matrices(q_world_body), world_yz)


def body_relative_r(r_world_body: npt.ArrayLike, world_yz: npt.ArrayLike) -> FloatArray:
    """:func:`body_relative` from rotation matrices R_wb of shape (T, 3, 3).

    ``world_yz`` may also hold all three world components (x, y, up), shape (T, 3): the
    axial (world x) part then enters the ring plane through pitch and yaw.
    """
    r = np.asarray(r_world_body, dtype=np.float64)  # columns are body axes in world
    w = np.asarray(world_yz, dtype=np.float64)
    if w.shape[-1] == 3:
        return np.stack(
            [
                r[..., 0, 1] * w[..., 0] + r[..., 1, 1] * w[..., 1] + r[..., 2, 1] * w[..., 2],
                r[..., 0, 2] * w[..., 0] + r[..., 1, 2] * w[..., 1] + r[..., 2, 2] * w[..., 2],
            ],
            axis=-1,
        )
    # body = R^T world, world = (0, w_y, w_z)
    by = r[..., 1, 1] * w[..., 0] + r[..., 2, 1] * w[..., 1]
    bz = r[..., 1, 2] * w[..., 0] + r[..., 2, 2] * w[..., 1]
    return np.stack([by, bz], axis=-1)


def ring_coefficients(
    flow: HullFlow,
    r_world_body: npt.ArrayLike,
    v_rel_world: npt.ArrayLike,
    dv_rel_world: npt.ArrayLike,
    du_world: npt.ArrayLike,
    hessian_world: npt.ArrayLike | None = None,
) -> FloatArray:
    """Dynamic field coefficients ``[a_1..a_N, b_1..b_N]`` [Pa] of a ring, shape (T, 2N).

    Args:
        flow: the hull-flow model (its coefficients may be arrays over the leading axis).
        r_world_body: rotation matrices R_wb, shape (T, 3, 3).
        v_rel_world: world (y, up) hull velocity relative to the fluid, (T, 2) [m/s].
        dv_rel_world: its rate, (T, 2) [m/s^2].
        du_world: world (y, up) fluid acceleration at the ring, (T, 2) [m/s^2].
        hessian_world: the ambient wave pressure's world Hessian, (T, 3, 3), or its
            (d2p/dy dz, d2p/dz2), (T, 2) [Pa/m^2] (:func:`body_hessian`; None: uniform).
    """
    hess = None if hessian_world is None else body_hessian(r_world_body, hessian_world)
    return flow.coefficients(
        body_relative_r(r_world_body, v_rel_world),
        body_relative_r(r_world_body, dv_rel_world),
        body_relative_r(r_world_body, du_world),
        hess,
    )


def body_hessian(r_world_body: npt.ArrayLike, hessian_world: npt.ArrayLike) -> FloatArray:
    """(H_yz, (H_zz - H_yy) / 2) in the ring-plane body axes of a world Hessian, (T, 2).

    ``hessian_world`` is either the full world (x, y, up) Hessian, shape (T, 3, 3)
    (:func:`pipeline.sim.wavegen.pressure_hessian_world`; an oblique wave has
    H_yy = -cos^2 beta H_zz), or the pair (H_yz, H_zz) of a wave travelling along world y,
    shape (T, 2), whose (y, up) Hessian is [[-H_zz, H_yz], [H_yz, H_zz]]. In body axes
    H_b = M^T H M with M the world components of body y and z.
    """
    r = np.asarray(r_world_body, dtype=np.float64)
    h = np.asarray(hessian_world, dtype=np.float64)
    if h.shape[-2:] == (3, 3):
        m3 = r[..., :, 1:3]  # columns: body y, z in world (x, y, up)
        hb3 = np.swapaxes(m3, -1, -2) @ h @ m3
        return np.stack([hb3[..., 0, 1], 0.5 * (hb3[..., 1, 1] - hb3[..., 0, 0])], axis=-1)
    hyz, hzz = h[..., 0], h[..., 1]
    m = np.stack(
        [np.stack([r[..., 1, 1], r[..., 1, 2]], -1), np.stack([r[..., 2, 1], r[..., 2, 2]], -1)],
        -2,
    )  # rows: world y, up; columns: body y, z
    hw = np.stack([np.stack([-hzz, hyz], -1), np.stack([hyz, hzz], -1)], -2)
    hb = np.swapaxes(m, -1, -2) @ hw @ m
    return np.stack([hb[..., 0, 1], 0.5 * (hb[..., 1, 1] - hb[..., 0, 0])], axis=-1)


def ring_flow_model(
    hydrodynamics: str,
    vehicle: Vehicle,
    tank: TankGeometry,
    plate: PlateRun | None,
    x_ring_m: float,
    radius_m: float | None = None,
) -> HullFlow:
    """The hull-flow model of a ring for a log: KC of the plate's flow at the ring, if any.

    Without a running plate (calibrations) there is no oscillatory disturbance to take a KC
    from, and the model takes its steady values (table C_d, potential-flow C_a, no lift).
    ``radius_m`` is the hull radius at the ring (a tapered hull; None: ``vehicle.radius_m``).
    """
    r_m = vehicle.radius_m if radius_m is None else radius_m
    kc = None if plate is None else plate_kc(plate, tank, x_ring_m, 2 * r_m)
    return HullFlow.build(
        hydrodynamics,
        r_m,
        vehicle.length_m,
        vehicle.fluid_density_kg_m3,
        kc=kc,
    )
