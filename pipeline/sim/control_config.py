"""Configuration of the closed-loop control study: reading and checking ``control_sim.toml``.

:func:`load_config` reads ``pipeline/data/control_sim.toml`` (or another file of that form,
docs/control-sim.md) into a :class:`ControlSimConfig`; the simulation over it is
:mod:`pipeline.sim.control_study`. The hull and rings are checked by the same code as a
campaign's (:class:`pipeline.config.Vehicle` for the mass rho pi R^2 L,
:func:`pipeline.config.read_ring` for each ring, including the duplicate-angle check); every
error names the file and the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

from pipeline.config import Ring, TableReader, Vehicle, read_ring
from pipeline.errors import ConfigError
from pipeline.physics.hydro import HYDRODYNAMICS, keulegan_carpenter
from pipeline.sim.sensing import SENSING_MODES, Sensing
from pipeline.sim.sway import OscillatingFlow, SwayHull
from pipeline.sim.wavegen import TankGeometry

#: g [m/s^2] of the vehicle record; the 1-DOF sway study has no hydrostatics, so it is unused.
STANDARD_GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class ControlSimConfig:
    """Every parameter of the study (``pipeline/data/control_sim.toml`` gives the reasons).

    Attributes:
        hull: the simulated hull (a tapered hull sways as the cylinder of its volume and
            length, :meth:`pipeline.sim.sway.SwayHull.from_vehicle`).
        rings: lateral-line rings, each with its radius (``radius_m``, default the hull's).
        n_modes: Fourier modes fitted per ring.
        flow: the oscillating background flow.
        rate_hz: control rate [Hz].
        bandwidth_rad_s: closed-loop natural frequency w_n = lambda [rad/s].
        damping_ratio: PD/PID damping zeta [-].
        integral_corner_ratio: PID integral corner / w_n [-].
        f_max_n: thruster saturation [N].
        switching_margin: k_s / peak unmodelled force [-].
        boundary_layer_m: epsilon / lambda [m].
        adaptation_bandwidth_rad_s: w_a [rad/s].
        noise_levels: noise / model-error levels [-].
        seeds: random seeds.
        duration_s: simulated time [s].
        initial_offset_m: initial position relative to the set point [m].
        metric_start_s: errors are averaged over t >= this [s].
        substeps: RK4 steps per control period in the fast path.
        quick_duration_s: duration of a ``--quick`` run [s].
        quick_seeds: seeds of a ``--quick`` run.
        sensing: what LLFF and the adaptive lateral line feed forward (``[sensing]``,
            :mod:`pipeline.sim.sensing`).
        vehicle: the campaign-style vehicle of the hull and rings (the estimator's).
    """

    hull: SwayHull
    rings: tuple[Ring, ...]
    n_modes: int
    flow: OscillatingFlow
    rate_hz: float
    bandwidth_rad_s: float
    damping_ratio: float
    integral_corner_ratio: float
    f_max_n: float
    switching_margin: float
    boundary_layer_m: float
    adaptation_bandwidth_rad_s: float
    noise_levels: tuple[float, ...]
    seeds: tuple[int, ...]
    duration_s: float
    initial_offset_m: float
    metric_start_s: float
    substeps: int
    quick_duration_s: float
    quick_seeds: int
    sensing: Sensing
    vehicle: Vehicle

    def quick(self) -> ControlSimConfig:
        """The same study, shorter and with fewer seeds (``--quick``)."""
        return replace(self, duration_s=self.quick_duration_s, seeds=self.seeds[: self.quick_seeds])

    @property
    def n_steps(self) -> int:
        """Control updates in the run."""
        return int(round(self.duration_s * self.rate_hz))


_TOP = {"vehicle", "lateral_line", "flow", "control", "study", "sensing"}
_SENSING = {"mode", "adc_noise_counts", "slope_rel_se", "offset_se_counts", "width_rel_se"}
_VEHICLE = {
    "radius_m",
    "length_m",
    "fluid_density_kg_m3",
    "kinematic_viscosity_m2_s",
    "added_mass_ratio",
    "hydrodynamics",
}
_CONTROL = {
    "rate_hz",
    "bandwidth_rad_s",
    "damping_ratio",
    "integral_corner_ratio",
    "f_max_n",
    "switching_margin",
    "boundary_layer_m",
    "adaptation_bandwidth_rad_s",
}
_STUDY = {
    "noise_levels",
    "seeds",
    "duration_s",
    "initial_offset_m",
    "metric_start_s",
    "substeps",
    "quick_duration_s",
    "quick_seeds",
}


def default_config_path() -> Path:
    """The packaged ``pipeline/data/control_sim.toml``."""
    return Path(str(resources.files("pipeline") / "data" / "control_sim.toml"))


def _rings(file: str, ll: TableReader) -> tuple[Ring, ...]:
    """The ``[[lateral_line.rings]]``, each checked as a campaign's ring is
    (:func:`pipeline.config.read_ring`)."""
    rings = tuple(
        read_ring(file, f"lateral_line.rings[{i}]", table, {})
        for i, table in enumerate(ll.tables("rings"))
    )
    if not rings:
        raise ll.fail("rings", "at least one ring is needed")
    for i, ring in enumerate(rings):
        if ring.absolute:
            raise ConfigError(
                f"{file}: lateral_line.rings[{i}].ports: the control study simulates "
                "differential modules only (ports = 2)"
            )
    return rings


def _flow(fl: TableReader) -> OscillatingFlow:
    """The study's flow: from the campaign's plate-to-hull transfer, or given explicitly.

    ``plate_amplitude_m`` A: a_d = G A 2 pi f_d with the example campaign's G
    (:class:`pipeline.sim.wavegen.TankGeometry`, inferred from the source's 18 N,
    :mod:`pipeline.sim.hydro_setup`): one source for the flow amplitude of the campaign and
    the study. ``amplitude_m_s``: a_d itself (another set-up). Exactly one of the two.
    """
    f_d = fl.number("frequency_hz", positive=True)
    if fl.has("plate_amplitude_m") == fl.has("amplitude_m_s"):
        raise fl.fail("plate_amplitude_m", "give exactly one of plate_amplitude_m, amplitude_m_s")
    if fl.has("amplitude_m_s"):
        return OscillatingFlow(fl.number("amplitude_m_s", positive=True), f_d)
    a_plate = fl.number("plate_amplitude_m", positive=True)
    return OscillatingFlow(TankGeometry().transfer * a_plate * 2 * math.pi * f_d, f_d)


def _hull(
    veh: TableReader, rings: tuple[Ring, ...], flow: OscillatingFlow
) -> tuple[SwayHull, Vehicle]:
    """The simulated hull of ``[vehicle]`` and its vehicle record: its mass is a campaign
    vehicle's, rho V (:attr:`pipeline.config.Vehicle.mass_kg`, neutrally buoyant; V = pi R^2 L,
    or sum pi R_i^2 l_i for rings of their own radii covering the hull), its radius that of
    :meth:`SwayHull.from_vehicle` (R, or R_eq = sqrt(V / (pi L)) for a tapered hull), its KC
    number that of ``flow`` on that diameter."""
    hydro = veh.string("hydrodynamics", HYDRODYNAMICS[0])
    if hydro not in HYDRODYNAMICS:
        raise veh.fail(
            "hydrodynamics", f"expected one of {', '.join(HYDRODYNAMICS)}, got {hydro!r}"
        )
    vehicle = Vehicle(
        radius_m=veh.number("radius_m", positive=True),
        length_m=veh.number("length_m", positive=True),
        fluid_density_kg_m3=veh.number("fluid_density_kg_m3", positive=True),
        gravity_m_s2=STANDARD_GRAVITY_M_S2,
        adc_bits=12,
        world_up=(0.0, 0.0, 1.0),
        body_in_rigid_body=(0.0, 0.0, 0.0, 1.0),
        rings=rings,
    )
    shape = SwayHull.from_vehicle(vehicle)  # R_eq of a tapered hull
    hull = SwayHull(
        mass_kg=vehicle.mass_kg,
        added_mass_ratio=veh.number("added_mass_ratio", positive=True),
        radius_m=shape.radius_m,
        length_m=vehicle.length_m,
        density_kg_m3=vehicle.fluid_density_kg_m3,
        nu_m2_s=veh.number("kinematic_viscosity_m2_s", positive=True),
        hydrodynamics=hydro,
        kc=keulegan_carpenter(flow.amplitude_m_s, flow.frequency_hz, shape.diameter_m),
    )
    return hull, vehicle


def _sensing(se: TableReader) -> Sensing:
    """``[sensing]``: the mode and the calibration's standard errors; the sensor itself is the
    example campaign's (:meth:`Sensing.tank`). Absent: ideal sensing."""
    mode = se.string("mode", SENSING_MODES[0])
    if mode not in SENSING_MODES:
        raise se.fail("mode", f"expected one of {', '.join(SENSING_MODES)}, got {mode!r}")
    values = {}
    for key in ("adc_noise_counts", "slope_rel_se", "offset_se_counts", "width_rel_se"):
        values[key] = se.number(key, 0.0)
        if values[key] < 0:
            raise se.fail(key, f"must be non-negative, got {values[key]}")
    return Sensing.tank(mode, **values)


def load_config(path: str | Path | None = None) -> ControlSimConfig:
    """Load and validate a study configuration; :class:`ConfigError` names the file and key."""
    p = Path(path) if path is not None else default_config_path()
    file = p.name
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as err:
        raise ConfigError(f"{p}: cannot read: {err.strerror}") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{p}: not valid TOML: {err}") from err
    top = TableReader(file, "", data, _TOP)
    veh = TableReader(file, "vehicle", top.raw("vehicle"), _VEHICLE)
    ll = TableReader(file, "lateral_line", top.raw("lateral_line"), {"n_modes", "rings"})
    fl = TableReader(
        file, "flow", top.raw("flow"), {"amplitude_m_s", "plate_amplitude_m", "frequency_hz"}
    )
    ct = TableReader(file, "control", top.raw("control"), _CONTROL)
    st = TableReader(file, "study", top.raw("study"), _STUDY)
    se = TableReader(file, "sensing", top.raw("sensing") if top.has("sensing") else {}, _SENSING)
    rings = _rings(file, ll)
    n_modes = ll.integer("n_modes", lo=1)
    for i, ring in enumerate(rings):
        if ring.n_modules < 2 * n_modes:
            raise ConfigError(
                f"{file}: lateral_line.rings[{i}].module_angles_rad: {ring.n_modules} modules "
                f"cannot fit {n_modes} modes (need {2 * n_modes})"
            )
    flow = _flow(fl)
    hull, vehicle = _hull(veh, rings, flow)
    noise = st.numbers("noise_levels")
    if not noise or any(x < 0 for x in noise):
        raise st.fail("noise_levels", "expected non-negative levels")
    seeds_raw = st.raw("seeds")
    if (
        not isinstance(seeds_raw, list)
        or not seeds_raw
        or any(isinstance(s, bool) or not isinstance(s, int) or s < 0 for s in seeds_raw)
    ):
        raise st.fail("seeds", f"expected a list of non-negative integers, got {seeds_raw!r}")
    cfg = ControlSimConfig(
        hull=hull,
        rings=vehicle.rings,
        n_modes=n_modes,
        flow=flow,
        rate_hz=ct.number("rate_hz", positive=True),
        bandwidth_rad_s=ct.number("bandwidth_rad_s", positive=True),
        damping_ratio=ct.number("damping_ratio", positive=True),
        integral_corner_ratio=ct.number("integral_corner_ratio"),
        f_max_n=ct.number("f_max_n", positive=True),
        switching_margin=ct.number("switching_margin", positive=True),
        boundary_layer_m=ct.number("boundary_layer_m", positive=True),
        adaptation_bandwidth_rad_s=ct.number("adaptation_bandwidth_rad_s", positive=True),
        noise_levels=noise,
        seeds=tuple(int(s) for s in seeds_raw),
        duration_s=st.number("duration_s", positive=True),
        initial_offset_m=st.number("initial_offset_m"),
        metric_start_s=st.number("metric_start_s"),
        substeps=st.integer("substeps", lo=1),
        quick_duration_s=st.number("quick_duration_s", positive=True),
        quick_seeds=st.integer("quick_seeds", lo=1),
        sensing=_sensing(se),
        vehicle=vehicle,
    )
    if cfg.integral_corner_ratio < 0:
        raise ct.fail("integral_corner_ratio", "must be non-negative")
    if cfg.metric_start_s >= cfg.duration_s:
        raise st.fail("metric_start_s", "must be below duration_s")
    return cfg
