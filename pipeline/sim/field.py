"""The dynamic pressure field on each ring: corrected S(27) plus force-free wake modes.

The first two modes are :func:`pipeline.physics.flow.pressure_coefficients` (S(27) corrected,
SPEC 3 item 4). On top of them a third mode models the separated wake: S(27) alone gives a
rear pressure (-1/2 in units of rho C_d |v|^2 / pi) well above the shoulders' minimum (-3/2),
while a real cylinder in subcritical cross flow has a flat, low base pressure behind the
separation points; a positive c_3 lowers the rear (-1/2 - c_3) and raises the front (3/2 + c_3):

    P_3(gamma) = c_3 (rho C_d / pi) |v_rel|^2 cos 3 (gamma - psi),   psi = atan2(v_y, v_z),

i.e. a_3 = c_3 k_d |v|^2 cos 3 psi, b_3 = c_3 k_d |v|^2 sin 3 psi with k_d = rho C_d / pi.
Only the first mode carries net force (``F_y = -pi R l b_1``, ``F_z = -pi R l a_1``), so the
ring force stays exactly the modelled one of S(24)/S(27) whatever c_3 is. With six modules at
odd multiples of 30 degrees b_3 is unobservable (SPEC 2) and a_3 is fitted; a_3 aliases into the
force only when a module is dropped (Supp. Fig. 3), which is the realistic effect.

The relative velocity is the hull's velocity relative to the fluid, expressed in body axes
(y starboard, z down): ``v_rel = R_wb^T (v_hull - U)``; its rate is ``R_wb^T (a_hull - dU/dt)``
(the acceleration relative to the fluid in the body axes of the moment).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from pipeline.physics.attitude import rotation_matrices
from pipeline.physics.flow import (
    WATER_KINEMATIC_VISCOSITY_M2_S,
    drag_coefficient,
    pressure_coefficients,
    reynolds,
)

FloatArray = npt.NDArray[np.float64]

#: Number of Fourier modes of the generated field (a_1..a_3, b_1..b_3).
N_MODES = 3

#: Wake-mode strength c_3 relative to the drag mode (a lower, flatter base pressure).
WAKE_MODE = 0.2


def body_relative(q_world_body: npt.ArrayLike, world_yz: npt.ArrayLike) -> FloatArray:
    """Body (y, z) components of a world vector lying in the world (y, up) plane, shape (T, 2).

    Args:
        q_world_body: body-to-world quaternions ``[x, y, z, w]``, shape (T, 4).
        world_yz: world (y, z) components [any unit], shape (T, 2); world x component is zero.
    """
    return body_relative_r(rotation_matrices(q_world_body), world_yz)


def body_relative_r(r_world_body: npt.ArrayLike, world_yz: npt.ArrayLike) -> FloatArray:
    """:func:`body_relative` from rotation matrices R_wb of shape (T, 3, 3)."""
    r = np.asarray(r_world_body, dtype=np.float64)  # columns are body axes in world
    w = np.asarray(world_yz, dtype=np.float64)
    # body = R^T world, world = (0, w_y, w_z)
    by = r[..., 1, 1] * w[..., 0] + r[..., 2, 1] * w[..., 1]
    bz = r[..., 1, 2] * w[..., 0] + r[..., 2, 2] * w[..., 1]
    return np.stack([by, bz], axis=-1)


def ring_coefficients(
    v_rel_yz: npt.ArrayLike,
    dv_rel_yz: npt.ArrayLike,
    radius_m: float,
    density_kg_m3: float,
    added_mass_ratio: float,
    wake_mode: float = WAKE_MODE,
    nu_m2_s: float = WATER_KINEMATIC_VISCOSITY_M2_S,
) -> FloatArray:
    """Dynamic field coefficients ``[a_1, a_2, a_3, b_1, b_2, b_3]`` [Pa], shape (T, 6).

    Args:
        v_rel_yz: body (y, z) hull velocity relative to the fluid, shape (T, 2) [m/s].
        dv_rel_yz: its rate, shape (T, 2) [m/s^2].
        radius_m: hull radius R [m].
        density_kg_m3: rho [kg/m^3].
        added_mass_ratio: m_a / m.
        wake_mode: c_3 (see module docstring).
        nu_m2_s: kinematic viscosity [m^2/s].
    """
    v = np.asarray(v_rel_yz, dtype=np.float64)
    c12 = pressure_coefficients(v, dv_rel_yz, radius_m, density_kg_m3, added_mass_ratio, nu_m2_s)
    vy, vz = v[..., 0], v[..., 1]
    speed2 = vy * vy + vz * vz
    kd = density_kg_m3 * drag_coefficient(reynolds(np.sqrt(speed2), 2 * radius_m, nu_m2_s)) / np.pi
    psi = np.arctan2(vy, vz)
    a3 = wake_mode * kd * speed2 * np.cos(3 * psi)
    b3 = wake_mode * kd * speed2 * np.sin(3 * psi)
    # pressure_coefficients order is [a_1, a_2, b_1, b_2]
    return np.stack([c12[..., 0], c12[..., 1], a3, c12[..., 2], c12[..., 3], b3], axis=-1)
