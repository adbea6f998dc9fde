"""The example campaign: calibration logs with static holds, trials, manifest and ground truth.

:func:`default_campaign` defines what is simulated (docs/synth.md gives every choice with its
physical reason); :func:`write_campaign` simulates it and writes, into one raw folder,
``campaign.toml`` (SPEC 4.1), one MCAP log per calibration and trial (SPEC 4.2) and
``truth/<log>/`` (docs/contracts.md "synth"; for tests and accuracy checks only). Everything
random comes from ``numpy.random.default_rng(seed)``; no wall clock enters the output.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.config import DEFAULT_TOPICS, Ring, Vehicle, load_campaign
from pipeline.errors import PipelineError
from pipeline.io.atomic import write_json, write_text
from pipeline.io.mcap_write import Stream, write_log
from pipeline.physics.attitude import gravity_body, roll_pitch
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import port_differences
from pipeline.physics.hydrostatics import static_dp
from pipeline.sim.controllers import PIDGains
from pipeline.sim.field import N_MODES, body_relative, ring_coefficients
from pipeline.sim.motion import (
    LLFF,
    PASSIVE,
    PID,
    AttitudeModel,
    Onboard,
    attitude_quaternions,
    oscillator,
    simulate_loop,
)
from pipeline.sim.sensors import (
    TABLE2_OFFSETS,
    TABLE2_SLOPES,
    Failure,
    RingElectronics,
    adc_counts,
    apply_failures,
    drifted,
    hysteresis_walk,
    plausible_ring,
)
from pipeline.sim.sway import SwayHull
from pipeline.sim.wavegen import (
    PlateRun,
    RingFlow,
    TankGeometry,
    arrival_time_s,
    flow_and_rate,
    plate_flow,
    residual_flow,
)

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


@dataclass(frozen=True)
class CampaignSpec:
    """Everything the generator simulates."""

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


def default_vehicle() -> Vehicle:
    """The source's hull: R = 0.1 m, L = 1.12 m, two rings of six modules (SPEC 6)."""
    gamma = tuple((2 * k + 1) * math.pi / 6 for k in range(6))
    rings = tuple(
        Ring(name, 0.56, math.pi / 3, gamma, f"/lateral_line/{name}") for name in ("ring1", "ring2")
    )
    return Vehicle(0.1, 1.12, 998.0, 9.81, 12, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), rings)


#: Seconds of quiet (vehicle at rest, plate still) from the log start to the plate start.
QUIET_S = 7.0


def default_campaign(duration_scale: float = 1.0, repeats: int = 3) -> CampaignSpec:
    """The default campaign (docs/synth.md): 2 calibrations and 2 + 4 x repeats + 1 trials.

    Args:
        duration_scale: scales the disturbed part of every trial and the holds (tests use
            ~0.1); the quiet window and the shortest holds keep the stages' minimum lengths.
        repeats: repeats of each controller x disturbance case.
    """
    if not 0 < duration_scale <= 10:
        raise SynthError(f"--duration-scale must lie in (0, 10], got {duration_scale}")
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
        dur = QUIET_S + disturbed_s * duration_scale
        stop = QUIET_S + 0.8 * disturbed_s * duration_scale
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
    return CampaignSpec("example-campaign", default_vehicle(), cals, tuple(trials))


# --------------------------------------------------------------------------------------------
# Sampling helpers
# --------------------------------------------------------------------------------------------


def sample_times(
    rng: np.random.Generator,
    t_start_s: float,
    t_end_s: float,
    rate_hz: float,
    jitter_s: float,
    dropout_per_s: float = 0.0,
) -> FloatArray:
    """Sample times [s] of a stream: a slightly skewed clock with jitter and dropouts."""
    skew = 1 + rng.normal(0.0, 2e-4)
    n = int((t_end_s - t_start_s) * rate_hz * skew)
    t = t_start_s + np.arange(n) / (rate_hz * skew)
    t = t + rng.normal(0.0, jitter_s, n)
    keep = np.ones(n, dtype=bool)
    n_drop = rng.poisson(dropout_per_s * (t_end_s - t_start_s))
    for start in rng.integers(0, max(n - 20, 1), n_drop):
        keep[start : start + int(rng.integers(2, 12))] = False
    t = np.sort(t[keep])
    return t[(t >= t_start_s) & (t < t_end_s)]


