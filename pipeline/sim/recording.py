"""Recording one log: sample every stream, apply the sensor model, write the MCAP and truth/.

The truth is evaluated at exactly the logged sample times from the same state the messages
come from, so tests can compare stage outputs with it row by row.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.config import DEFAULT_TOPICS
from pipeline.io.atomic import write_json
from pipeline.io.mcap_write import Stream, write_log
from pipeline.physics.attitude import gravity_body, roll_pitch, rotation_matrices
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import module_readings
from pipeline.physics.hydro import HullFlow
from pipeline.physics.hydrostatics import height_m, ring_static_reading
from pipeline.sim.absolute import ring_mean_pressure_pa
from pipeline.sim.field import ring_coefficients, ring_flow_model
from pipeline.sim.motion import attitude_quaternions
from pipeline.sim.pressure_driver import reported_pa, sensor_truth_pa
from pipeline.sim.scenes import LogMotion, sample_times, to_ns
from pipeline.sim.sensors import (
    Failure,
    ModuleState,
    RingElectronics,
    adc_counts,
    apply_failures,
    imperfect_counts,
)
from pipeline.sim.spec import RING_X_M, STATION_M, CampaignSpec
from pipeline.sim.surface_truth import surface_force
from pipeline.sim.wavegen import PlateRun, flow_and_rate3, pressure_hessian_world

FloatArray = npt.NDArray[np.float64]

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
    """A grid quantity of ``motion`` linearly interpolated at times ``t`` [s]."""
    return np.asarray(np.interp(t, motion.t_s, getattr(motion, name)), dtype=np.float64)


def _true_position(motion: LogMotion, t: FloatArray) -> FloatArray:
    """World position of the reference point at times ``t`` [m], shape (T, 3): the station,
    the sway, and the height of the depth holds (``motion.dz_m``, along world z)."""
    dz = np.zeros(t.shape) if motion.dz_m is None else np.interp(t, motion.t_s, motion.dz_m)
    return np.stack(
        [
            np.full(t.shape, STATION_M[0]),
            STATION_M[1] + _interp(motion, "y_m", t),
            STATION_M[2] + dz,
        ],
        axis=-1,
    )


def record_log(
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
    sensor_state: list[ModuleState] | None = None,
    clock: tuple[float, float] = (0.0, 0.0),
    ring_format: str = "counts",
) -> LogResult:
    """Sample, encode and write one log and its ``truth/<log>/`` folder.

    Args:
        out_dir: raw folder being built.
        spec: the campaign (vehicle, rates, noise).
        log: log file name (``*.mcap``).
        duration: log duration [s].
        motion: the log's motion on the simulation grid (state, attitude, ring flows).
        electronics: ADC coefficients per ring.
        hyst: hysteresis offset per ring and module in this log [Pa].
        hyst_ref: hysteresis of the calibration log these coefficients come from [Pa].
        failures: module failures of this log.
        plate: the plate run (None: the plate is at rest).
        write_plate: write the plate stream.
        write_controller: write the controller stream.
        events: ``(time [s], label)`` for ``/events`` (none: no events topic).
        log_start_ns: absolute time of the log's start [ns].
        rng: this log's random generator (stream clocks, noise).
        encoding: ``json`` or ``ros2``.
        summary: the truth ``summary.json`` content (clock keys are added here).
        sensor_state: per ring, the realistic module imperfections (None: the clean sensor
            model, a constant offset ``hyst`` within the log).
        clock: (offset at the log start [s], drift [ppm]) of the pressure clock against the
            mocap clock: a pressure sample stamped t happened at mocap time
            t - offset - drift 1e-6 t.
        ring_format: ``counts`` (ADC codes, docs/ingest.md) or ``float32-pa`` (the rings as a
            pressure driver publishes them, :mod:`pipeline.sim.pressure_driver`; the truth's
            sensors gain the driver's gain and offset).
    """
    v = spec.vehicle
    rates, noise = spec.rates, spec.noise
    name = log[: -len(".mcap")]
    truth_dir = out_dir / "truth" / name
    streams: list[Stream] = []
    starts_rings = rng.uniform(0.05, 0.6, len(v.rings))
    starts = rng.uniform(0.05, 0.6, 3)
    offsets_s: list[FloatArray] = []
    models: list[HullFlow] = []
    first: dict[str, Any] = {}
    # --- rings
    for r, ring in enumerate(v.rings):
        t = sample_times(rng, starts_rings[r], duration, rates.pressure_hz, rates.pressure_jitter_s)
        t_ns = to_ns(log_start_ns, t)
        t_stamp = (t_ns - log_start_ns) / 1e9
        # the instant each sample was taken, on the mocap (log) clock
        off = clock[0] + clock[1] * 1e-6 * t_stamp
        offsets_s.append(off)
        t = t_stamp - off
        roll, pitch, yaw = (_interp(motion, k, t) for k in ("roll", "pitch", "yaw"))
        q = attitude_quaternions(roll, pitch, yaw, v.world_up)
        g_b = gravity_body(q, v.world_up)
        u, du = flow_and_rate3(motion.flows[r], t)  # world (x, y, up)
        vel = _interp(motion, "v_m_s", t)
        acc = _interp(motion, "a_m_s2", t)
        rel = np.stack([-u[:, 0], vel - u[:, 1], -u[:, 2]], axis=-1)
        drel = np.stack([-du[:, 0], acc - du[:, 1], -du[:, 2]], axis=-1)
        flow = ring_flow_model(spec.hydrodynamics, v, spec.tank, plate, RING_X_M[r], ring.radius_m)
        hess = pressure_hessian_world(motion.flows[r], t, v.fluid_density_kg_m3)
        coef = ring_coefficients(flow, rotation_matrices(q), rel, drel, du, hess)
        models.append(flow)
        if r == 0:
            first = {"t": t, "t_ns": t_ns, "rot": rotation_matrices(q), "v": vel, "a": acc}
        n_modes = flow.n_modes
        fy, fz = ring_force(coef, ring.radius_m, ring.segment_length_m)
        # one model for the sim and the inversion: the design matrix of the ring's modules
        dyn = module_readings(coef, ring.gamma, ring.port_separation_rad, ring.absolute)
        a0 = np.zeros(t.size)
        if ring.absolute:  # the field's mean term, which only absolute modules read (A2)
            a0 = ring_mean_pressure_pa(plate, spec.tank, RING_X_M[r], t, rel, v.fluid_density_kg_m3)
            dyn = dyn + a0[:, None]
        height = height_m(_true_position(motion, t), v.world_up)
        # absolute modules: the head of their depth below world height 0, (H1)
        stat = ring_static_reading(g_b, height, ring, v)
        if sensor_state is None:
            counts = adc_counts(dyn + stat, electronics[r], hyst[r], ring.adc_bits, rng)
            h_play = np.zeros_like(dyn)
            zero = np.broadcast_to(np.asarray(hyst[r]), dyn.shape)
        else:
            st = sensor_state[r]
            counts, h_play = imperfect_counts(
                dyn + stat, t, electronics[r], hyst[r], st, ring.adc_bits, rng
            )
            zero = np.asarray(hyst[r])[None, :] + st.zero_rate_pa_s[None, :] * t[:, None]
        counts = apply_failures(counts, t, ring.name, failures, ring.adc_bits)
        if ring_format == "float32-pa":
            pressure = reported_pa(counts, ring.adc_bits)
            streams.append(Stream(ring.topic, "ring_f32", t_ns, {"values": pressure}))
        else:
            streams.append(Stream(ring.topic, "ring", t_ns, {"counts": counts}))
        phi, theta = roll_pitch(g_b)
        cols: dict[str, Any] = {"t_ns": t_ns, "fy_n": fy, "fz_n": fz}
        if sensor_state is not None:
            cols["t_mocap_ns"] = log_start_ns + np.round(t * 1e9).astype(np.int64)
        if ring.absolute:
            cols["a0"] = a0
        for j in range(n_modes):
            cols[f"a{j + 1}"] = coef[:, j]
        for j in range(n_modes):
            cols[f"b{j + 1}"] = coef[:, n_modes + j]
        for k in range(ring.n_modules):
            cols[f"m{k + 1}_dynamic_pa"] = dyn[:, k]
            cols[f"m{k + 1}_static_pa"] = stat[:, k]
            cols[f"m{k + 1}_offset_pa"] = zero[:, k] - hyst_ref[r][k]
            if sensor_state is not None:
                cols[f"m{k + 1}_hysteresis_pa"] = h_play[:, k]
        cols |= {
            "roll_rad": phi,
            "pitch_rad": theta,
            "gx": g_b[:, 0],
            "gy": g_b[:, 1],
            "gz": g_b[:, 2],
            "y_m": STATION_M[1] + _interp(motion, "y_m", t),
            "flow_x_m_s": u[:, 0],
            "flow_y_m_s": u[:, 1],
            "flow_z_m_s": u[:, 2],
        }
        truth_dir.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.table(cols), truth_dir / f"{ring.name}.parquet", compression="zstd")
    # --- the vehicle: the pressure over the whole hull surface, at ring 1's samples
    if first:
        surface = (
            tuple(models), motion.flows, tuple(RING_X_M[: len(v.rings)]),
            tuple(ring.segment_length_m for ring in v.rings),
            tuple(ring.radius_m for ring in v.rings),
            plate, spec.tank, first["t"], first["v"], first["a"], first["rot"],
            v.fluid_density_kg_m3,
        )  # fmt: skip
        f_surf = surface_force(*surface)
        f_strip = surface_force(*surface, n_stations=1)  # the strip model: each ring's axis
        pq.write_table(
            pa.table(
                {
                    "t_ns": first["t_ns"],
                    "fy_n": f_surf[:, 0],
                    "fz_n": f_surf[:, 1],
                    "fy_strip_n": f_strip[:, 0],
                    "fz_strip_n": f_strip[:, 1],
                }
            ),
            truth_dir / "vehicle.parquet",
            compression="zstd",
        )
    # --- pose
    t = sample_times(
        rng, starts[0], duration, rates.pose_hz, rates.pose_jitter_s, rates.pose_dropout_per_s
    )
    t_ns = to_ns(log_start_ns, t)
    t = (t_ns - log_start_ns) / 1e9
    n = t.size
    roll, pitch, yaw = (
        _interp(motion, k, t) + rng.normal(0.0, noise.pose_angle_rad, n)
        for k in ("roll", "pitch", "yaw")
    )
    q = attitude_quaternions(roll, pitch, yaw, v.world_up)
    pos = _true_position(motion, t) + rng.normal(0.0, noise.pose_position_m, (n, 3))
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
        t_ns = to_ns(log_start_ns, t)
        t = (t_ns - log_start_ns) / 1e9
        pos_p = plate.position(t) if plate is not None else np.zeros(t.size)
        pos_p = pos_p + rng.normal(0.0, noise.plate_m, t.size)
        streams.append(Stream(spec_topics()["plate"], "plate", t_ns, {"position_m": pos_p}))
    # --- controller
    if write_controller:
        t = starts[2] + np.arange(0.0, duration - starts[2], 1 / rates.controller_hz)
        t_ns = to_ns(log_start_ns, t)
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
                "events",
                log_start_ns + np.round(ev_t * 1e9).astype(np.int64),  # exact, may coincide
                {"label": [e[1] for e in events]},
            )
        )
    counts_by_topic = write_log(
        out_dir / log, streams, encoding, metadata={"generator": "llpipe synth", "log": name}
    )
    all_off = np.concatenate(offsets_s) if offsets_s else np.zeros(1)
    if ring_format == "float32-pa":
        # each ring's driver zero is its own ADC's mid-scale code (an absolute ring's ADC is
        # wider than the vehicle's), as in reported_pa above
        bits = {ring.name: ring.adc_bits for ring in v.rings}
        summary = summary | {
            "sensors": [sensor_truth_pa(x, bits[x["ring"]]) for x in summary["sensors"]]
        }
    summary = summary | {
        "clock_offset_s": clock[0],
        "clock_drift_ppm": clock[1],
        "clock_offset_mean_s": float(np.mean(all_off)),
    }
    write_json(truth_dir / "summary.json", summary)
    return LogResult(log, duration, (out_dir / log).stat().st_size, counts_by_topic)


def spec_topics() -> dict[str, str]:
    """Topics of the generated logs: the docs/ingest.md defaults."""
    return dict(DEFAULT_TOPICS)
