"""1-DOF sway dynamics of the hull in a uniform, time-varying background flow (S(24), corrected).

The hydrodynamic force on the whole hull is the integral of the corrected S(27) surface
pressure (:func:`pipeline.physics.flow.hydrodynamic_force` with segment length L):

    F_H = -m_a (dv/dt - dU/dt) - (rho/2) C_d(Re) D L |v - U| (v - U)

and with m dv/dt = F_H + F_c (the form used by S(37)) this is

    (m + m_a) dv/dt = m_a dU/dt - (rho/2) C_d(Re) D L |v - U| (v - U) + F_c,

S(24) with the drag corrected (projected area and the sign of v_rel, docs/errata.md item 3) and
the added-mass term m_a dU/dt of a uniform accelerating flow that the text adds. Everything
is vectorised: ``v``, ``U``, ``F_c`` may be arrays (one entry per simulated cell).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.config import Vehicle
from pipeline.physics.flow import WATER_KINEMATIC_VISCOSITY_M2_S, drag_force

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SwayHull:
    """The hull as a 1-DOF body in sway.

    Attributes:
        mass_kg: rigid-body mass m [kg] (neutrally buoyant: rho V).
        added_mass_ratio: m_a / m (0.1 in the source, S(24)).
        radius_m: hull radius R [m].
        length_m: hull length L [m].
        density_kg_m3: fluid density rho [kg/m^3].
        nu_m2_s: kinematic viscosity [m^2/s].
    """

    mass_kg: float
    added_mass_ratio: float
    radius_m: float
    length_m: float
    density_kg_m3: float
    nu_m2_s: float = WATER_KINEMATIC_VISCOSITY_M2_S

    @classmethod
    def from_vehicle(cls, vehicle: Vehicle, added_mass_ratio: float = 0.1) -> SwayHull:
        """The neutrally buoyant hull of a campaign's vehicle."""
        return cls(
            mass_kg=vehicle.mass_kg,
            added_mass_ratio=added_mass_ratio,
            radius_m=vehicle.radius_m,
            length_m=vehicle.length_m,
            density_kg_m3=vehicle.fluid_density_kg_m3,
        )

    @property
    def added_mass_kg(self) -> float:
        """m_a [kg]."""
        return self.added_mass_ratio * self.mass_kg

    @property
    def diameter_m(self) -> float:
        """D = 2 R [m]."""
        return 2.0 * self.radius_m

    def drag(self, v_rel: npt.ArrayLike) -> FloatArray:
        """Drag on the whole hull [N] at relative velocity v - U [m/s]."""
        return drag_force(v_rel, self.density_kg_m3, self.diameter_m, self.length_m, self.nu_m2_s)

    def acceleration(
        self, v: npt.ArrayLike, u: npt.ArrayLike, du: npt.ArrayLike, f_c: npt.ArrayLike
    ) -> FloatArray:
        """dv/dt [m/s^2] from hull velocity v, flow U, flow acceleration dU/dt and control F_c."""
        v = np.asarray(v, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        ma = self.added_mass_kg
        total = ma * np.asarray(du) + self.drag(v - u) + np.asarray(f_c)
        return np.asarray(total / (self.mass_kg + ma), dtype=np.float64)

    def hydrodynamic_force(
        self, v: npt.ArrayLike, u: npt.ArrayLike, dv: npt.ArrayLike, du: npt.ArrayLike
    ) -> FloatArray:
        """F_H = -m_a (dv - dU) + drag(v - U) [N]: what an ideal lateral line measures."""
        v = np.asarray(v, dtype=np.float64)
        rel_acc = np.asarray(dv, dtype=np.float64) - np.asarray(du, dtype=np.float64)
        return -self.added_mass_kg * rel_acc + self.drag(v - np.asarray(u))


@dataclass(frozen=True)
class OscillatingFlow:
    """Uniform oscillating background flow U(t) = a_d sin(2 pi f_d t) (S(24) text).

    Attributes:
        amplitude_m_s: peak flow velocity a_d [m/s].
        frequency_hz: oscillation frequency f_d [Hz].
    """

    amplitude_m_s: float
    frequency_hz: float

    @property
    def omega_rad_s(self) -> float:
        """Angular frequency 2 pi f_d [rad/s]."""
        return 2.0 * np.pi * self.frequency_hz

    def velocity(self, t_s: npt.ArrayLike) -> FloatArray:
        """U(t) [m/s] at times ``t_s`` [s]."""
        t = np.asarray(t_s, dtype=np.float64)
        return np.asarray(self.amplitude_m_s * np.sin(self.omega_rad_s * t), dtype=np.float64)

    def acceleration(self, t_s: npt.ArrayLike) -> FloatArray:
        """dU/dt [m/s^2] at times ``t_s`` [s]."""
        t = np.asarray(t_s, dtype=np.float64)
        w = self.omega_rad_s
        return np.asarray(self.amplitude_m_s * w * np.cos(w * t), dtype=np.float64)