def _to_ns(log_start_ns: int, t_s: FloatArray) -> npt.NDArray[np.int64]:
    t = log_start_ns + np.round(np.asarray(t_s) * 1e9).astype(np.int64)
    k = np.arange(t.size, dtype=np.int64)
    out: npt.NDArray[np.int64] = np.maximum.accumulate(t - k) + k  # strictly increasing
    return out


def _smoothstep(x: FloatArray) -> FloatArray:
    x = np.clip(x, 0.0, 1.0)
    return np.asarray(x * x * x * (10 - 15 * x + 6 * x * x), dtype=np.float64)


# --------------------------------------------------------------------------------------------
# Motion of one log on the grid
# --------------------------------------------------------------------------------------------


@dataclass
class LogMotion:
    """Grid motion of one log: times (T,), sway (T,), attitude (T,), flows per ring."""

    t_s: FloatArray
    y_m: FloatArray
    v_m_s: FloatArray
    a_m_s2: FloatArray
    roll: FloatArray
    pitch: FloatArray
    yaw: FloatArray
    flows: tuple[RingFlow, ...]
    command_force_n: FloatArray
    mode: str
    holds: list[dict[str, Any]] = field(default_factory=list)


def _calibration_motion(
    spec: CalibrationSpec, rng: np.random.Generator, n_rings: int
) -> tuple[LogMotion, float]:
    """Hand-held holds joined by smooth manual rotations; returns the motion and duration."""
    t_lead = 2.0
    t = t_lead
    holds: list[dict[str, Any]] = []
    flows: list[list[Any]] = [[] for _ in range(n_rings)]
    prev = np.radians(TABLE4_DEG[0])
    for i, (r_deg, p_deg) in enumerate(TABLE4_DEG):
        target = np.radians([r_deg, p_deg]) + np.radians(rng.normal(0.0, 0.8, 2))
        if i > 0:
            speed = float(np.linalg.norm(target - prev)) / spec.rotation_s  # [rad/s]
            for r in range(n_rings):
                flows[r].append(residual_flow(t, t + spec.rotation_s, 0.15 * speed, 1.2, rng))
            t += spec.rotation_s
        holds.append(
            {
                "t_start_s": t,
                "t_end_s": t + spec.hold_s,
                "roll_rad": float(target[0]),
                "pitch_rad": float(target[1]),
            }
        )
        prev = target
        t += spec.hold_s
    duration = t + 2.0
    grid = np.arange(0.0, duration, GRID_DT_S)
    roll = np.full(grid.size, holds[0]["roll_rad"])
    pitch = np.full(grid.size, holds[0]["pitch_rad"])
    for i in range(1, len(holds)):
        h0, h1 = holds[i - 1], holds[i]
        s = _smoothstep((grid - h0["t_end_s"]) / (h1["t_start_s"] - h0["t_end_s"]))
        on = grid >= h0["t_end_s"]
        roll = np.where(on, h0["roll_rad"] + s * (h1["roll_rad"] - h0["roll_rad"]), roll)
        pitch = np.where(on, h0["pitch_rad"] + s * (h1["pitch_rad"] - h0["pitch_rad"]), pitch)
    # hand tremor: ~0.05 deg at 1-2 Hz, well under the hold detector's rate threshold
    tremor = np.radians(0.05) * np.sin(2 * np.pi * 1.3 * grid + rng.uniform(0, 6.3))
    roll = roll + tremor
    pitch = pitch + 0.7 * tremor
    yaw = np.pi + np.radians(3.0) * np.sin(2 * np.pi * grid / 90.0 + rng.uniform(0, 6.3))
    # the hand moves the hull a little in sway during rotations
    y = 0.02 * np.sin(2 * np.pi * grid / 40.0) * _smoothstep((grid - t_lead) / 10.0)
    v = np.gradient(y, grid)
    a = np.gradient(v, grid)
    motion = LogMotion(
        grid,
        y,
        v,
        a,
        roll,
        pitch,
        yaw,
        tuple(RingFlow(tuple(c for f in fl for c in f.components)) for fl in flows),
        np.zeros(grid.size),
        "off",
        holds,
    )
    return motion, duration


