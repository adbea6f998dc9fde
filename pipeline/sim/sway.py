"""1-DOF sway dynamics of the hull in a uniform, time-varying background flow (S(24), corrected).

The hydrodynamic force on the whole hull is the integral of the shared hull-flow model's surface
pressure (:class:`pipeline.physics.hydro.HullFlow` with strip length L):

    F_H = f_k rho V dU/dt - m_a (dv/dt - dU/dt) + F_drag(v - U) + F_lift(v - U)

and with m dv/dt = F_H + F_c (the form used by S(37)) this is

    (m + m_a) dv/dt = (f_k rho V + m_a) dU/dt + F_drag(v - U) + F_c

(in pure sway the lift, across the relative flow, has no sway component). With the
``measured`` hydrodynamics f_k = 1 (the Froude-Krylov force of the ambient pressure gradient,
missing from S(24), S(26) and S(29a,b): docs/errata.md item 8), m_a = C_a rho V with C_a from
C_m(KC) - 1 (or the potential-flow 1) and C_d(KC) with the end effect; with ``source``, S(24)
as the source writes it (corrected drag, m_a = ``added_mass_ratio`` m, f_k = 0). Everything is
vectorised: ``v``, ``U``, ``F_c`` may be arrays (one entry per simulated cell).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from pipeline.config import Vehicle
from pipeline.physics.flow import WATER_KINEMATIC_VISCOSITY_M2_S
from pipeline.physics.hydro import SOURCE, HullFlow

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SwayHull:
    """The hull as a 1-DOF body in sway.

    Attributes:
        mass_kg: rigid-body mass m [kg] (neutrally buoyant: rho V).
        added_mass_ratio: m_a / m of the ``source`` setting (0.1, S(24)); the ``measured``
            setting takes C_a from its data (C_m(KC) - 1, or the potential-flow 1).
        radius_m: hull radius R [m].
        length_m: hull length L [m].
        density_kg_m3: fluid density rho [kg/m^3].
        nu_m2_s: kinematic viscosity [m^2/s].
        hydrodynamics: ``"source"`` or ``"measured"`` (:mod:`pipeline.physics.hydro`).
        kc: Keulegan-Carpenter number of the disturbance for ``measured`` (None: steady).
    """

    mass_kg: float
    added_mass_ratio: float
    radius_m: float
    length_m: float
    density_kg_m3: float
    nu_m2_s: float = WATER_KINEMATIC_VISCOSITY_M2_S
    hydrodynamics: str = SOURCE
    kc: float | None = None

    @classmethod
    def from_vehicle(
        cls,
        vehicle: Vehicle,
        added_mass_ratio: float = 0.1,
        hydrodynamics: str = SOURCE,
        kc: float | None = None,
    ) -> SwayHull:
        """The neutrally buoyant hull of a campaign's vehicle.

        A tapered hull (rings of different radii) sways as the cylinder of its volume and length,
        R_eq = sqrt(V / (pi L)) (docs/manifest.md "Rings of different radii").
        """
        radius = vehicle.radius_m
        if vehicle.tapered:
            radius = math.sqrt(vehicle.volume_m3 / (math.pi * vehicle.length_m))
        return cls(
            mass_kg=vehicle.mass_kg,
            added_mass_ratio=added_mass_ratio,
            radius_m=radius,
            length_m=vehicle.length_m,
            density_kg_m3=vehicle.fluid_density_kg_m3,
            hydrodynamics=hydrodynamics,
            kc=kc,
        )

    @cached_property
    def flow(self) -> HullFlow:
        """The hull-flow model of this hull (whole hull as one strip)."""
        return HullFlow.build(
            self.hydrodynamics,
            self.radius_m,
            self.length_m,
            self.density_kg_m3,
            kc=self.kc,
            nu_m2_s=self.nu_m2_s,
            added_mass_coefficient=self.added_mass_ratio if self.hydrodynamics == SOURCE else None,
        )

    @property
    def added_mass_kg(self) -> float:
        """m_a [kg]."""
        return float(self.flow.added_mass_coefficient * self.flow.displaced_mass_kg())

    @property
    def flow_inertia_kg(self) -> float:
        """f_k rho V + m_a [kg]: the coefficient of dU/dt on a held hull."""
        return float(self.flow.froude_krylov * self.flow.displaced_mass_kg() + self.added_mass_kg)

    @property
    def diameter_m(self) -> float:
        """D = 2 R [m]."""
        return 2.0 * self.radius_m

    def drag(self, v_rel: npt.ArrayLike) -> FloatArray:
        """Drag on the whole hull [N] at relative sway velocity v - U [m/s]."""
        v = np.asarray(v_rel, dtype=np.float64)
        plane = np.stack([v, np.zeros_like(v)], axis=-1)
        return np.asarray(self.flow.velocity_force(plane, self.length_m)[..., 0], np.float64)

    def acceleration(
        self, v: npt.ArrayLike, u: npt.ArrayLike, du: npt.ArrayLike, f_c: npt.ArrayLike
    ) -> FloatArray:
        """dv/dt [m/s^2] from hull velocity v, flow U, flow acceleration dU/dt and control F_c."""
        v = np.asarray(v, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        total = self.flow_inertia_kg * np.asarray(du) + self.drag(v - u) + np.asarray(f_c)
        return np.asarray(total / (self.mass_kg + self.added_mass_kg), dtype=np.float64)

    def hydrodynamic_force(
        self, v: npt.ArrayLike, u: npt.ArrayLike, dv: npt.ArrayLike, du: npt.ArrayLike
    ) -> FloatArray:
        """F_H = f_k rho V dU - m_a (dv - dU) + drag(v - U) [N]: an ideal lateral line."""
        v = np.asarray(v, dtype=np.float64)
        du = np.asarray(du, dtype=np.float64)
        rel_acc = np.asarray(dv, dtype=np.float64) - du
        fk = self.flow.froude_krylov * self.flow.displaced_mass_kg() * du
        out = fk - self.added_mass_kg * rel_acc + self.drag(v - np.asarray(u))
        return np.asarray(out, dtype=np.float64)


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
