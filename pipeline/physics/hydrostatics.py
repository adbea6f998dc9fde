"""Hydrostatic (static) pressure on a ring from the attitude: S(1) with the conventions fixed.

A port at azimuth gamma sits at body position (0, R sin gamma, R cos gamma); its depth along
gravity is R (g_y sin gamma + g_z cos gamma), so

    P_s(gamma) = P_0 + rho g R (g_y sin gamma + g_z cos gamma)                 [Pa]

i.e. a Fourier field with a_1 = rho g R g_z and b_1 = rho g R g_y, and a module reads

    dP_s,k = rho g R [g_y (sin(gamma_k + alpha/2) - sin(gamma_k - alpha/2))
                    + g_z (cos(gamma_k + alpha/2) - cos(gamma_k - alpha/2))].

S(1) as printed omits g and swaps the names of roll and pitch (docs/errata.md, item 1).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from pipeline.physics.fourier import port_differences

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