def _simulate_trials(
    spec: CampaignSpec,
    rng: np.random.Generator,
    electronics: list[list[RingElectronics]],
    hysteresis: dict[str, list[FloatArray]],
    cal_hyst: dict[str, list[FloatArray]],
) -> list[LogMotion]:
    """Closed-loop motion of every trial, integrated together (vectorised over trials)."""
    v = spec.vehicle
    hull = SwayHull.from_vehicle(v)
    n = len(spec.trials)
    if n == 0:
        return []
    t_max = max(t.duration_s for t in spec.trials)
    grid = np.arange(0.0, t_max, GRID_DT_S)
    n_r = len(v.rings)
    flows: list[tuple[RingFlow, ...]] = []
    fy = np.zeros((n, n_r, grid.size))
    dfy = np.zeros_like(fy)
    fyz = np.zeros((n, n_r, grid.size, 2))
    dfyz = np.zeros_like(fyz)
    for i, tr in enumerate(spec.trials):
        t_rng = np.random.default_rng(rng.integers(2**63))
        rf = tuple(plate_flow(tr.plate, spec.tank, RING_X_M[r], t_rng) for r in range(n_r))
        flows.append(rf)
        for r in range(n_r):
            u, du = flow_and_rate(rf[r], grid)
            fyz[i, r], dfyz[i, r] = u, du
            fy[i, r], dfy[i, r] = u[:, 0], du[:, 0]
    am = spec.attitude
    trim = np.radians(rng.normal(0.0, 1.0, (n, 2)))
    roll = trim[:, :1] + oscillator(
        dfy.mean(axis=1), GRID_DT_S, am.roll_hz, am.roll_damping, am.roll_gain
    )
    pitch = trim[:, 1:] + oscillator(
        dfyz[:, 0, :, 1] - dfyz[:, -1, :, 1],
        GRID_DT_S,
        am.pitch_hz,
        am.pitch_damping,
        am.pitch_gain,
    )
    yaw = np.pi + np.radians(2.0) * np.sin(
        2 * np.pi * grid[None, :] / 60.0 + rng.uniform(0, 6.3, (n, 1))
    )
    quats = attitude_quaternions(roll, pitch, yaw, v.world_up)
    modes = np.array(
        [{"passive": PASSIVE, "pid": PID, "llff": LLFF}[t.controller] for t in spec.trials],
        dtype=np.int64,
    )
    big = float(2**v.adc_bits - 1)
    onboard_args: dict[str, list[FloatArray]] = {
        k: [] for k in ("slope", "offset", "hyst", "cs", "co", "zero", "ft", "fc")
    }
    for r, ring in enumerate(v.rings):
        rows: dict[str, list[FloatArray]] = {k: [] for k in onboard_args}
        for tr in spec.trials:
            el = electronics[tr.round][r]
            s = np.asarray(el.slope_counts_per_pa)
            o = np.asarray(el.offset_counts)
            h = hysteresis[tr.name][r]
            hc = cal_hyst[tr.calibration][r]
            rows["slope"].append(s)
            rows["offset"].append(o)
            rows["hyst"].append(h)
            # the vehicle's own calibration: close to the truth (fit of a clean calibration)
            rows["cs"].append(s * (1 + rng.normal(0, 0.003, s.size)))
            rows["co"].append(o + s * hc + rng.normal(0, 0.5, s.size))
            rows["zero"].append(h - hc + rng.normal(0, 0.3, s.size))
            ft = np.full(s.size, np.inf)
            fc = np.zeros(s.size)
            for f in tr.failures:
                if f.ring == ring.name:
                    ft[f.module - 1] = f.t_start_s
                    fc[f.module - 1] = {"rail_high": big, "rail_low": 0.0}.get(f.kind, np.nan)
            rows["ft"].append(ft)
            rows["fc"].append(fc)
        for k in onboard_args:
            onboard_args[k].append(np.stack(rows[k]))
    ob = Onboard(
        gamma=tuple(ring.gamma for ring in v.rings),
        alpha=tuple(ring.port_separation_rad for ring in v.rings),
        segment_m=tuple(ring.segment_length_m for ring in v.rings),
        slope=tuple(onboard_args["slope"]),
        offset=tuple(onboard_args["offset"]),
        hysteresis_pa=tuple(onboard_args["hyst"]),
        cal_slope=tuple(onboard_args["cs"]),
        cal_offset=tuple(onboard_args["co"]),
        zero_pa=tuple(onboard_args["zero"]),
        fail_t_s=tuple(onboard_args["ft"]),
        fail_code=tuple(onboard_args["fc"]),
        noise_counts=spec.noise.adc_counts,
        adc_bits=v.adc_bits,
        attitude_noise_rad=spec.noise.pose_angle_rad,
    )
    loop = simulate_loop(
        hull,
        grid,
        fy,
        dfy,
        fyz,
        dfyz,
        quats,
        modes,
        (spec.pid, spec.llff),
        CONTROLLER_EVERY,
        ob,
        rng,
    )
    out = []
    for i, tr in enumerate(spec.trials):
        m = grid < tr.duration_s
        out.append(
            LogMotion(
                grid[m],
                loop.y_m[i, m],
                loop.v_m_s[i, m],
                loop.a_m_s2[i, m],
                roll[i, m],
                pitch[i, m],
                yaw[i, m],
                flows[i],
                loop.command_force_n[i, m],
                tr.controller,
            )
        )
    return out


