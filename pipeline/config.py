"""Campaign manifest (``campaign.toml``) and vehicle geometry: frozen, validated, documented.

The manifest is described key by key in ``docs/manifest.md``. Loading
is strict: an unknown key is rejected with a "did you mean" suggestion, a missing or mistyped key
names the file and the key path (``campaign.toml: vehicle.rings[1].module_angles_rad: ...``;
list indices are 0-based), every log path must exist inside the raw folder, and every name
that reaches an output path follows the one rule of :mod:`pipeline.names`.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # numpy only where an array is asked for: make's rule generator reads the
    # manifest without it (pipeline/makerules.py)
    import numpy as np
    import numpy.typing as npt

    FloatArray = npt.NDArray[np.float64]

from pipeline.errors import ConfigError
from pipeline.names import check_campaign as check_names

#: Default topic names (docs/ingest.md); ring topics default to ``/lateral_line/<ring name>``.
DEFAULT_TOPICS = {
    "pose": "/mocap/pose",
    "plate": "/wave_generator/plate",
    "controller": "/controller/state",
    "events": "/events",
}

#: Units a ring's values may come in (``[topics.fields.rings.<ring>] unit``) -> pascals per
#: unit; ``counts`` (ADC codes, the default) has no fixed scale (docs/manifest.md).
UNITS_PA: dict[str, float | None] = {
    "counts": None,
    "Pa": 1.0,
    "hPa": 100.0,
    "mbar": 100.0,
    "kPa": 1000.0,
}
#: Largest component of ``vehicle.mocap_offset_m`` accepted [m] (a marker tree on a hull).
MAX_MOCAP_OFFSET_M = 10.0
#: How a message's sample time is found (besides a field path): docs/manifest.md.
STAMP_WORDS = ("auto", "header", "log")


@dataclass(frozen=True)
class RingFields:
    """Where a ring's values are in its messages (``[topics.fields.rings.<ring>]``).

    Attributes:
        values: field path of the module values (an array in module order, or one value per
            message with ``module_topics``); None: the default layout of docs/ingest.md
            (``counts`` with a parallel ``valid``).
        valid: field path of the validity flag(s) (false = no value); None: none (with a
            custom ``values``) or the default ``valid``.
        stamp: ``auto`` (the message's ``timestamp`` / ``header.stamp``, else the log time),
            ``header`` (``header.stamp``), ``log`` (the MCAP log time) or a field path.
        unit: ``counts`` (ADC codes) or a pressure unit of :data:`UNITS_PA`.
        module_topics: one topic per module in module order (empty: one topic per ring).
    """

    values: str | None = None
    valid: str | None = None
    stamp: str = "auto"
    unit: str = "counts"
    module_topics: tuple[str, ...] = ()

    @property
    def is_default(self) -> bool:
        """True when the messages use the default layout and time rule."""
        return self.values is None and self.valid is None and self.stamp == "auto"

    @property
    def pa_per_unit(self) -> float | None:
        """Pascals per unit of the values (None for counts)."""
        return UNITS_PA[self.unit]


@dataclass(frozen=True)
class PoseFields:
    """Where the pose is in its messages (``[topics.fields.pose]``); None = the default.

    Attributes:
        position: field path of the position (a struct with ``x``, ``y``, ``z``) [m].
        orientation: field path of the quaternion (``x``, ``y``, ``z``, ``w``).
        frame_id: field path of the frame name.
        stamp: as :attr:`RingFields.stamp`.
    """

    position: str | None = None
    orientation: str | None = None
    frame_id: str | None = None
    stamp: str = "auto"

    @property
    def is_default(self) -> bool:
        """True when nothing is configured."""
        return self == PoseFields()


#: the keys of ``[topics.fields.plate]``, ``.controller`` and ``.events`` (besides ``stamp``):
#: manifest key -> the ingest column it fills (docs/ingest.md "Field mapping"), and whether
#: that column is a number (else a string)
STREAM_FIELD_KEYS: dict[str, dict[str, tuple[str, bool]]] = {
    "plate": {"position": ("position_m", True)},
    "controller": {
        "mode": ("mode", False),
        "setpoint": ("setpoint_y_m", True),
        "command": ("command_force_n", True),
    },
    "events": {"label": ("label", False)},
}


@dataclass(frozen=True)
class StreamFields:
    """Where the plate's, the controller's or the events' values are in their messages
    (``[topics.fields.plate]``, ``.controller``, ``.events``; docs/manifest.md).

    Attributes:
        paths: (ingest column, field path) of every value given; a column not given keeps the
            default layout's field (docs/ingest.md "Field mapping").
        stamp: as :attr:`RingFields.stamp`.
    """

    paths: tuple[tuple[str, str], ...] = ()
    stamp: str = "auto"

    @property
    def is_default(self) -> bool:
        """True when nothing is configured."""
        return self == StreamFields()


@dataclass(frozen=True)
class Ring:
    """One ring of pressure modules around the hull.

    Attributes:
        name: ring name, used in topic and column names.
        segment_length_m: length l of the hull segment the ring stands for [m].
        port_separation_rad: angular separation alpha of a module's two ports [rad], in (0, pi)
            (unused by absolute modules, ``ports = 1``).
        module_angles_rad: azimuth gamma_k of each module [rad], from body +z (down) towards
            body +y (starboard), in manifest (= log) order.
        topic: MCAP topic of this ring's samples.
        fields: where the values are in its messages and their unit
            (``[topics.fields.rings.<name>]``).
        radius_m: hull radius R_i at this ring [m]; NaN until a :class:`Vehicle` resolves it to
            ``vehicle.radius_m`` (a ring of a vehicle always has a finite radius).
        ports: 2 for differential modules (read P(gamma_k + alpha/2) - P(gamma_k - alpha/2)),
            1 for absolute modules (read P(gamma_k), hydrostatic head included;
            docs/calibration.md "Absolute sensors").
        x_m: axial position of the ring along body +x from the mocap reference point [m]
            (sets an absolute module's depth under pitch).
        adc_bits: ADC resolution of this ring's modules; 0 until a :class:`Vehicle` resolves it
            to ``vehicle.adc_bits``.
        clock_offset_s: this ring's pressure stamp minus the mocap stamp of one instant [s],
            for rings on their own electronics (None: ``processing.clock_offset_s`` or the
            calibration's estimate, as for every ring).
        read_stagger_s: per module, how long after the ring's stamp it is read [s] (empty:
            every module at the stamp).
    """

    name: str
    segment_length_m: float
    port_separation_rad: float
    module_angles_rad: tuple[float, ...]
    topic: str
    fields: RingFields = RingFields()

    @property
    def unit(self) -> str:
        """Unit of the logged values: ``counts`` or a pressure unit (docs/manifest.md)."""
        return self.fields.unit

    @property
    def in_counts(self) -> bool:
        """True for ADC codes (rails and ``adc_bits`` apply), False for pressure units."""
        return self.fields.unit == "counts"

    radius_m: float = math.nan
    ports: int = 2
    x_m: float = 0.0
    adc_bits: int = 0
    clock_offset_s: float | None = None
    read_stagger_s: tuple[float, ...] = ()

    @property
    def absolute(self) -> bool:
        """True for a ring of absolute (one-port) modules."""
        return self.ports == 1

    @property
    def n_modules(self) -> int:
        """Number of modules K on the ring."""
        return len(self.module_angles_rad)

    @property
    def gamma(self) -> FloatArray:
        """Module azimuths as an array of shape (K,) [rad]."""
        import numpy as np

        return np.asarray(self.module_angles_rad, dtype=np.float64)


@dataclass(frozen=True)
class Vehicle:
    """Hull geometry, fluid and sensor electronics.

    Attributes:
        radius_m: hull radius R [m]; the default of every ring's ``radius_m``.
        length_m: hull length L [m]; the displaced volume is :attr:`volume_m3`.
        fluid_density_kg_m3: rho [kg/m^3].
        gravity_m_s2: g [m/s^2].
        adc_bits: ADC resolution; codes run 0 .. 2**adc_bits - 1.
        world_up: unit up vector of the mocap world frame; gravity points along -world_up.
        body_in_rigid_body: quaternion [x, y, z, w] of the FRD body frame in the tracked rigid
            body's frame (R_wb = R_w,rb R_rb,b); identity when the rigid body is defined FRD.
        rings: the sensor rings, in manifest order; a ring without its own ``radius_m`` or
            ``adc_bits`` gets the vehicle's here.
        mocap_offset_m: position of the mocap reference point in the body frame (FRD) from the
            point of the hull axis the rings' ``x_m`` count from [m]: a module sits at
            r_k = (x_r, R sin gamma_k, R cos gamma_k) - mocap_offset_m from the reference
            point (sets an absolute module's depth; docs/manifest.md).
    """

    radius_m: float
    length_m: float
    fluid_density_kg_m3: float
    gravity_m_s2: float
    adc_bits: int
    world_up: tuple[float, float, float]
    body_in_rigid_body: tuple[float, float, float, float]
    rings: tuple[Ring, ...]
    mocap_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        resolved = tuple(
            replace(
                r,
                radius_m=self.radius_m if math.isnan(r.radius_m) else r.radius_m,
                adc_bits=r.adc_bits or self.adc_bits,
            )
            for r in self.rings
        )
        object.__setattr__(self, "rings", resolved)

    @property
    def tapered(self) -> bool:
        """True when some ring's radius differs from ``radius_m``."""
        return any(r.radius_m != self.radius_m for r in self.rings)

    @property
    def volume_m3(self) -> float:
        """Displaced volume V [m^3] (docs/manifest.md "Rings of different radii").

        V = pi R^2 L for a cylinder (every ring at ``radius_m``). On a tapered hull, when the
        ring segments cover the hull (sum l_i = L within 1 %), V = sum_i pi R_i^2 l_i, the
        volume of the stepped hull the force model stands for; otherwise the segments do not
        describe the whole hull and V stays pi R^2 L with R = ``radius_m``.
        """
        if self.tapered:
            seg = sum(r.segment_length_m for r in self.rings)
            if abs(seg - self.length_m) <= 0.01 * self.length_m:
                return sum(math.pi * r.radius_m**2 * r.segment_length_m for r in self.rings)
        return math.pi * self.radius_m**2 * self.length_m

    @property
    def diameter_m(self) -> float:
        """Hull diameter D = 2 R [m]."""
        return 2.0 * self.radius_m

    @property
    def mass_kg(self) -> float:
        """Mass of the neutrally buoyant vehicle, rho V [kg]."""
        return self.fluid_density_kg_m3 * self.volume_m3

    @property
    def adc_max(self) -> int:
        """Largest ADC code, 2**adc_bits - 1."""
        return int(2**self.adc_bits - 1)

    def ring(self, name: str) -> Ring:
        """The ring called ``name``; :class:`ConfigError` if there is none."""
        for r in self.rings:
            if r.name == name:
                return r
        raise ConfigError(f"no ring named {name!r} (rings: {', '.join(self.ring_names)})")

    @property
    def ring_names(self) -> tuple[str, ...]:
        """Ring names in manifest order."""
        return tuple(r.name for r in self.rings)


@dataclass(frozen=True)
class Topics:
    """MCAP topic names of each stream role (docs/ingest.md) and the pose's field mapping."""

    pose: str
    plate: str
    controller: str
    events: str
    pose_fields: PoseFields = PoseFields()
    plate_fields: StreamFields = StreamFields()
    controller_fields: StreamFields = StreamFields()
    events_fields: StreamFields = StreamFields()

    def fields_of(self, role: str) -> StreamFields:
        """The mapping of ``plate``, ``controller`` or ``events``."""
        out: StreamFields = getattr(self, f"{role}_fields")
        return out


@dataclass(frozen=True)
class Processing:
    """Processing settings; every field has a default (``[processing]`` in the manifest).

    Attributes:
        fourier_modes: number of Fourier modes N fitted per ring.
        mode_rule: how many modes a ring with failed modules fits: ``observable`` (every mode
            the remaining modules still observe as well as the whole ring) or ``count`` (the
            source's min(N, floor(valid modules / 2))); identical when every mode is observable.
        min_modules: fewest valid modules for which a ring force is computed (else NaN).
        max_gap_s: longest gap in the pose, plate or controller stream that ingest interpolates
            across [s]; pressure samples inside a longer gap are marked invalid.
        r2_threshold: calibration fits with R^2 below this are flagged.
        slope_band_counts_per_pa: plausible band [low, high] of calibration slopes [counts/Pa].
        hold_rate_threshold_rad_s: gravity-direction rate below which the vehicle counts as
            held still [rad/s].
        hold_min_duration_s: shortest still period that counts as a calibration hold [s].
        hold_settle_s: seconds trimmed from the start of each hold while the fluid settles [s].
        quiet_min_duration_s: shortest quiet window accepted for hysteresis zeroing [s].
        stuck_window_s: a module whose counts do not change for this long while its ring
            neighbours vary is treated as stuck [s].
        clock_offset_s: pressure timestamp minus mocap timestamp of one instant [s]; when
            given, it overrides every calibration's estimate in ``dynamic`` (None: use the
            trial's calibration's ``clock_offset_s``).
        drift_correction: ``linear`` (default: where a trial has quiet windows before and
            after the disturbance, each module's offset runs linearly between them) or
            ``none`` (one offset from the window before).
        width_source: ``calibration`` (default: each module's hysteresis width is the
            calibration's) or ``calibration+trial`` (each trial refits it on its own
            disturbance's reversals and combines it with the calibration's, W7 of
            docs/dynamic-forces.md).
        lowpass_hz: cutoff of the zero-phase low-pass ``dynamic`` runs on each module's dynamic
            pressure before the fit [Hz] (:mod:`pipeline.physics.lowpass`; None: no filter);
            it must lie below the Nyquist frequency of the pressure samples (checked when
            ``dynamic`` runs).
        flow_axial_ratio: the disturbance flow's world-x velocity per world-y velocity, in
            phase (a plane wave travelling at beta from the world y axis towards -x: -tan
            beta; 0, the default: a flow in the tank's y-z plane) [-]. No port sees the axial
            flow, but the ring plane does through the hull's pitch and yaw; ``flow`` needs it
            to take the ring-plane flow to the world (docs/flow.md F3).
    """

    fourier_modes: int = 3
    mode_rule: str = "observable"
    min_modules: int = 3
    max_gap_s: float = 0.25
    r2_threshold: float = 0.95
    slope_band_counts_per_pa: tuple[float, float] = (0.1, 5.0)
    hold_rate_threshold_rad_s: float = 0.02
    hold_min_duration_s: float = 5.0
    hold_settle_s: float = 2.0
    quiet_min_duration_s: float = 3.0
    stuck_window_s: float = 2.0
    clock_offset_s: float | None = None
    drift_correction: str = "linear"
    lowpass_hz: float | None = None
    flow_axial_ratio: float = 0.0
    width_source: str = "calibration"


@dataclass(frozen=True)
class LogLayout:
    """The topics and ring mappings of one log that has its own (``[trial.topics]``,
    ``[calibration.topics]``; docs/manifest.md "A log with its own layout").

    Attributes:
        topics: the stream topics and the pose's mapping for this log.
        rings: the vehicle's rings with this log's ring topics and field mappings (geometry,
            unit and clock as the campaign's).
    """

    topics: Topics
    rings: tuple[Ring, ...]


@dataclass(frozen=True)
class CalibrationLog:
    """A calibration log entry: ``[[calibration]]``.

    Attributes:
        name: calibration name.
        log: path of the log.
        layout: the log's own topics and mappings (None: the campaign's).
    """

    name: str
    log: Path
    layout: LogLayout | None = None


@dataclass(frozen=True)
class Trial:
    """A trial entry: ``[[trial]]``.

    Attributes:
        name: trial name, used in output file names.
        log: path of the MCAP log (absolute, inside the raw folder).
        calibration: name of the calibration this trial uses.
        controller: controller label (``passive``, ``pid``, ``llff`` or any other label).
        disturbance: free disturbance label (``none``, ``low``, ``high``, ...).
        quiet_window_s: optional explicit quiet window [start, end] in seconds from the start
            of the log's first pressure sample; overrides events and detection.
        layout: the log's own topics and mappings (None: the campaign's).
    """

    name: str
    log: Path
    calibration: str
    controller: str
    disturbance: str
    quiet_window_s: tuple[float, float] | None = None
    layout: LogLayout | None = None


@dataclass(frozen=True)
class Campaign:
    """A loaded, validated campaign manifest."""

    name: str
    manifest_path: Path
    raw_dir: Path
    vehicle: Vehicle
    topics: Topics
    processing: Processing
    calibrations: tuple[CalibrationLog, ...]
    trials: tuple[Trial, ...] = field(default=())

    def trial(self, name: str) -> Trial:
        """The trial called ``name``; :class:`ConfigError` if there is none."""
        for t in self.trials:
            if t.name == name:
                return t
        raise ConfigError(f"{self.manifest_path.name}: no trial named {name!r}")

    def calibration(self, name: str) -> CalibrationLog:
        """The calibration called ``name``; :class:`ConfigError` if there is none."""
        for c in self.calibrations:
            if c.name == name:
                return c
        raise ConfigError(f"{self.manifest_path.name}: no calibration named {name!r}")

    def for_log(self, log: str | Path) -> Campaign:
        """This campaign as it reads ``log``: with the topics and ring mappings of the
        ``[[trial]]`` or ``[[calibration]]`` entry naming that log where it has its own
        (``topics`` table, docs/manifest.md "A log with its own layout"), else itself."""
        target = Path(log).resolve()
        entries: list[CalibrationLog | Trial] = [*self.calibrations, *self.trials]
        for entry in entries:
            own = entry.layout
            if own is not None and entry.log.resolve() == target:
                return replace(
                    self, topics=own.topics, vehicle=replace(self.vehicle, rings=own.rings)
                )
        return self

    def log_name(self, path: Path) -> str:
        """Name of a log as used for output folders: its file name without ``.mcap``."""
        return path.name[: -len(".mcap")] if path.name.endswith(".mcap") else path.name


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


class TableReader:
    """Typed access to one TOML table, with key-path error messages.

    Rejects unknown keys (with a "did you mean" suggestion) on construction; its accessors
    check type, finiteness and range and raise :class:`ConfigError` naming ``file: key.path``.
    Used for the campaign manifest and for every other TOML configuration of the project.
    """

    def __init__(self, file: str, path: str, table: Any, allowed: set[str]) -> None:
        self.file = file
        self.path = path
        if not isinstance(table, Mapping):
            raise ConfigError(f"{file}: {path or '<top>'}: expected a table")
        self.table = table
        for key in table:
            if key not in allowed:
                hint = difflib.get_close_matches(key, sorted(allowed), n=1)
                sugg = f"; did you mean {hint[0]!r}?" if hint else ""
                raise ConfigError(f"{file}: {self.key(key)}: unknown key{sugg}")

    def key(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def fail(self, key: str, msg: str) -> ConfigError:
        return ConfigError(f"{self.file}: {self.key(key)}: {msg}")

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str, default: Any = ...) -> Any:
        if key not in self.table:
            if default is ...:
                raise self.fail(key, "missing required key")
            return default
        return self.table[key]

    def string(self, key: str, default: Any = ...) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str) or not v:
            raise self.fail(key, f"expected a non-empty string, got {v!r}")
        return v

    def number(self, key: str, default: Any = ..., positive: bool = False) -> float:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise self.fail(key, f"expected a number, got {v!r}")
        x = float(v)
        if not math.isfinite(x):
            raise self.fail(key, f"must be finite, got {v!r}")
        if positive and x <= 0:
            raise self.fail(key, f"must be positive, got {v!r}")
        return x

    def integer(self, key: str, default: Any = ..., lo: int | None = None) -> int:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(key, f"expected an integer, got {v!r}")
        if lo is not None and v < lo:
            raise self.fail(key, f"must be at least {lo}, got {v}")
        return int(v)

    def numbers(self, key: str, default: Any = ..., length: int | None = None) -> tuple[float, ...]:
        v = self.raw(key, default)
        if not isinstance(v, list | tuple) or any(
            isinstance(x, bool) or not isinstance(x, int | float) for x in v
        ):
            raise self.fail(key, f"expected a list of numbers, got {v!r}")
        xs = tuple(float(x) for x in v)
        if not all(math.isfinite(x) for x in xs):
            raise self.fail(key, "every value must be finite")
        if length is not None and len(xs) != length:
            raise self.fail(key, f"expected {length} values, got {len(xs)}")
        return xs

    def tables(self, key: str) -> list[Any]:
        v = self.raw(key, [])
        if not isinstance(v, list) or not all(isinstance(t, Mapping) for t in v):
            raise self.fail(key, "expected an array of tables ([[...]])")
        return v


def _unit(file: str, key: str, v: tuple[float, ...]) -> tuple[float, ...]:
    n = math.sqrt(sum(x * x for x in v))
    if n < 1e-9:
        raise ConfigError(f"{file}: {key}: must not be the zero vector")
    return tuple(x / n for x in v)


def _angles_distinct(angles: tuple[float, ...]) -> int | None:
    """Index of the first module whose angle repeats an earlier one modulo 2 pi, else None."""
    wrapped = [a % (2 * math.pi) for a in angles]
    for i, a in enumerate(wrapped):
        for b in wrapped[:i]:
            d = abs(a - b) % (2 * math.pi)
            if min(d, 2 * math.pi - d) < 1e-9:
                return i
    return None


def read_ring(file: str, key: str, table: Any, topics: Mapping[str, Any]) -> Ring:
    """Read and check one ring table at ``key`` (e.g. ``vehicle.rings[0]``) of ``file``.

    Checks: a positive ``segment_length_m``, ``port_separation_rad`` in (0, pi), at least one
    module, and no two modules at the same angle modulo 2 pi. ``topics`` maps ring names to
    MCAP topics (default ``/lateral_line/<name>``). Shared by the campaign manifest and the
    control study's configuration (pipeline/sim/control_config.py).

    Raises:
        ConfigError: naming the file and the key.
    """
    r = TableReader(
        file,
        key,
        table,
        {"name", "segment_length_m", "port_separation_rad", "module_angles_rad"} | RING_GEOMETRY,
    )
    name = r.string("name")
    seg = r.number("segment_length_m", positive=True)
    ports, radius, x_m, bits = _ring_sensors(r)
    if ports == 1 and not r.has("port_separation_rad"):
        alpha = math.pi / 3  # unused by absolute modules
    else:
        alpha = r.number("port_separation_rad")
    if not 0.0 < alpha < math.pi:
        raise r.fail("port_separation_rad", f"must lie in (0, pi), got {alpha!r}")
    angles = r.numbers("module_angles_rad")
    if len(angles) < 1:
        raise r.fail("module_angles_rad", "needs at least one module")
    dup = _angles_distinct(angles)
    if dup is not None:
        raise r.fail(
            "module_angles_rad", f"module {dup + 1} repeats an earlier angle (modulo 2 pi)"
        )
    topic = topics.get(name, f"/lateral_line/{name}")
    clock = _clock_offset(r)
    stagger = _read_stagger(r, len(angles))
    return Ring(
        name,
        seg,
        alpha,
        angles,
        str(topic),
        radius_m=radius,
        ports=ports,
        x_m=x_m,
        adc_bits=bits,
        clock_offset_s=clock,
        read_stagger_s=stagger,
    )


#: Optional per-ring keys of the hull, sensor kind and clock (docs/manifest.md).
RING_GEOMETRY = {"radius_m", "ports", "x_m", "adc_bits", "clock_offset_s", "read_stagger_s"}
#: Longest per-module read stagger accepted [s] (a sweep of the ring's modules).
MAX_READ_STAGGER_S = 1.0


def _read_stagger(r: TableReader, n_modules: int) -> tuple[float, ...]:
    """An optional ``read_stagger_s``: one delay per module in [0, 1) s."""
    if not r.has("read_stagger_s"):
        return ()
    v = r.raw("read_stagger_s")
    if isinstance(v, list) and len(v) != n_modules:
        raise r.fail(
            "read_stagger_s", f"expected {n_modules} values (one per module), got {len(v)}"
        )
    xs = r.numbers("read_stagger_s")
    if not all(0.0 <= x < MAX_READ_STAGGER_S for x in xs):
        raise r.fail("read_stagger_s", f"each delay must lie in [0, 1) s, got {list(xs)}")
    return xs


def _clock_offset(r: TableReader) -> float | None:
    """An optional ``clock_offset_s`` [s] within [-10, 10] s (``processing`` or a ring)."""
    clock = r.number("clock_offset_s") if r.has("clock_offset_s") else None
    if clock is not None and (not math.isfinite(clock) or abs(clock) > 10):
        raise r.fail("clock_offset_s", f"must lie in [-10, 10] s, got {clock}")
    return clock


def _ring_sensors(r: TableReader) -> tuple[int, float, float, int]:
    """``ports``, ``radius_m`` (NaN: the vehicle's), ``x_m`` and ``adc_bits`` (0: the
    vehicle's) of one ``[[vehicle.rings]]`` table."""
    ports = r.integer("ports", 2)
    if ports not in (1, 2):
        raise r.fail("ports", f"must be 1 (absolute) or 2 (differential), got {ports}")
    radius = r.number("radius_m", positive=True) if r.has("radius_m") else math.nan
    x_m = r.number("x_m", 0.0)
    bits = r.integer("adc_bits", 0, lo=2) if r.has("adc_bits") else 0
    if bits > 32:
        raise r.fail("adc_bits", f"must be at most 32, got {bits}")
    return ports, radius, x_m, bits


def _log_path(file: str, key: str, raw_dir: Path, value: str) -> Path:
    p = Path(value)
    if p.is_absolute():
        raise ConfigError(
            f"{file}: {key}: must be a path relative to the raw folder, got {value!r}"
        )
    full = (raw_dir / p).resolve()
    root = raw_dir.resolve()
    if full != root and root not in full.parents:
        raise ConfigError(f"{file}: {key}: {value!r} leaves the raw folder")
    if full.is_dir() and not (full / "metadata.yaml").is_file():
        raise ConfigError(
            f"{file}: {key}: {value!r} is a directory without metadata.yaml (not a rosbag2 bag)"
        )
    if not full.is_file() and not full.is_dir():
        raise ConfigError(f"{file}: {key}: log file {value!r} does not exist")
    return full


def load_campaign(path: str | Path, check_logs: bool = True) -> Campaign:
    """Load and validate a campaign manifest.

    Args:
        path: the ``campaign.toml`` file, or the raw folder holding it; its folder is the raw
            folder.
        check_logs: check that every log exists inside the raw folder (on by default).

    Raises:
        ConfigError: on any mistake, naming the file and the key path.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "campaign.toml"
    file = path.name
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: campaign manifest not found") from err
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: cannot read: {err}") from err
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{file}: not valid TOML: {err}") from err
    raw_dir = path.parent

    top = TableReader(
        file, "", doc, {"name", "vehicle", "topics", "processing", "calibration", "trial"}
    )
    name = top.string("name")

    tp = TableReader(
        file, "topics", top.raw("topics", {}), set(DEFAULT_TOPICS) | {"rings", "fields"}
    )
    ring_fields, pose_fields, stream_fields = _fields(file, tp.raw("fields", {}))
    topics = Topics(
        **{k: tp.string(k, v) for k, v in DEFAULT_TOPICS.items()},
        pose_fields=pose_fields or PoseFields(),
        plate_fields=stream_fields.get("plate", StreamFields()),
        controller_fields=stream_fields.get("controller", StreamFields()),
        events_fields=stream_fields.get("events", StreamFields()),
    )
    ring_topics = tp.raw("rings", {})
    if not isinstance(ring_topics, Mapping) or not all(
        isinstance(v, str) and v for v in ring_topics.values()
    ):
        raise tp.fail("rings", "expected a table of ring name = topic string")  # names below

    vr = TableReader(
        file,
        "vehicle",
        top.raw("vehicle"),
        {
            "radius_m",
            "length_m",
            "fluid_density_kg_m3",
            "gravity_m_s2",
            "adc_bits",
            "world_up",
            "body_in_rigid_body",
            "mocap_offset_m",
            "rings",
        },
    )
    ring_tables = vr.tables("rings")
    if not ring_tables:
        raise vr.fail("rings", "needs at least one [[vehicle.rings]] table")
    rings = tuple(
        read_ring(file, f"vehicle.rings[{i}]", t, ring_topics) for i, t in enumerate(ring_tables)
    )
    names = [r.name for r in rings]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise ConfigError(f"{file}: vehicle.rings[{i}].name: duplicate ring name {n!r}")
    for n in ring_topics:
        if n not in names:
            hint = difflib.get_close_matches(n, names, n=1)
            sugg = f"; did you mean {hint[0]!r}?" if hint else ""
            raise ConfigError(f"{file}: topics.rings.{n}: no ring of that name{sugg}")
    rings = _with_fields(file, rings, ring_fields, ring_topics)
    _module_topics_unique(file, rings, topics)
    world_up = _unit(file, "vehicle.world_up", vr.numbers("world_up", [0.0, 0.0, 1.0], length=3))
    q = _unit(
        file,
        "vehicle.body_in_rigid_body",
        vr.numbers("body_in_rigid_body", [0.0, 0.0, 0.0, 1.0], length=4),
    )
    offset = vr.numbers("mocap_offset_m", [0.0, 0.0, 0.0], length=3)
    if not all(math.isfinite(x) and abs(x) <= MAX_MOCAP_OFFSET_M for x in offset):
        raise vr.fail(
            "mocap_offset_m",
            f"each component must be finite and within {MAX_MOCAP_OFFSET_M:g} m, got {offset}",
        )
    adc_bits = vr.integer("adc_bits", 12, lo=2)
    if adc_bits > 32:
        raise vr.fail("adc_bits", f"must be at most 32, got {adc_bits}")
    vehicle = Vehicle(
        radius_m=vr.number("radius_m", positive=True),
        length_m=vr.number("length_m", positive=True),
        fluid_density_kg_m3=vr.number("fluid_density_kg_m3", 998.0, positive=True),
        gravity_m_s2=vr.number("gravity_m_s2", 9.81, positive=True),
        adc_bits=adc_bits,
        world_up=(world_up[0], world_up[1], world_up[2]),
        body_in_rigid_body=(q[0], q[1], q[2], q[3]),
        rings=rings,
        mocap_offset_m=(offset[0], offset[1], offset[2]),
    )

    processing = _processing(file, top.raw("processing", {}))

    cals: list[CalibrationLog] = []
    for i, t in enumerate(top.tables("calibration")):
        cr = TableReader(file, f"calibration[{i}]", t, {"name", "log", "topics"})
        cname = cr.string("name")
        if any(c.name == cname for c in cals):
            raise cr.fail("name", f"duplicate calibration name {cname!r}")
        log = cr.string("log")
        lp = _log_path(file, cr.key("log"), raw_dir, log) if check_logs else raw_dir / log
        cals.append(CalibrationLog(cname, lp, _entry_layout(file, cr, topics, vehicle)))

    trials: list[Trial] = []
    cal_names = [c.name for c in cals]
    for i, t in enumerate(top.tables("trial")):
        tr = TableReader(
            file,
            f"trial[{i}]",
            t,
            {"name", "log", "calibration", "controller", "disturbance", "quiet_window_s", "topics"},
        )
        tname = tr.string("name")
        if any(x.name == tname for x in trials):
            raise tr.fail("name", f"duplicate trial name {tname!r}")
        cal = tr.string("calibration")
        if cal not in cal_names:
            hint = difflib.get_close_matches(cal, cal_names, n=1)
            sugg = f"; did you mean {hint[0]!r}?" if hint else ""
            raise tr.fail("calibration", f"no calibration named {cal!r}{sugg}")
        qw: tuple[float, float] | None = None
        if tr.has("quiet_window_s"):
            a, b = tr.numbers("quiet_window_s", length=2)
            if not 0 <= a < b:
                raise tr.fail("quiet_window_s", f"needs 0 <= start < end, got [{a}, {b}]")
            qw = (a, b)
        log = tr.string("log")
        lp = _log_path(file, tr.key("log"), raw_dir, log) if check_logs else raw_dir / log
        trials.append(
            Trial(
                name=tname,
                log=lp,
                calibration=cal,
                controller=tr.string("controller", "unknown"),
                disturbance=tr.string("disturbance", "unknown"),
                quiet_window_s=qw,
                layout=_entry_layout(file, tr, topics, vehicle),
            )
        )
    _layouts_agree(file, [*cals, *trials])
    campaign = Campaign(
        name=name,
        manifest_path=path,
        raw_dir=raw_dir,
        vehicle=vehicle,
        topics=topics,
        processing=processing,
        calibrations=tuple(cals),
        trials=tuple(trials),
    )
    check_names(file, campaign)  # every name that reaches a path (pipeline/names.py)
    return campaign


def _entry_layout(
    file: str, entry: TableReader, topics: Topics, vehicle: Vehicle
) -> LogLayout | None:
    """The ``topics`` table of a ``[[trial]]`` / ``[[calibration]]`` entry, if it has one."""
    if not entry.has("topics"):
        return None
    return _log_layout(file, entry.key("topics"), entry.raw("topics"), topics, vehicle.rings)


def _layouts_agree(file: str, entries: list[CalibrationLog | Trial]) -> None:
    """Entries that name one log read it with one layout (ingest writes one folder per log)."""
    seen: dict[Path, tuple[str, LogLayout | None]] = {}
    for e in entries:
        kind = "calibration" if isinstance(e, CalibrationLog) else "trial"
        key = f"{kind} {e.name!r}"
        p = e.log.resolve()
        if p in seen and seen[p][1] != e.layout:
            raise ConfigError(
                f"{file}: {key}: reads the log of {seen[p][0]} with another layout (a log is "
                "ingested once: give both entries the same topics table)"
            )
        seen.setdefault(p, (key, e.layout))


#: values of ``processing.width_source``
WIDTH_SOURCES = ("calibration", "calibration+trial")


def _processing(file: str, table: Any) -> Processing:
    d = Processing()
    proc = TableReader(file, "processing", table, set(Processing.__dataclass_fields__))
    band = proc.numbers("slope_band_counts_per_pa", list(d.slope_band_counts_per_pa), length=2)
    if not 0 < band[0] < band[1]:
        raise proc.fail("slope_band_counts_per_pa", f"needs 0 < low < high, got {list(band)}")
    r2 = proc.number("r2_threshold", d.r2_threshold)
    if not 0 <= r2 <= 1:
        raise proc.fail("r2_threshold", f"must lie in [0, 1], got {r2}")
    rule = proc.string("mode_rule", d.mode_rule)
    if rule not in ("observable", "count"):
        raise proc.fail("mode_rule", f"must be 'observable' or 'count', got {rule!r}")
    drift = proc.string("drift_correction", d.drift_correction)
    if drift not in ("linear", "none"):
        raise proc.fail("drift_correction", f"must be 'linear' or 'none', got {drift!r}")
    width_source = proc.string("width_source", d.width_source)
    if width_source not in WIDTH_SOURCES:
        raise proc.fail(
            "width_source", f"must be one of {', '.join(WIDTH_SOURCES)}, got {width_source!r}"
        )
    clock = _clock_offset(proc)
    return Processing(
        fourier_modes=proc.integer("fourier_modes", d.fourier_modes, lo=1),
        mode_rule=rule,
        min_modules=proc.integer("min_modules", d.min_modules, lo=2),
        max_gap_s=proc.number("max_gap_s", d.max_gap_s, positive=True),
        r2_threshold=r2,
        slope_band_counts_per_pa=(band[0], band[1]),
        hold_rate_threshold_rad_s=proc.number(
            "hold_rate_threshold_rad_s", d.hold_rate_threshold_rad_s, positive=True
        ),
        hold_min_duration_s=proc.number(
            "hold_min_duration_s", d.hold_min_duration_s, positive=True
        ),
        hold_settle_s=proc.number("hold_settle_s", d.hold_settle_s),
        quiet_min_duration_s=proc.number(
            "quiet_min_duration_s", d.quiet_min_duration_s, positive=True
        ),
        stuck_window_s=proc.number("stuck_window_s", d.stuck_window_s, positive=True),
        clock_offset_s=clock,
        drift_correction=drift,
        lowpass_hz=proc.number("lowpass_hz", positive=True) if proc.has("lowpass_hz") else None,
        flow_axial_ratio=proc.number("flow_axial_ratio", d.flow_axial_ratio),
        width_source=width_source,
    )


# --------------------------------------------------------------------------------------------
# [topics.fields]: where the values are in the messages (docs/manifest.md "Message layout")
# --------------------------------------------------------------------------------------------


def _path(r: TableReader, key: str) -> str:
    from pipeline.io.field_path import parse

    v = r.string(key)
    try:
        parse(v)
    except ValueError as err:
        raise r.fail(key, str(err)) from None
    return v


def _stamp(r: TableReader) -> str:
    if not r.has("stamp"):
        return "auto"
    v = r.string("stamp")
    if v in STAMP_WORDS:
        return v
    try:
        return _path(r, "stamp")
    except ConfigError:
        raise r.fail(
            "stamp", f"expected 'auto', 'header', 'log' or a field path, got {v!r}"
        ) from None


def _ring_fields_table(
    file: str, name: str, table: Any, prefix: str = "topics", unit_default: str = "counts"
) -> RingFields:
    r = TableReader(
        file,
        f"{prefix}.fields.rings.{name}",
        table,
        {"values", "valid", "stamp", "unit", "module_topics"},
    )
    unit = r.string("unit", unit_default)
    if unit not in UNITS_PA:
        lower = {u.lower(): u for u in UNITS_PA}
        hint = [lower[unit.lower()]] if unit.lower() in lower else []
        hint = hint or difflib.get_close_matches(unit, list(UNITS_PA), n=1)
        sugg = f"; did you mean {hint[0]!r}?" if hint else ""
        raise r.fail("unit", f"must be one of {', '.join(UNITS_PA)}, got {unit!r}{sugg}")
    modules: tuple[str, ...] = ()
    if r.has("module_topics"):
        v = r.raw("module_topics")
        if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
            raise r.fail("module_topics", "expected a list of topic strings, one per module")
        dup = next((x for i, x in enumerate(v) if x in v[:i]), None)
        if dup is not None:
            raise r.fail("module_topics", f"topic {dup!r} is listed twice")
        if not r.has("values"):
            raise r.fail("values", "missing required key (module_topics needs the value's path)")
        modules = tuple(v)
    values = _path(r, "values") if r.has("values") else None
    if modules and values is not None and "[]" in values:
        raise r.fail("values", "with module_topics each message holds one value: no '[]'")
    return RingFields(
        values=values,
        valid=_path(r, "valid") if r.has("valid") else None,
        stamp=_stamp(r),
        unit=unit,
        module_topics=modules,
    )


def _stream_fields(file: str, role: str, table: Any, prefix: str) -> StreamFields:
    """``[<prefix>.fields.<role>]`` of the plate, controller or events (STREAM_FIELD_KEYS)."""
    keys = STREAM_FIELD_KEYS[role]
    r = TableReader(file, f"{prefix}.fields.{role}", table, set(keys) | {"stamp"})
    paths = tuple((keys[k][0], _path(r, k)) for k in keys if r.has(k))
    return StreamFields(paths=paths, stamp=_stamp(r))


def _fields(
    file: str, table: Any, prefix: str = "topics", units: Mapping[str, str] | None = None
) -> tuple[dict[str, RingFields], PoseFields | None, dict[str, StreamFields]]:
    """``[<prefix>.fields]``: per-ring mappings (by ring name), the pose mapping (None when
    not given) and the plate's, controller's and events' (by role, those given). ``units``:
    each ring's unit where ``unit`` is not given (default counts)."""
    fr = TableReader(file, f"{prefix}.fields", table, {"rings", "pose", *STREAM_FIELD_KEYS})
    streams = {
        role: _stream_fields(file, role, fr.raw(role), prefix)
        for role in STREAM_FIELD_KEYS
        if fr.has(role)
    }
    rings_t = fr.raw("rings", {})
    rr = TableReader(
        file,
        f"{prefix}.fields.rings",
        rings_t,
        set(rings_t) if isinstance(rings_t, Mapping) else set(),
    )
    units = units or {}
    rings = {
        str(n): _ring_fields_table(file, str(n), t, prefix, units.get(str(n), "counts"))
        for n, t in rr.table.items()
    }
    pose: PoseFields | None = None
    if fr.has("pose"):
        pr = TableReader(
            file,
            f"{prefix}.fields.pose",
            fr.raw("pose"),
            {"position", "orientation", "frame_id", "stamp"},
        )
        pose = PoseFields(
            position=_path(pr, "position") if pr.has("position") else None,
            orientation=_path(pr, "orientation") if pr.has("orientation") else None,
            frame_id=_path(pr, "frame_id") if pr.has("frame_id") else None,
            stamp=_stamp(pr),
        )
    return rings, pose, streams


def _known_rings(file: str, key: str, given: Mapping[str, Any], names: list[str]) -> None:
    """Every name in ``given`` (the tables under ``key``) is a ring's."""
    for n in given:
        if n not in names:
            hint = difflib.get_close_matches(n, names, n=1)
            sugg = f"; did you mean {hint[0]!r}?" if hint else ""
            raise ConfigError(f"{file}: {key}.{n}: no ring of that name{sugg}")


def _module_count(file: str, key: str, ring: Ring, f: RingFields) -> None:
    """One module topic per module of ``ring`` (``key``: the ``module_topics`` key path)."""
    if f.module_topics and len(f.module_topics) != ring.n_modules:
        raise ConfigError(
            f"{file}: {key}: {len(f.module_topics)} topics, the ring has {ring.n_modules} modules"
        )


def _with_fields(
    file: str,
    rings: tuple[Ring, ...],
    fields: Mapping[str, RingFields],
    ring_topics: Mapping[str, Any],
) -> tuple[Ring, ...]:
    """The rings with their ``[topics.fields.rings.<name>]`` mapping attached (checked against
    the ring: a known name, one module topic per module, no ring topic beside them)."""
    _known_rings(file, "topics.fields.rings", fields, [r.name for r in rings])
    out = []
    for r in rings:
        f = fields.get(r.name)
        if f is None:
            out.append(r)
            continue
        key = f"topics.fields.rings.{r.name}.module_topics"
        _module_count(file, key, r, f)
        if f.module_topics and r.name in ring_topics:
            raise ConfigError(
                f"{file}: {key}: the ring also has a topic in topics.rings.{r.name} (give one)"
            )
        out.append(replace(r, fields=f))
    return tuple(out)


def _module_topics_unique(
    file: str, rings: tuple[Ring, ...], topics: Topics, prefix: str = "topics"
) -> None:
    """A module topic is no other stream's topic (each topic has one role)."""
    taken = {getattr(topics, k): f"{prefix}.{k}" for k in DEFAULT_TOPICS}
    taken |= {r.topic: f"ring {r.name}" for r in rings if not r.fields.module_topics}
    for r in rings:
        for t in r.fields.module_topics:
            if t in taken:
                raise ConfigError(
                    f"{file}: {prefix}.fields.rings.{r.name}.module_topics: {t!r} is already "
                    f"the topic of {taken[t]}"
                )
            taken[t] = f"ring {r.name}"


def _ring_topic_table(file: str, tp: TableReader, names: list[str]) -> Mapping[str, Any]:
    """``<prefix>.rings``: a table of ring name = topic string, every name a ring's."""
    ring_topics = tp.raw("rings", {})
    if not isinstance(ring_topics, Mapping) or not all(
        isinstance(v, str) and v for v in ring_topics.values()
    ):
        raise tp.fail("rings", "expected a table of ring name = topic string")
    _known_rings(file, tp.key("rings"), ring_topics, names)
    return ring_topics


def _log_layout(
    file: str, key: str, table: Any, topics: Topics, rings: tuple[Ring, ...]
) -> LogLayout:
    """A log's own ``topics`` table (``[trial.topics]``, ``[calibration.topics]``, at ``key``)
    over the campaign's layout (docs/manifest.md "A log with its own layout").

    Each key given replaces the campaign's: a stream's topic, a ring's topic
    (``rings.<ring>``), a ring's whole field mapping (``fields.rings.<ring>``, its ``unit``
    defaulting to and required to equal the campaign's: the calibration's gains are in it),
    the pose's mapping (``fields.pose``). Keys not given are the campaign's.

    Raises:
        ConfigError: naming the file and the key path.
    """
    tp = TableReader(file, key, table, set(DEFAULT_TOPICS) | {"rings", "fields"})
    names = [r.name for r in rings]
    units = {r.name: r.unit for r in rings}
    ring_fields, pose_fields, stream_fields = _fields(file, tp.raw("fields", {}), key, units)
    _known_rings(file, f"{key}.fields.rings", ring_fields, names)
    ring_topics = _ring_topic_table(file, tp, names)
    new_topics = Topics(
        **{k: tp.string(k, getattr(topics, k)) for k in DEFAULT_TOPICS},
        pose_fields=topics.pose_fields if pose_fields is None else pose_fields,
        plate_fields=stream_fields.get("plate", topics.plate_fields),
        controller_fields=stream_fields.get("controller", topics.controller_fields),
        events_fields=stream_fields.get("events", topics.events_fields),
    )
    out = []
    for r in rings:
        f, t = ring_fields.get(r.name), ring_topics.get(r.name)
        fkey = f"{key}.fields.rings.{r.name}"
        if f is None and t is None:
            out.append(r)
        elif f is None:
            if r.fields.module_topics:
                raise ConfigError(
                    f"{file}: {key}.rings.{r.name}: the campaign reads this ring from one topic "
                    f"per module; give this log's mapping in {fkey} as well"
                )
            out.append(replace(r, topic=str(t)))
        else:
            if f.unit != r.unit:
                raise ConfigError(
                    f"{file}: {fkey}.unit: {f.unit!r} differs from the campaign's {r.unit!r} "
                    "for this ring (its calibration's gains are in that unit)"
                )
            _module_count(file, f"{fkey}.module_topics", r, f)
            if f.module_topics and t is not None:
                raise ConfigError(
                    f"{file}: {fkey}.module_topics: the ring also has a topic in "
                    f"{key}.rings.{r.name} (give one)"
                )
            own = r.topic if not r.fields.module_topics else f"/lateral_line/{r.name}"
            out.append(replace(r, topic=own if t is None else str(t), fields=f))
    _module_topics_unique(file, tuple(out), new_topics, key)
    return LogLayout(new_topics, tuple(out))
