"""Simulated lateral line of the control study: hull-flow field -> noisy port readings -> force.

The hull moves in sway only, so the relative velocity in the ring plane is (v - U, 0). Each
ring's readings are the module port differences of the shared hull-flow model's field
(:meth:`pipeline.physics.hydro.HullFlow.coefficients` of the hull's setting: ``measured`` or
the corrected S(27) ``source``; :func:`pipeline.physics.fourier.port_differences`) at the
ring's own radius R_i (``radius_m``; a tapered hull, docs/manifest.md "Rings of different
radii": the field of a cylinder of radius R_i, at its KC = a_d / (f_d 2 R_i), as the example
campaign's rings, :func:`pipeline.sim.field.ring_flow_model`), plus
Gaussian noise of standard deviation ``noise_ratio * mean |dP|``
(the source: "random Gaussian noise ... with an amplitude equal to 10% and 30% of the average
magnitude of the pressure signals"). The measured force is the Fourier fit of S(23)
(the pseudo-inverse of :func:`pipeline.physics.fourier.fit`) turned into the sway force of each ring
(:func:`pipeline.physics.forces.ring_force`) and summed over the rings: the same code the
pipeline runs on tank data, so without noise it returns
:meth:`pipeline.sim.sway.SwayHull.hydrodynamic_force` up to the aliasing of the field's modes
above 3 into the 3-mode fit (none for ``source``, whose third mode b_3 the ring cannot see).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
import numpy.typing as npt

from pipeline.config import Ring
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import design_matrix, port_differences, pseudo_inverse
from pipeline.physics.hydro import HullFlow
from pipeline.sim.sway import OscillatingFlow, SwayHull

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SimulatedLateralLine:
    """The rings of the hull as the control study sees them.

    Attributes:
        hull: the 1-DOF hull (radius, density, added-mass ratio, viscosity).
        rings: ring geometry (module azimuths, port separation, segment length).
        n_modes: Fourier modes fitted per ring (3 for six modules, as on the vehicle).
    """

    hull: SwayHull
    rings: tuple[Ring, ...]
    n_modes: int = 3

    @cached_property
    def flows(self) -> tuple[HullFlow, ...]:
        """The hull-flow model at each ring: the hull's, or for a ring of its own radius R_i
        that of a cylinder of radius R_i in the same flow (KC scaled by R / R_i)."""
        h = self.hull
        out = []
        for r in self.rings:
            radius = r.radius_m if np.isfinite(r.radius_m) else h.radius_m
            if radius == h.radius_m:
                out.append(h.flow)
            else:
                kc = None if h.kc is None else h.kc * h.radius_m / radius
                out.append(replace(h, radius_m=radius, kc=kc).flow)
        return tuple(out)

    def readings(
        self, v_rel: npt.ArrayLike, dv_rel: npt.ArrayLike, du: npt.ArrayLike = 0.0
    ) -> FloatArray:
        """Noise-free module readings dP [Pa], shape (..., n_rings, K).

        Args:
            v_rel: sway velocity of the hull relative to the fluid v - U [m/s], shape (...).
            dv_rel: its rate d(v - U)/dt [m/s^2], shape (...).
            du: the flow's acceleration dU/dt [m/s^2] (the Froude-Krylov pressure), shape (...).
        """
        vr = np.asarray(v_rel, dtype=np.float64)
        dvr = np.asarray(dv_rel, dtype=np.float64)
        dur = np.asarray(du, dtype=np.float64) * np.ones_like(vr)
        zeros = np.zeros_like(vr)
        rel = np.stack([vr, zeros], axis=-1)
        drel = np.stack([dvr, zeros], axis=-1)
        acc = np.stack([dur, zeros], axis=-1)
        coef: dict[int, FloatArray] = {}  # rings on one flow model share its field
        per_ring = []
        for r, flow in zip(self.rings, self.flows, strict=True):
            if id(flow) not in coef:
                coef[id(flow)] = flow.coefficients(rel, drel, acc)  # the shared model's field
            per_ring.append(port_differences(coef[id(flow)], r.gamma, r.port_separation_rad))
        return np.stack(per_ring, axis=-2)

    @cached_property
    def _inverses(self) -> tuple[FloatArray, ...]:
        # S(23): the pseudo-inverse of each ring's A_F, computed once (what fit() applies)
        return tuple(
            pseudo_inverse(design_matrix(r.gamma, r.port_separation_rad, self.n_modes))[0]
            for r in self.rings
        )

    def fit_coefficients(self, dp: npt.ArrayLike) -> FloatArray:
        """Fourier coefficients [Pa] per ring, shape (..., n_rings, 2N), by S(23).

        The same pseudo-inverse as :func:`pipeline.physics.fourier.fit`, built once.
        """
        x = np.asarray(dp, dtype=np.float64)
        return np.stack([x[..., i, :] @ inv.T for i, inv in enumerate(self._inverses)], axis=-2)

    def force(self, dp: npt.ArrayLike) -> FloatArray:
        """Sway force [N] from readings dp of shape (..., n_rings, K): S(23) fit, ring_force."""
        c = self.fit_coefficients(dp)
        total = np.zeros(c.shape[:-2])
        for i, r in enumerate(self.rings):
            radius = r.radius_m if np.isfinite(r.radius_m) else self.hull.radius_m
            fy, _ = ring_force(c[..., i, :], radius, r.segment_length_m)
            total = total + fy
        return np.asarray(total, dtype=np.float64)

    def noisy_readings(
        self,
        v_rel: npt.ArrayLike,
        dv_rel: npt.ArrayLike,
        noise_std_pa: npt.ArrayLike = 0.0,
        xi: npt.ArrayLike | None = None,
        du: npt.ArrayLike = 0.0,
    ) -> FloatArray:
        """Readings [Pa] plus Gaussian noise ``noise_std_pa * xi``, shape (n, n_rings, K).

        Args:
            v_rel: v - U [m/s], shape (n,).
            dv_rel: d(v - U)/dt [m/s^2], shape (n,).
            noise_std_pa: noise standard deviation per cell [Pa], shape (n,) or scalar.
            xi: standard-normal draws of shape (n, n_rings, K) (None: no noise).
            du: dU/dt [m/s^2], shape (n,) or scalar.
        """
        dp = self.readings(v_rel, dv_rel, du)
        if xi is None:
            return dp
        std = np.asarray(noise_std_pa, dtype=np.float64)[..., None, None]
        return np.asarray(dp + std * np.asarray(xi), dtype=np.float64)

    def measure(
        self,
        v_rel: npt.ArrayLike,
        dv_rel: npt.ArrayLike,
        noise_std_pa: npt.ArrayLike = 0.0,
        xi: npt.ArrayLike | None = None,
        du: npt.ArrayLike = 0.0,
    ) -> FloatArray:
        """Measured sway force F_m [N] from :meth:`noisy_readings` (same arguments)."""
        return self.force(self.noisy_readings(v_rel, dv_rel, noise_std_pa, xi, du))


def held_hull_readings(
    line: SimulatedLateralLine, flow: OscillatingFlow, duration_s: float, rate_hz: float
) -> FloatArray:
    """Readings [Pa] of a hull held still (v = 0) in the flow, shape (T, n_rings, K).

    This is the disturbance's own pressure signal, independent of any controller: the
    reference for "the average magnitude of the pressure signals" that scales the noise.
    """
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    return line.readings(-flow.velocity(t), -flow.acceleration(t), flow.acceleration(t))


def mean_pressure_magnitude(readings: npt.ArrayLike) -> float:
    """Mean |dP| over samples, rings and modules [Pa]."""
    return float(np.mean(np.abs(np.asarray(readings, dtype=np.float64))))


def default_rings(
    names: Sequence[str] = ("ring1", "ring2"),
    segment_length_m: float = 0.56,
    port_separation_rad: float = np.pi / 3,
    n_modules: int = 6,
) -> tuple[Ring, ...]:
    """Rings of the example campaign's vehicle: six modules at pi/6 + k pi/3 (docs/synth.md)."""
    gamma = tuple(float(np.pi / 6 + k * 2 * np.pi / n_modules) for k in range(n_modules))
    return tuple(
        Ring(
            name=n,
            segment_length_m=segment_length_m,
            port_separation_rad=port_separation_rad,
            module_angles_rad=gamma,
            topic=f"/lateral_line/{n}",
        )
        for n in names
    )