# --------------------------------------------------------------------------------------------
# Writing one log
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LogResult:
    """What was written for one log: file size and message counts per topic."""

    log: str
    duration_s: float
    size_bytes: int
    messages: dict[str, int]


def _interp(motion: LogMotion, name: str, t: FloatArray) -> FloatArray:
    return np.asarray(np.interp(t, motion.t_s, getattr(motion, name)), dtype=np.float64)


def _write_one(
    out_dir: Path,
    spec: CampaignSpec,
    log: str,
    duration: float,
    motion: LogMotion,
    electronics: list[RingElectronics],
    hyst: list[FloatArray],
    hyst_ref: list[FloatArray],
    failures: tuple[Failure, ...],
    plate: PlateRun | None,
    write_plate: bool,
    write_controller: bool,
    events: list[tuple[float, str]],
    log_start_ns: int,
    rng: np.random.Generator,
    encoding: str,
    summary: dict[str, Any],
) -> LogResult:
    v = spec.vehicle
    rates, noise = spec.rates, spec.noise
    name = log[: -len(".mcap")]
    truth_dir = out_dir / "truth" / name
    streams: list[Stream] = []
    starts_rings = rng.uniform(0.05, 0.6, len(v.rings))
    starts = rng.uniform(0.05, 0.6, 3)
    # --- rings
    for r, ring in enumerate(v.rings):
        t = sample_times(rng, starts_rings[r], duration, rates.pressure_hz, rates.pressure_jitter_s)
        t_ns = _to_ns(log_start_ns, t)
        t = (t_ns - log_start_ns) / 1e9
        roll, pitch, yaw = (_interp(motion, k, t) for k in ("roll", "pitch", "yaw"))
        q = attitude_quaternions(roll, pitch, yaw, v.world_up)
        g_b = gravity_body(q, v.world_up)
        u, du = flow_and_rate(motion.flows[r], t)
        vel = _interp(motion, "v_m_s", t)
        acc = _interp(motion, "a_m_s2", t)
        rel = np.stack([vel - u[:, 0], -u[:, 1]], axis=-1)
        drel = np.stack([acc - du[:, 0], -du[:, 1]], axis=-1)
        coef = ring_coefficients(
            body_relative(q, rel), body_relative(q, drel), v.radius_m, v.fluid_density_kg_m3, 0.1
        )
        fy, fz = ring_force(coef, v.radius_m, ring.segment_length_m)
        dyn = port_differences(coef, ring.gamma, ring.port_separation_rad)
        stat = static_dp(
            g_b,
            ring.gamma,
            ring.port_separation_rad,
            v.fluid_density_kg_m3,
            v.gravity_m_s2,
            v.radius_m,
        )
        counts = adc_counts(dyn + stat, electronics[r], hyst[r], v.adc_bits, rng)
        counts = apply_failures(counts, t, ring.name, failures, v.adc_bits)
        streams.append(Stream(ring.topic, "ring", t_ns, {"counts": counts}))
        phi, theta = roll_pitch(g_b)
        cols: dict[str, Any] = {"t_ns": t_ns, "fy_n": fy, "fz_n": fz}
        for j in range(N_MODES):
            cols[f"a{j + 1}"] = coef[:, j]
        for j in range(N_MODES):
            cols[f"b{j + 1}"] = coef[:, N_MODES + j]
        for k in range(ring.n_modules):
            cols[f"m{k + 1}_dynamic_pa"] = dyn[:, k]
            cols[f"m{k + 1}_static_pa"] = stat[:, k]
            cols[f"m{k + 1}_offset_pa"] = np.full(t.size, hyst[r][k] - hyst_ref[r][k])
        cols |= {
            "roll_rad": phi,
            "pitch_rad": theta,
            "gx": g_b[:, 0],
            "gy": g_b[:, 1],
            "gz": g_b[:, 2],
            "y_m": STATION_M[1] + _interp(motion, "y_m", t),
            "flow_y_m_s": u[:, 0],
            "flow_z_m_s": u[:, 1],
        }
        truth_dir.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.table(cols), truth_dir / f"{ring.name}.parquet", compression="zstd")
    # --- pose
    t = sample_times(
        rng, starts[0], duration, rates.pose_hz, rates.pose_jitter_s, rates.pose_dropout_per_s
    )
    t_ns = _to_ns(log_start_ns, t)
    t = (t_ns - log_start_ns) / 1e9
    n = t.size
    roll, pitch, yaw = (
        _interp(motion, k, t) + rng.normal(0.0, noise.pose_angle_rad, n)
        for k in ("roll", "pitch", "yaw")
    )
    q = attitude_quaternions(roll, pitch, yaw, v.world_up)
    pos = np.stack(
        [
            np.full(n, STATION_M[0]),
            STATION_M[1] + _interp(motion, "y_m", t),
            np.full(n, STATION_M[2]),
        ],
        axis=-1,
    ) + rng.normal(0.0, noise.pose_position_m, (n, 3))
    streams.append(
        Stream(
            spec_topics()["pose"],
            "pose",
            t_ns,
            {"position": pos, "orientation": q, "frame_id": "mocap"},
        )
    )
    # --- plate
    if write_plate:
        t = sample_times(rng, starts[1], duration, rates.plate_hz, 1e-4)
        t_ns = _to_ns(log_start_ns, t)
        t = (t_ns - log_start_ns) / 1e9
        pos_p = plate.position(t) if plate is not None else np.zeros(t.size)
        pos_p = pos_p + rng.normal(0.0, noise.plate_m, t.size)
        streams.append(Stream(spec_topics()["plate"], "plate", t_ns, {"position_m": pos_p}))
    # --- controller
    if write_controller:
        t = starts[2] + np.arange(0.0, duration - starts[2], 1 / rates.controller_hz)
        t_ns = _to_ns(log_start_ns, t)
        t = (t_ns - log_start_ns) / 1e9
        idx = np.clip(np.searchsorted(motion.t_s, t, side="right") - 1, 0, motion.t_s.size - 1)
        streams.append(
            Stream(
                spec_topics()["controller"],
                "controller",
                t_ns,
                {
                    "mode": [motion.mode] * t.size,
                    "setpoint_y_m": np.full(t.size, STATION_M[1]),
                    "command_force_n": motion.command_force_n[idx],
                },
            )
        )
    if events:
        ev_t = np.array([e[0] for e in events])
        streams.append(
            Stream(
                spec_topics()["events"],
                "event",
                _to_ns(log_start_ns, ev_t),
                {"label": [e[1] for e in events]},
            )
        )
    counts_by_topic = write_log(
        out_dir / log, streams, encoding, metadata={"generator": "llpipe synth", "log": name}
    )
    write_json(truth_dir / "summary.json", summary)
    return LogResult(log, duration, (out_dir / log).stat().st_size, counts_by_topic)


