"""The example campaign's definition: what is simulated, with which rates, noise and gains.

:func:`default_campaign` is the campaign ``llpipe synth`` writes (docs/synth.md gives every
choice with its physical reason); tests build shorter variants with ``duration_scale`` and
``repeats``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pipeline.config import Ring, Vehicle
from pipeline.errors import PipelineError
from pipeline.sim.absolute import (
    SENSOR_KINDS,
    AbsoluteSensor,
    absolute_vehicle,
    load_absolute_sensor,
)
from pipeline.sim.controllers import PIDGains
from pipeline.sim.imperfections import Imperfections, load_imperfections
from pipeline.sim.motion import AttitudeModel
from pipeline.sim.sensors import Failure
from pipeline.sim.wavegen import PlateRun, TankGeometry

FloatArray = npt.NDArray[np.float64]

#: Start of the first log: 2019-03-01T10:00:00Z [ns] (a fixed date, not the wall clock).
EPOCH_NS = 1_551_434_400_000_000_000
#: Pause between two logs of the campaign [s].
LOG_GAP_S = 180.0
#: Grid step of the simulation [s] (200 Hz; the controller ticks every 4th step, 50 Hz).
GRID_DT_S = 0.005
CONTROLLER_EVERY = 4
#: Table 4 orientations (roll, pitch) [deg]; the unreadable second roll is taken as 30 deg.
TABLE4_DEG = (
    (-0.1, 0.7),
    (30.0, 4.6),
    (-58.6, 0.9),
    (-84.0, 5.7),
    (51.7, 2.5),
    (84.3, 30.7),
    (0.1, -19.4),
)
#: Sway position of the vehicle's station in the tank (world x, y, z) [m].
STATION_M = (2.0, 1.5, -0.6)
RING_X_M = (0.28, -0.28)  # body x of ring centres (forward, aft) [m]


class SynthError(PipelineError):
    """The campaign cannot be written (output folder exists, bad option)."""


@dataclass(frozen=True)
class Rates:
    """Stream rates [Hz] and timing imperfections.

    Attributes:
        pressure_hz: ring sample rate.
        pose_hz: motion-capture rate (not a multiple of the pressure rate).
        plate_hz: wave-generator logging rate.
        controller_hz: controller state rate.
        pressure_jitter_s: rms jitter of pressure sample times [s].
        pose_jitter_s: rms jitter of mocap sample times [s].
        pose_dropout_per_s: expected mocap dropouts (short occlusions) per second.
    """

    pressure_hz: float = 200.0
    pose_hz: float = 120.0
    plate_hz: float = 100.0
    controller_hz: float = 50.0
    pressure_jitter_s: float = 2e-4
    pose_jitter_s: float = 5e-4
    pose_dropout_per_s: float = 0.03


@dataclass(frozen=True)
class Noise:
    """Measurement noise levels.

    Attributes:
        adc_counts: rms ADC noise [counts].
        pose_position_m: rms mocap position noise [m].
        pose_angle_rad: rms mocap orientation noise [rad].
        plate_m: rms plate position noise [m].
        hysteresis_initial_pa: rms hysteresis offset at the first log [Pa].
        hysteresis_step_pa: rms hysteresis change between consecutive logs [Pa].
    """

    adc_counts: float = 0.9
    pose_position_m: float = 1e-4
    pose_angle_rad: float = math.radians(0.02)
    plate_m: float = 2e-4
    hysteresis_initial_pa: float = 12.0
    hysteresis_step_pa: float = 5.0


@dataclass(frozen=True)
class CalibrationSpec:
    """A calibration log: holds near the Table 4 orientations joined by manual rotations.

    Attributes:
        name: calibration name (``cal-1``).
        log: log file name.
        round: index of the electronics state (0, 1, ...): the trials after it share it.
        hold_s: duration of each hold [s].
        rotation_s: duration of each manual rotation [s].
        events: write an ``/events`` topic.
        plate: write an (idle) plate stream.
    """

    name: str
    log: str
    round: int
    hold_s: float
    rotation_s: float
    events: bool
    plate: bool


@dataclass(frozen=True)
class TrialSpec:
    """A trial log.

    Attributes:
        name: trial name (``pid-low-1``).
        log: log file name.
        calibration: name of the calibration it uses.
        round: electronics state index.
        controller: ``passive``, ``pid`` or ``llff``.
        disturbance: ``low`` or ``high``.
        plate: the wave generator's run.
        duration_s: log duration [s].
        failures: module failures in this log.
        events: write an ``/events`` topic.
        manifest_quiet_s: quiet window [start, end] written into the manifest
            (``quiet_window_s``, seconds from the log's first pressure sample), or None.
        quiet_after_s: the settled quiet window at the end [start, end] [s of log time], or
            None (the clean campaign ends 20 % of the disturbed part after the plate stops).
    """

    name: str
    log: str
    calibration: str
    round: int
    controller: str
    disturbance: str
    plate: PlateRun
    duration_s: float
    failures: tuple[Failure, ...] = ()
    events: bool = False
    manifest_quiet_s: tuple[float, float] | None = None
    quiet_after_s: tuple[float, float] | None = None


@dataclass(frozen=True)
class CampaignSpec:
    """Everything the generator simulates (``imperfections`` None: the clean campaign)."""

    name: str
    vehicle: Vehicle
    calibrations: tuple[CalibrationSpec, ...]
    trials: tuple[TrialSpec, ...]
    tank: TankGeometry = field(default_factory=TankGeometry)
    attitude: AttitudeModel = field(default_factory=AttitudeModel)
    rates: Rates = field(default_factory=Rates)
    noise: Noise = field(default_factory=Noise)
    pid: PIDGains = PIDGains(kp_n_m=90.0, kd_n_s_m=90.0, ki_n_m_s=25.0, f_max_n=60.0)
    llff: PIDGains = PIDGains(kp_n_m=90.0, kd_n_s_m=90.0, f_max_n=60.0)
    #: hull-flow model, ``measured`` or ``source`` (pipeline/physics/hydro.py)
    hydrodynamics: str = "measured"
    imperfections: Imperfections | None = None
    #: the absolute module type (``--sensors absolute``); None: the differential modules
    sensor: AbsoluteSensor | None = None


def default_vehicle() -> Vehicle:
    """The source's hull: R = 0.1 m, L = 1.12 m, two rings of six modules (docs/synth.md)."""
    gamma = tuple((2 * k + 1) * math.pi / 6 for k in range(6))
    rings = tuple(
        Ring(name, 0.56, math.pi / 3, gamma, f"/lateral_line/{name}") for name in ("ring1", "ring2")
    )
    return Vehicle(0.1, 1.12, 998.0, 9.81, 12, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), rings)


