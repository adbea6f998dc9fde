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

The field's mean term a_0 (the pressure every module of the ring sees alike, which a
differential module cancels) is, per ring (:func:`ring_mean_pressure_pa`),

    a_0(t) = p_w(t) + (rho / 2) |W(t)|^2 c_0,      p_w = rho c U_w(t) / cos beta         (A2)

p_w the incident wave's pressure at the ring's axis (linear wave theory: a progressive
component's pressure is rho (omega / k) times its velocity along the propagation, and the
sway velocity U_w of the wave components is that velocity times cos beta, beta the angle
between the wave direction and the sway axis; the bound second harmonic travels at the
fundamental's phase speed c), W the flow relative to the hull and c_0 the ring mean of the
measured Cp(theta) (``hydrodynamics.toml`` [cp]; -1 in potential flow). The second term is the
hull-flow model's own (:func:`pipeline.physics.hydro.mean_dynamic_pressure`, which the
calibration's clock search also reads, (L6) of :mod:`pipeline.estimation.stirred_flow`). The
tank turbulence has no mean term.

The realistic campaign's absolute modules (``[imperfections]``, ``[atmosphere]`` of the data
file): a zero temperature coefficient per module (with the tank's warming), no play
hysteresis, the data sheet's noise, and one atmospheric tendency per campaign that every
module reads as a common zero drift (:func:`absolute_module_draws`,
:func:`atmospheric_tendency_pa_s`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.config import Vehicle
from pipeline.physics.hydro import mean_dynamic_pressure
from pipeline.sim.sensors import RingElectronics
from pipeline.sim.wavegen import PlateRun, TankGeometry, plate_flow, wave_speeds

FloatArray = npt.NDArray[np.float64]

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
        zero_tc_pa_per_k: sd of a module's zero temperature coefficient [Pa/K].
        loop_width_pa: pressure hysteresis loop width [Pa] (0: none).
        noise_log_sd: log-normal module-to-module spread of the noise [-].
        tendency_sd_pa_s: sd of the campaign's atmospheric pressure tendency [Pa/s].
    """

    counts_per_pa: float
    adc_bits: int
    rms_pa: float
    offset_sd_pa: float
    gain_sd: float
    atmosphere_pa: float
    surface_height_m: float
    hold_heights_m: tuple[float, ...]
    zero_tc_pa_per_k: float = 0.0
    loop_width_pa: float = 0.0
    noise_log_sd: float = 0.0
    tendency_sd_pa_s: float = 0.0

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
        zero_tc_pa_per_k=float(d["imperfections"]["zero_tc_pa_per_k"]),
        loop_width_pa=float(d["imperfections"]["loop_width_pa"]),
        noise_log_sd=float(d["imperfections"]["noise_log_sd"]),
        tendency_sd_pa_s=float(d["atmosphere"]["tendency_sd_pa_s"]),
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


def absolute_module_draws(
    sensor: AbsoluteSensor, rng: np.random.Generator, n_modules: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per module of a realistic absolute ring: loop width [Pa], white noise [counts] and zero
    temperature coefficient [Pa/K] (``[imperfections]`` of ``absolute_sensor.toml``)."""
    width = np.full(n_modules, sensor.loop_width_pa)
    spread = np.exp(rng.normal(0.0, 1.0, n_modules) * sensor.noise_log_sd)
    noise = sensor.rms_pa * sensor.counts_per_pa * spread
    tc = rng.normal(0.0, 1.0, n_modules) * sensor.zero_tc_pa_per_k
    return width, np.asarray(noise, dtype=np.float64), np.asarray(tc, dtype=np.float64)


def atmospheric_tendency_pa_s(sensor: AbsoluteSensor, rng: np.random.Generator) -> float:
    """The campaign's atmospheric pressure tendency [Pa/s]: N(0, ``tendency_sd_pa_s``)."""
    return float(rng.normal(0.0, sensor.tendency_sd_pa_s))


def ring_mean_pressure_pa(
    plate: PlateRun | None,
    tank: TankGeometry,
    x_ring_m: float,
    t_s: npt.ArrayLike,
    relative_flow_m_s: npt.ArrayLike,
    density_kg_m3: float,
) -> FloatArray:
    """a_0 (A2) of a ring at ``x_ring_m`` [m] at mocap times ``t_s`` (T,) [s] [Pa].

    ``relative_flow_m_s`` (T, 2): the flow relative to the hull W [m/s]. Without a running
    plate (calibrations) only the mean dynamic term.
    """
    a0 = mean_dynamic_pressure(relative_flow_m_s, density_kg_m3)
    if plate is None:
        return np.asarray(a0, dtype=np.float64)
    # the wave components of the ring's flow (no turbulence: no draw from the generator)
    wave = plate_flow(plate, tank, x_ring_m, np.random.default_rng(0), n_turbulence=0)
    c, _ = wave_speeds(plate.frequency_hz, tank.depth_m)
    u_w = wave.velocity(np.asarray(t_s, dtype=np.float64))[..., 0]
    return np.asarray(a0 + density_kg_m3 * c * u_w / math.cos(tank.incidence_rad), np.float64)