def spec_topics() -> dict[str, str]:
    """Topics of the generated logs: the SPEC 4.2 defaults."""
    return dict(DEFAULT_TOPICS)


# --------------------------------------------------------------------------------------------
# Manifest
# --------------------------------------------------------------------------------------------


def manifest_text(spec: CampaignSpec) -> str:
    """``campaign.toml`` of the campaign (SPEC 4.1); ``body_in_rigid_body`` absent (identity)."""
    v = spec.vehicle
    lines = [
        "# Example campaign written by `llpipe synth` (docs/synth.md).",
        f'name = "{spec.name}"',
        "",
        "[vehicle]",
        f"radius_m = {v.radius_m!r}",
        f"length_m = {v.length_m!r}",
        f"fluid_density_kg_m3 = {v.fluid_density_kg_m3!r}",
        f"gravity_m_s2 = {v.gravity_m_s2!r}",
        f"adc_bits = {v.adc_bits}",
        f"world_up = [{', '.join(repr(x) for x in v.world_up)}]",
    ]
    for ring in v.rings:
        lines += [
            "",
            "[[vehicle.rings]]",
            f'name = "{ring.name}"',
            f"segment_length_m = {ring.segment_length_m!r}",
            f"port_separation_rad = {ring.port_separation_rad!r}",
            f"module_angles_rad = [{', '.join(repr(a) for a in ring.module_angles_rad)}]",
        ]
    t = spec_topics()
    lines += ["", "[topics]"] + [
        f'{k} = "{t[k]}"' for k in ("pose", "plate", "controller", "events")
    ]
    lines.append("rings = { " + ", ".join(f'{r.name} = "{r.topic}"' for r in v.rings) + " }")
    for c in spec.calibrations:
        lines += ["", "[[calibration]]", f'name = "{c.name}"', f'log = "{c.log}"']
    for tr in spec.trials:
        lines += [
            "",
            "[[trial]]",
            f'name = "{tr.name}"',
            f'log = "{tr.log}"',
            f'calibration = "{tr.calibration}"',
            f'controller = "{tr.controller}"',
            f'disturbance = "{tr.disturbance}"',
        ]
        if tr.manifest_quiet_s is not None:
            a, b = tr.manifest_quiet_s
            lines.append(f"quiet_window_s = [{a!r}, {b!r}]")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# The campaign
