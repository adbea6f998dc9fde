"""Absolute (one-port) modules for the ``llpipe synth --sensors absolute`` campaign.

The vehicle of the example campaign with MS5837-02BA-like modules (``pipeline/data/
absolute_sensor.toml``, values and sources there; docs/synth.md "Absolute-sensor campaign"). A
module reads its absolute pressure, atmosphere and head of its depth included:

    counts = offset + slope (P_s,k + P_dyn,k + h) + n,
    offset = slope P_ref + e_k,     P_ref = P_atm + rho g z_surface                (A1)

where P_s,k is the head (H1) of :mod:`pipeline.physics.hydrostatics` relative to world height
0, P_dyn,k = P(gamma_k) of the dynamic field (its a_0 included), e_k the factory offset error
and slope = counts_per_pa (1 + gain error). The calibration's offset is therefore ``offset``
itself: it absorbs P_ref.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any

import numpy as np

from pipeline.config import Vehicle
from pipeline.sim.sensors import RingElectronics

#: The synth's sensor kinds (``--sensors``).
SENSOR_KINDS = ("differential", "absolute")


@dataclass(frozen=True)
class AbsoluteSensor:
    """An absolute module type and its environment (``absolute_sensor.toml``).

    Attributes:
        counts_per_pa: nominal slope [counts/Pa].
        adc_bits: resolution of the published integer (its rails are 0 and 2**bits - 1).
        rms_pa: white noise of a reading [Pa].
        offset_sd_pa: module-to-module offset error [Pa].
        gain_sd: relative gain error [-].
        atmosphere_pa: atmospheric pressure [Pa].
        surface_height_m: height of the water surface in the mocap world [m].
        hold_heights_m: height offsets of the calibration holds from the station [m].
    """

    counts_per_pa: float
    adc_bits: int
    rms_pa: float
    offset_sd_pa: float
    gain_sd: float
    atmosphere_pa: float
    surface_height_m: float
    hold_heights_m: tuple[float, ...]

    def reference_pa(self, density_kg_m3: float, gravity_m_s2: float) -> float:
        """P_ref of (A1): the pressure at world height 0 [Pa]."""
        return self.atmosphere_pa + density_kg_m3 * gravity_m_s2 * self.surface_height_m


def load_absolute_sensor() -> AbsoluteSensor:
    """The module type of ``pipeline/data/absolute_sensor.toml``."""
    path = resources.files("pipeline").joinpath("data/absolute_sensor.toml")
    d: dict[str, Any] = tomllib.loads(path.read_text("utf-8"))
    return AbsoluteSensor(
        counts_per_pa=float(d["output"]["counts_per_pa"]),
        adc_bits=int(d["output"]["adc_bits"]),
        rms_pa=float(d["noise"]["rms_pa"]),
        offset_sd_pa=float(d["errors"]["offset_sd_pa"]),
        gain_sd=float(d["errors"]["gain_sd"]),
        atmosphere_pa=float(d["environment"]["atmosphere_pa"]),
        surface_height_m=float(d["environment"]["surface_height_m"]),
        hold_heights_m=tuple(float(x) for x in d["calibration"]["hold_heights_m"]),
    )


def absolute_vehicle(
    vehicle: Vehicle, sensor: AbsoluteSensor, ring_x_m: tuple[float, ...]
) -> Vehicle:
    """``vehicle`` with every ring made absolute (``ports = 1``) at its axial position."""
    rings = tuple(
        replace(r, ports=1, x_m=float(x), adc_bits=sensor.adc_bits)
        for r, x in zip(vehicle.rings, ring_x_m, strict=True)
    )
    return replace(vehicle, rings=rings)


def absolute_electronics(
    rng: np.random.Generator,
    n_modules: int,
    sensor: AbsoluteSensor,
    density_kg_m3: float,
    gravity_m_s2: float,
) -> RingElectronics:
    """Slopes and offsets (A1) of one ring of absolute modules."""
    slope = sensor.counts_per_pa * (1.0 + sensor.gain_sd * rng.normal(size=n_modules))
    p_ref = sensor.reference_pa(density_kg_m3, gravity_m_s2)
    offset = slope * p_ref + rng.normal(0.0, sensor.offset_sd_pa, n_modules) * slope
    return RingElectronics(
        tuple(float(round(s, 6)) for s in slope),
        tuple(float(round(o, 1)) for o in offset),
        sensor.rms_pa * sensor.counts_per_pa,
    )