#: Seconds of quiet (vehicle at rest, plate still) from the log start to the plate start.
QUIET_S = 7.0


def default_campaign(
    duration_scale: float = 1.0,
    repeats: int = 3,
    clean: bool = False,
    sensors: str = "differential",
) -> CampaignSpec:
    """The default campaign (docs/synth.md): 2 calibrations and 2 + 4 x repeats + 1 trials.

    Args:
        duration_scale: scales the disturbed part of every trial and the holds (tests use
            ~0.1); the quiet windows and the shortest holds keep the stages' minimum lengths.
        repeats: repeats of each controller x disturbance case.
        clean: no tank imperfections (docs/synth.md): one clock, constant hysteresis offsets
            within a log, identical module noise, the calibration's small stirred flow and no
            settled quiet window at the end of the trials.
        sensors: ``differential`` (the source's modules) or ``absolute`` (one-port
            MS5837-like modules, pipeline/sim/absolute.py, with their own imperfections
            unless ``clean``).
    """
    if not 0 < duration_scale <= 10:
        raise SynthError(f"--duration-scale must lie in (0, 10], got {duration_scale}")
    if sensors not in SENSOR_KINDS:
        raise SynthError(f"--sensors must be one of {', '.join(SENSOR_KINDS)}, got {sensors!r}")
    sensor = load_absolute_sensor() if sensors == "absolute" else None
    imp = None if clean else load_imperfections()
    tail = 0.0 if imp is None else imp.settle_after_s + imp.quiet_after_s
    hold = max(14.0 * duration_scale, 8.0)
    rot = max(7.0 * duration_scale, 3.0)
    cals = (
        CalibrationSpec("cal-1", "calibration_1.mcap", 0, hold, rot, events=True, plate=True),
        CalibrationSpec("cal-2", "calibration_2.mcap", 1, hold, rot, events=False, plate=False),
    )
    trials: list[TrialSpec] = []

    def add(
        name: str,
        ctrl: str,
        dist: str,
        rnd: int,
        freq: float,
        amp: float,
        disturbed_s: float,
        failures: tuple[Failure, ...] = (),
    ) -> None:
        stop = QUIET_S + 0.8 * disturbed_s * duration_scale
        dur = QUIET_S + disturbed_s * duration_scale + tail
        after = None
        if imp is not None:
            after = (dur - imp.quiet_after_s, dur - 0.1)
        plate = PlateRun(freq, amp, QUIET_S, stop)
        trials.append(
            TrialSpec(
                name,
                f"trial_{name.replace('-', '_')}.mcap",
                f"cal-{rnd + 1}",
                rnd,
                ctrl,
                dist,
                plate,
                dur,
                failures,
                events=len(trials) % 2 == 0,
                # two trials without events state the quiet window in the manifest: any
                # first pressure sample (0.05-0.6 s) puts [1, 6] s inside the true quiet part
                manifest_quiet_s=(1.0, 6.0) if name in ("pid-low-1", "pid-high-1") else None,
                quiet_after_s=after,
            )
        )

    # Small deterministic spread of the plate drive between runs (Supp. Fig. 7 error bars).
    low = [(0.30, 0.050), (0.31, 0.049), (0.29, 0.051), (0.305, 0.050)]
    high = [(0.60, 0.022), (0.61, 0.0215), (0.59, 0.0225), (0.605, 0.022)]
    add("passive-1", "passive", "low", 0, *low[0], 75.0)
    for i in range(repeats):
        add(f"pid-low-{i + 1}", "pid", "low", 0, *low[(i + 1) % 4], 85.0)
        add(f"llff-low-{i + 1}", "llff", "low", 0, *low[i % 4], 85.0)
    fail_t = QUIET_S + 0.45 * 95.0 * duration_scale
    add(
        "llff-low-fail",
        "llff",
        "low",
        0,
        *low[3],
        95.0,
        (Failure("ring1", 3, "rail_high", fail_t),),
    )
    add("passive-2", "passive", "high", 1, *high[0], 70.0)
    for i in range(repeats):
        add(f"pid-high-{i + 1}", "pid", "high", 1, *high[(i + 1) % 4], 75.0)
        add(f"llff-high-{i + 1}", "llff", "high", 1, *high[i % 4], 75.0)
    vehicle = default_vehicle()
    name = "example-campaign"
    if sensor is not None:
        vehicle = absolute_vehicle(vehicle, sensor, RING_X_M)
        name = "example-campaign-absolute"
    return CampaignSpec(name, vehicle, cals, tuple(trials), imperfections=imp, sensor=sensor)