# --------------------------------------------------------------------------------------------


def _electronics(spec: CampaignSpec, rng: np.random.Generator) -> list[list[RingElectronics]]:
    """Electronics per round and ring: ring 1 = Table 2, others plausible; later rounds drift."""
    k = [r.n_modules for r in spec.vehicle.rings]
    first: list[RingElectronics] = []
    for i, kk in enumerate(k):
        if i == 0 and kk == len(TABLE2_SLOPES):
            first.append(RingElectronics(TABLE2_SLOPES, TABLE2_OFFSETS, spec.noise.adc_counts))
        else:
            first.append(plausible_ring(rng, kk, spec.noise.adc_counts))
    rounds = [first]
    n_rounds = 1 + max([c.round for c in spec.calibrations] + [t.round for t in spec.trials])
    for _ in range(1, n_rounds):
        rounds.append([drifted(e, rng, 0.01, 3.0) for e in rounds[-1]])
    return rounds


def _sensor_truth(
    spec: CampaignSpec,
    el: list[RingElectronics],
    hyst: list[FloatArray],
    hyst_ref: list[FloatArray],
) -> list[dict[str, Any]]:
    out = []
    for r, ring in enumerate(spec.vehicle.rings):
        for k in range(ring.n_modules):
            s = el[r].slope_counts_per_pa[k]
            o = el[r].offset_counts[k]
            out.append(
                {
                    "ring": ring.name,
                    "module": k + 1,
                    "gamma_rad": ring.module_angles_rad[k],
                    "slope_counts_per_pa": s,
                    "offset_counts": o,
                    "calibration_offset_counts": o + s * float(hyst_ref[r][k]),
                    "hysteresis_pa": float(hyst[r][k]),
                    "offset_pa": float(hyst[r][k] - hyst_ref[r][k]),
                    "noise_counts": el[r].noise_counts,
                }
            )
    return out


