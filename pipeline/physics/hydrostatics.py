"""Hydrostatic (static) pressure on a ring from the attitude (and depth): S(1), conventions fixed.

Differential modules. A port at azimuth gamma sits at body position (0, R sin gamma,
R cos gamma); its depth along gravity is R (g_y sin gamma + g_z cos gamma), so

    P_s(gamma) = P_0 + rho g R (g_y sin gamma + g_z cos gamma)                 [Pa]

i.e. a Fourier field with a_1 = rho g R g_z and b_1 = rho g R g_y, and a module reads

    dP_s,k = rho g R [g_y (sin(gamma_k + alpha/2) - sin(gamma_k - alpha/2))
                    + g_z (cos(gamma_k + alpha/2) - cos(gamma_k - alpha/2))].

S(1) as printed omits g and swaps the names of roll and pitch (docs/errata.md, item 1).

Absolute modules (docs/calibration.md "Absolute sensors"). Module k of a ring at axial position
x_r sits at body position r_k = (x_r, R sin gamma_k, R cos gamma_k) from the mocap reference
point p (world frame). Its height is (p + R_wb r_k) . up, and since g_b = R_wb^T (-up),

    P_s,k = P_ref + rho g (-p . up + g_b . r_k)                                    [Pa]   (H1)

where P_ref is the pressure at world height 0 (the atmosphere plus the water above the mocap
origin): unknown, constant, absorbed by each module's calibration offset. :func:`static_head`
returns (H1) without P_ref; its azimuthal part is the differential field above, its mean part
a_0 = rho g (-p . up + g_x x_r) is what differential modules cancel.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from pipeline.physics.fourier import port_differences

if TYPE_CHECKING:
    from pipeline.config import Ring, Vehicle

FloatArray = npt.NDArray[np.float64]


def static_coefficients(
    g_b: npt.ArrayLike, density_kg_m3: float, gravity_m_s2: float, radius_m: float
) -> FloatArray:
    """First-mode coefficients ``[a_1, b_1]`` [Pa] of the static field, shape (..., 2)."""
    g = np.asarray(g_b, dtype=np.float64)
    k = density_kg_m3 * gravity_m_s2 * radius_m
    return np.stack([k * g[..., 2], k * g[..., 1]], axis=-1)


def static_dp(
    g_b: npt.ArrayLike,
    gamma: npt.ArrayLike,
    alpha: float,
    density_kg_m3: float,
    gravity_m_s2: float,
    radius_m: float,
) -> FloatArray:
    """Static pressure difference per module [Pa], shape (T, K), from g_b of shape (T, 3)."""
    return port_differences(
        static_coefficients(g_b, density_kg_m3, gravity_m_s2, radius_m), gamma, alpha
    )


def module_positions(
    gamma: npt.ArrayLike,
    radius_m: float,
    x_m: float,
    offset_m: Sequence[float] = (0.0, 0.0, 0.0),
) -> FloatArray:
    """Body positions r_k = (x_r, R sin gamma_k, R cos gamma_k) - m of a ring's modules from
    the mocap reference point [m], (K, 3); ``offset_m`` = m, the reference point's position
    from the hull axis (``vehicle.mocap_offset_m``; 0: the point is on the axis)."""
    g = np.asarray(gamma, dtype=np.float64)
    r = np.stack([np.full_like(g, x_m), radius_m * np.sin(g), radius_m * np.cos(g)], axis=-1)
    out: FloatArray = r - np.asarray(offset_m, dtype=np.float64)
    return out


def height_m(position_m: npt.ArrayLike, world_up: npt.ArrayLike) -> FloatArray:
    """Height p . up of mocap positions (..., 3) along the world's unit up axis [m]."""
    return np.asarray(position_m, dtype=np.float64) @ np.asarray(world_up, dtype=np.float64)


def static_head(
    g_b: npt.ArrayLike,
    height: npt.ArrayLike,
    gamma: npt.ArrayLike,
    x_m: float,
    density_kg_m3: float,
    gravity_m_s2: float,
    radius_m: float,
    offset_m: Sequence[float] = (0.0, 0.0, 0.0),
) -> FloatArray:
    """Hydrostatic pressure of absolute modules relative to P_ref, (H1) [Pa], shape (T, K).

    Args:
        g_b: gravity direction in the body frame, shape (T, 3).
        height: height of the mocap reference point p . up, shape (T,) [m].
        gamma: module azimuths [rad], shape (K,).
        x_m: ring's axial position along body +x from the reference point [m].
        density_kg_m3, gravity_m_s2: rho, g.
        radius_m: hull radius at the ring [m].
        offset_m: the reference point's body position from the hull axis [m]
            (:func:`module_positions`).
    """
    r = module_positions(gamma, radius_m, x_m, offset_m)  # (K, 3)
    depth = -np.asarray(height, dtype=np.float64)[..., None] + np.asarray(g_b, np.float64) @ r.T
    out: FloatArray = density_kg_m3 * gravity_m_s2 * depth
    return out


def static_reading(
    g_b: npt.ArrayLike,
    height: npt.ArrayLike | None,
    gamma: npt.ArrayLike,
    alpha: float,
    density_kg_m3: float,
    gravity_m_s2: float,
    radius_m: float,
    absolute: bool = False,
    x_m: float = 0.0,
    offset_m: Sequence[float] = (0.0, 0.0, 0.0),
) -> FloatArray:
    """What a ring's modules read of the hydrostatic field [Pa], shape (T, K).

    Differential modules: :func:`static_dp` (``height`` unused). Absolute modules:
    :func:`static_head`, which needs ``height`` (p . up [m], shape (T,)).
    """
    if not absolute:
        return static_dp(g_b, gamma, alpha, density_kg_m3, gravity_m_s2, radius_m)
    if height is None:
        raise ValueError("absolute modules need the reference point's height")
    return static_head(g_b, height, gamma, x_m, density_kg_m3, gravity_m_s2, radius_m, offset_m)


def ring_static_reading(
    g_b: npt.ArrayLike, height: npt.ArrayLike | None, ring: Ring, vehicle: Vehicle
) -> FloatArray:
    """:func:`static_reading` of one manifest ring [Pa], shape (T, K): the ring's module
    angles, port separation, radius, kind (absolute: (H1), needs ``height`` [m]) and axial
    position, and the vehicle's fluid density, gravity and mocap offset."""
    return static_reading(
        g_b,
        height,
        ring.gamma,
        ring.port_separation_rad,
        vehicle.fluid_density_kg_m3,
        vehicle.gravity_m_s2,
        ring.radius_m,
        ring.absolute,
        ring.x_m,
        vehicle.mocap_offset_m,
    )