def write_campaign(
    spec: CampaignSpec,
    output: str | Path,
    seed: int = 0,
    encoding: str = "json",
    force: bool = False,
) -> list[LogResult]:
    """Simulate ``spec`` and write the raw folder ``output`` (manifest, logs, truth/).

    The folder is built as a temporary sibling and moved into place at the end, so an
    interrupted run leaves nothing half-written.

    Raises:
        SynthError: ``output/campaign.toml`` exists and ``force`` is false, or a bad option.
    """
    out = Path(output)
    if encoding not in ("json", "ros2"):
        raise SynthError(f"--encoding must be json or ros2, got {encoding!r}")
    if (out / "campaign.toml").exists() and not force:
        raise SynthError(f"{out / 'campaign.toml'} exists; pass --force to overwrite the campaign")
    if out.exists() and not out.is_dir():
        raise SynthError(f"{out} exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.synth.", dir=out.parent))
    try:
        results = _build(spec, tmp, seed, encoding)
        write_text(tmp / "campaign.toml", manifest_text(spec))
        load_campaign(tmp / "campaign.toml")  # the manifest must load
        out.mkdir(parents=True, exist_ok=True)
        (out / "campaign.toml").unlink(missing_ok=True)
        if (out / "truth").exists():
            shutil.rmtree(out / "truth")
        for item in sorted(tmp.iterdir()):
            if item.name != "campaign.toml":
                item.replace(out / item.name)
        # the manifest last: its presence marks a complete campaign
        (tmp / "campaign.toml").replace(out / "campaign.toml")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return results


def _build(spec: CampaignSpec, out: Path, seed: int, encoding: str) -> list[LogResult]:
    rng = np.random.default_rng(seed)
    v = spec.vehicle
    electronics = _electronics(spec, rng)
    order = [c.name for c in spec.calibrations] + [t.name for t in spec.trials]
    # campaign order: each calibration followed by the trials of its round
    chrono: list[str] = []
    for c in spec.calibrations:
        chrono.append(c.name)
        chrono += [t.name for t in spec.trials if t.calibration == c.name]
    chrono += [n for n in order if n not in chrono]
    walks = [
        hysteresis_walk(
            rng,
            len(chrono),
            ring.n_modules,
            spec.noise.hysteresis_initial_pa,
            spec.noise.hysteresis_step_pa,
        )
        for ring in v.rings
    ]
    hyst = {name: [w[i] for w in walks] for i, name in enumerate(chrono)}
    trial_motion = _simulate_trials(spec, rng, electronics, hyst, hyst)
    motions: dict[str, LogMotion] = {
        t.name: m for t, m in zip(spec.trials, trial_motion, strict=True)
    }
    results: list[LogResult] = []
    t_log = 0.0
    by_name_cal = {c.name: c for c in spec.calibrations}
    by_name_trial = {t.name: t for t in spec.trials}
    for name in chrono:
        log_rng = np.random.default_rng(rng.integers(2**63))
        start_ns = EPOCH_NS + int(round(t_log * 1e9))
        if name in by_name_cal:
            c = by_name_cal[name]
            motion, duration = _calibration_motion(c, log_rng, len(v.rings))
            el = electronics[c.round]
            events: list[tuple[float, str]] = []
            if c.events:
                for h in motion.holds:
                    events += [(h["t_start_s"], "hold_start"), (h["t_end_s"], "hold_end")]
            summary = {
                "log": c.log,
                "kind": "calibration",
                "calibration": c.name,
                "seed": seed,
                "log_start_ns": start_ns,
                "sensors": _sensor_truth(spec, el, hyst[name], hyst[name]),
                "holds": [
                    {
                        "t_start_ns": start_ns + int(round(h["t_start_s"] * 1e9)),
                        "t_end_ns": start_ns + int(round(h["t_end_s"] * 1e9)),
                        "roll_rad": h["roll_rad"],
                        "pitch_rad": h["pitch_rad"],
                    }
                    for h in motion.holds
                ],
                "quiet_window": None,
                "disturbance_start_ns": None,
                "failures": [],
            }
            res = _write_one(
                out,
                spec,
                c.log,
                duration,
                motion,
                el,
                hyst[name],
                hyst[name],
                (),
                None,
                c.plate,
                False,
                events,
                start_ns,
                log_rng,
                encoding,
                summary,
            )
        else:
            tr = by_name_trial[name]
            motion = motions[name]
            duration = tr.duration_s
            el = electronics[tr.round]
            ref = hyst[tr.calibration]
            arrival = min(arrival_time_s(tr.plate, spec.tank, x) for x in RING_X_M)
            quiet = (0.6, tr.plate.t_on_s)  # all streams run by 0.6 s; plate starts at t_on
            events = []
            if tr.events:
                events = [
                    (quiet[0], "quiet_start"),
                    (quiet[1], "quiet_end"),
                    (tr.plate.t_on_s, "disturbance_start"),
                    (tr.plate.t_off_s, "disturbance_end"),
                ]
            summary = {
                "log": tr.log,
                "kind": "trial",
                "trial": tr.name,
                "calibration": tr.calibration,
                "controller": tr.controller,
                "disturbance": tr.disturbance,
                "seed": seed,
                "log_start_ns": start_ns,
                "sensors": _sensor_truth(spec, el, hyst[name], ref),
                "holds": [],
                "quiet_window": {
                    "t_start_ns": start_ns + int(round(quiet[0] * 1e9)),
                    "t_end_ns": start_ns + int(round(quiet[1] * 1e9)),
                },
                "plate": {
                    "frequency_hz": tr.plate.frequency_hz,
                    "amplitude_m": tr.plate.amplitude_m,
                    "t_on_ns": start_ns + int(round(tr.plate.t_on_s * 1e9)),
                    "t_off_ns": start_ns + int(round(tr.plate.t_off_s * 1e9)),
                },
                "disturbance_start_ns": start_ns + int(round(arrival * 1e9)),
                "disturbance_end_ns": start_ns + int(round(tr.plate.t_off_s * 1e9)),
                "failures": [
                    {
                        "ring": f.ring,
                        "module": f.module,
                        "kind": f.kind,
                        "t_start_ns": start_ns + int(round(f.t_start_s * 1e9)),
                    }
                    for f in tr.failures
                ],
                "setpoint_y_m": STATION_M[1],
            }
            res = _write_one(
                out,
                spec,
                tr.log,
                duration,
                motion,
                el,
                hyst[name],
                ref,
                tr.failures,
                tr.plate,
                True,
                True,
                events,
                start_ns,
                log_rng,
                encoding,
                summary,
            )
        results.append(res)
        t_log += duration + LOG_GAP_S
    return results
