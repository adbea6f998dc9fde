"""The example campaign: simulate it and write the raw folder (manifest, logs, truth/).

:func:`write_campaign` simulates a :class:`pipeline.sim.spec.CampaignSpec` and writes, into
one raw folder, ``campaign.toml`` (docs/manifest.md), one MCAP log per calibration and trial
(docs/ingest.md) and ``truth/<log>/`` (docs/synth.md; for tests and accuracy checks only).
Everything random comes from ``numpy.random.default_rng(seed)``; no wall clock enters the
output. The parts: :mod:`pipeline.sim.spec` (what is simulated), :mod:`pipeline.sim.scenes`
(motion of each log), :mod:`pipeline.sim.recording` (streams, sensors, MCAP and truth files).
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.config import Ring, Vehicle, load_campaign
from pipeline.io.atomic import staging, write_text
from pipeline.progress import progress
from pipeline.sim.absolute import (
    absolute_electronics,
    absolute_module_draws,
    atmospheric_tendency_pa_s,
)
from pipeline.sim.pressure_driver import RING_FORMATS
from pipeline.sim.recording import LogResult, record_log, spec_topics
from pipeline.sim.scenes import LogMotion, calibration_motion, simulate_trials
from pipeline.sim.sensors import (
    TABLE2_OFFSETS,
    TABLE2_SLOPES,
    Failure,
    ModuleState,
    RingElectronics,
    drifted,
    hysteresis_walk,
    plausible_ring,
)
from pipeline.sim.spec import (
    EPOCH_NS,
    LOG_GAP_S,
    RING_X_M,
    STATION_M,
    TABLE4_DEG,
    CampaignSpec,
    SynthError,
    default_campaign,
)
from pipeline.sim.wavegen import PlateRun, arrival_time_s

__all__ = ["CampaignSpec", "LogResult", "SynthError", "default_campaign", "write_campaign"]

FloatArray = npt.NDArray[np.float64]

# --------------------------------------------------------------------------------------------
# Manifest
# --------------------------------------------------------------------------------------------


#: ``processing.lowpass_hz`` of the absolute-sensor campaign's manifest [Hz]: the force's
#: content ends near 4 Hz (waves 0.3/0.6 Hz and their drag harmonics, tank turbulence to 3 Hz,
#: mixed by roll 0.55 Hz and pitch 0.7 Hz), where the order-4 forward-backward Butterworth at
#: 10 Hz passes within 4e-4; white noise keeps 9 % of its variance at 200 Hz (docs/synth.md
#: "Absolute-sensor campaign").
ABSOLUTE_LOWPASS_HZ = 10.0


def manifest_text(spec: CampaignSpec, ring_format: str = "counts") -> str:
    """``campaign.toml`` (docs/manifest.md); no ``body_in_rigid_body`` (identity). With the
    ``float32-pa`` ring format each ring gets its ``[topics.fields.rings.<ring>]`` mapping."""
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
        ] + _ring_extras(ring, v)
    t = spec_topics()
    lines += ["", "[topics]"] + [
        f'{k} = "{t[k]}"' for k in ("pose", "plate", "controller", "events")
    ]
    lines.append("rings = { " + ", ".join(f'{r.name} = "{r.topic}"' for r in v.rings) + " }")
    if ring_format == "float32-pa":  # std_msgs/msg/Float32MultiArray in Pa, no header
        for r in v.rings:
            lines += [
                "",
                f"[topics.fields.rings.{r.name}]",
                'values = "data"',
                'stamp = "log"',
                'unit = "Pa"',
            ]
    processing = []
    if spec.sensor is not None:  # the absolute modules' white noise: docs/synth.md
        processing.append(f"lowpass_hz = {ABSOLUTE_LOWPASS_HZ!r}")
    if spec.tank.axial_ratio != 0.0:  # the oblique wave's axial flow, known from the tank
        processing.append(f"flow_axial_ratio = {spec.tank.axial_ratio!r}")
    if processing:
        lines += ["", "[processing]", *processing]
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


def _ring_extras(ring: Ring, v: Vehicle) -> list[str]:
    """The optional per-ring keys (docs/manifest.md) that differ from their defaults."""
    out = []
    if ring.ports != 2:
        out.append(f"ports = {ring.ports}")
    if ring.x_m != 0.0:
        out.append(f"x_m = {ring.x_m!r}")
    if ring.radius_m != v.radius_m:
        out.append(f"radius_m = {ring.radius_m!r}")
    if ring.adc_bits != v.adc_bits:
        out.append(f"adc_bits = {ring.adc_bits}")
    return out


# --------------------------------------------------------------------------------------------
# The campaign
# --------------------------------------------------------------------------------------------


def _electronics(spec: CampaignSpec, rng: np.random.Generator) -> list[list[RingElectronics]]:
    """Electronics per round and ring: ring 1 = Table 2, others plausible; later rounds drift."""
    k = [r.n_modules for r in spec.vehicle.rings]
    first: list[RingElectronics] = []
    v = spec.vehicle
    for i, kk in enumerate(k):
        if spec.sensor is not None and v.rings[i].absolute:
            sensor = spec.sensor
            first.append(
                absolute_electronics(rng, kk, sensor, v.fluid_density_kg_m3, v.gravity_m_s2)
            )
        elif i == 0 and kk == len(TABLE2_SLOPES):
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
    state: list[ModuleState] | None = None,
    quiet_mid_s: float | None = None,
) -> list[dict[str, Any]]:
    out = []
    for r, ring in enumerate(spec.vehicle.rings):
        for k in range(ring.n_modules):
            s = el[r].slope_counts_per_pa[k]
            o = el[r].offset_counts[k]
            extra: dict[str, Any] = {}
            offset_pa = float(hyst[r][k] - hyst_ref[r][k])
            if state is not None:
                st = state[r]
                rate = float(st.zero_rate_pa_s[k])
                if quiet_mid_s is not None:
                    offset_pa += rate * quiet_mid_s
                extra = {
                    "noise_counts": float(st.noise_counts[k]),
                    "hysteresis_width_pa": float(st.loop_width_pa[k]),
                    "play_weight": st.play_weight,
                    "zero_drift_pa_per_s": rate,
                }
            out.append(
                extra
                | {
                    "ring": ring.name,
                    "module": k + 1,
                    "gamma_rad": ring.module_angles_rad[k],
                    "slope_counts_per_pa": s,
                    "offset_counts": o,
                    "calibration_offset_counts": o + s * float(hyst_ref[r][k]),
                    "hysteresis_pa": float(hyst[r][k]),
                    "offset_pa": offset_pa,
                }
                | ({} if extra else {"noise_counts": el[r].noise_counts})
            )
    return out


def write_campaign(
    spec: CampaignSpec,
    output: str | Path,
    seed: int = 0,
    encoding: str = "json",
    force: bool = False,
    ring_format: str = "counts",
) -> list[LogResult]:
    """Simulate ``spec`` and write the raw folder ``output`` (manifest, logs, truth/).

    The folder is built as a temporary sibling and moved into place at the end, so an
    interrupted run leaves nothing half-written.

    Raises:
        SynthError: ``output/campaign.toml`` exists and ``force`` is false, or a bad option.
    """
    out = Path(output)
    if ring_format not in RING_FORMATS:
        raise SynthError(
            f"--ring-format must be one of {', '.join(RING_FORMATS)}, got {ring_format!r}"
        )
    if encoding not in ("json", "ros2"):
        raise SynthError(f"--encoding must be json or ros2, got {encoding!r}")
    if ring_format == "float32-pa" and encoding != "ros2":
        raise SynthError("--ring-format float32-pa writes ROS 2 messages: add --encoding ros2")
    if (out / "campaign.toml").exists() and not force:
        raise SynthError(f"{out / 'campaign.toml'} exists; pass --force to overwrite the campaign")
    if out.exists() and not out.is_dir():
        raise SynthError(f"{out} exists and is not a folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.synth.", dir=out.parent))
    try:
        with staging(tmp, out):  # confined writes (pipeline.cli.writes_inside) land in out
            results = _build(spec, tmp, seed, encoding, ring_format)
            write_text(tmp / "campaign.toml", manifest_text(spec, ring_format))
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


def _log_durations(spec: CampaignSpec) -> dict[str, float]:
    """Duration of every log [s] (calibrations: 2 s lead, holds, rotations, 2 s tail)."""
    n = len(TABLE4_DEG)
    out = {c.name: 4.0 + n * c.hold_s + (n - 1) * c.rotation_s for c in spec.calibrations}
    return out | {t.name: t.duration_s for t in spec.trials}


@dataclass(frozen=True)
class _Realism:
    """Per log: module states, zero at the log start and the clock, for the realistic campaign."""

    state: dict[str, list[ModuleState]]
    zero_start: dict[str, list[FloatArray]]


def _realism(
    spec: CampaignSpec,
    chrono: list[str],
    walks: list[FloatArray],
    seed: int,
) -> _Realism | None:
    """Module imperfections of every log (docs/synth.md "Tank imperfections"), or None (clean).

    Drawn from their own generator (seed, 14) so that the clean campaign's random stream, and
    hence its motion and noise, is the same in both.
    """
    imp = spec.imperfections
    if imp is None:
        return None
    rng = np.random.default_rng([seed, 14])
    durations = _log_durations(spec)
    fss = imp.full_scale_span_pa
    rings = spec.vehicle.rings
    width = [imp.loop_width_pa * rng.uniform(*imp.width_spread, ring.n_modules) for ring in rings]
    noise = [
        spec.noise.adc_counts * np.exp(rng.normal(0.0, imp.module_noise_log_sd, ring.n_modules))
        for ring in rings
    ]
    tc = [rng.normal(0.0, imp.zero_tc_per_k, ring.n_modules) * fss for ring in rings]  # Pa/K
    last_step = [rng.normal(0.0, spec.noise.hysteresis_step_pa, r.n_modules) for r in rings]
    # absolute modules: their own width, noise and zero coefficient, and the atmosphere's
    # tendency read by all (pipeline/sim/absolute.py; a generator of their own, (seed, 15))
    atm = np.zeros(len(rings))
    if spec.sensor is not None:
        abs_rng = np.random.default_rng([seed, 15])
        tendency = atmospheric_tendency_pa_s(spec.sensor, abs_rng)
        for r, ring in enumerate(rings):
            if ring.absolute:
                width[r], noise[r], tc[r] = absolute_module_draws(
                    spec.sensor, abs_rng, ring.n_modules
                )
                atm[r] = tendency
    state: dict[str, list[ModuleState]] = {}
    zero: dict[str, list[FloatArray]] = {}
    t_campaign = 0.0
    for i, name in enumerate(chrono):
        cycle = durations[name] + LOG_GAP_S
        st, z0 = [], []
        for r in range(len(rings)):
            step = walks[r][i + 1] - walks[r][i] if i + 1 < len(chrono) else last_step[r]
            creep = step / cycle if imp.continuous_creep else np.zeros_like(step)
            thermal_rate = tc[r] * imp.tank_ramp_k_per_s + atm[r]  # Pa/s
            z0.append(np.asarray(walks[r][i] + thermal_rate * t_campaign, dtype=np.float64))
            st.append(
                ModuleState(
                    np.asarray(width[r], dtype=np.float64),
                    imp.play_weight,
                    np.asarray(creep + thermal_rate, dtype=np.float64),
                    np.asarray(noise[r], dtype=np.float64),
                )
            )
        state[name], zero[name] = st, z0
        t_campaign += cycle
    return _Realism(state, zero)


def _hold_mean_zero(
    real: _Realism | None, name: str, hyst: list[FloatArray], holds: list[dict[str, Any]]
) -> list[FloatArray]:
    """The zero a calibration fit on log ``name`` returns: its mean over the holds [Pa]."""
    if real is None or not holds:
        return hyst
    mid = float(np.mean([0.5 * (h["t_start_s"] + h["t_end_s"]) for h in holds]))
    return [
        z + st.zero_rate_pa_s * mid
        for z, st in zip(real.zero_start[name], real.state[name], strict=True)
    ]


def _build(
    spec: CampaignSpec, out: Path, seed: int, encoding: str, ring_format: str = "counts"
) -> list[LogResult]:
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
    trial_motion = simulate_trials(spec, rng, electronics, hyst, hyst)
    real = _realism(spec, chrono, walks, seed)
    imp = spec.imperfections
    clock = (0.0, 0.0) if imp is None else (imp.clock_offset_s, imp.clock_drift_ppm)
    zero = hyst if real is None else real.zero_start
    # the zero each calibration's fit absorbs (its mean over the holds), filled in campaign order
    cal_zero: dict[str, list[FloatArray]] = {}
    motions: dict[str, LogMotion] = {
        t.name: m for t, m in zip(spec.trials, trial_motion, strict=True)
    }
    results: list[LogResult] = []
    t_log = 0.0
    by_name_cal = {c.name: c for c in spec.calibrations}
    by_name_trial = {t.name: t for t in spec.trials}
    for name in progress(chrono, label="synth: writing logs", length=len(chrono)):
        log_rng = np.random.default_rng(rng.integers(2**63))
        start_ns = EPOCH_NS + int(round(t_log * 1e9))
        if name in by_name_cal:
            c = by_name_cal[name]
            heights = () if spec.sensor is None else spec.sensor.hold_heights_m
            if imp is None:
                motion, duration = calibration_motion(
                    c, log_rng, len(v.rings), hold_heights_m=heights
                )
            else:
                motion, duration = calibration_motion(
                    c,
                    log_rng,
                    len(v.rings),
                    imp.stir_m_s_per_rad_s,
                    imp.stir_decay_s,
                    hold_heights_m=heights,
                )
            el = electronics[c.round]
            cal_zero[name] = _hold_mean_zero(real, name, zero[name], motion.holds)
            st = None if real is None else real.state[name]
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
                "sensors": _sensor_truth(spec, el, zero[name], cal_zero[name], st),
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
            log, ref = c.log, cal_zero[name]
            failures: tuple[Failure, ...] = ()
            plate: PlateRun | None = None
            write_plate, write_controller = c.plate, False
        else:
            tr = by_name_trial[name]
            motion = motions[name]
            duration = tr.duration_s
            el = electronics[tr.round]
            ref = cal_zero[tr.calibration]
            st = None if real is None else real.state[name]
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
                if tr.quiet_after_s is not None:
                    events += [(tr.quiet_after_s[0], "quiet_start")]
            summary = {
                "log": tr.log,
                "kind": "trial",
                "trial": tr.name,
                "calibration": tr.calibration,
                "controller": tr.controller,
                "disturbance": tr.disturbance,
                "seed": seed,
                "log_start_ns": start_ns,
                "sensors": _sensor_truth(
                    spec, el, zero[name], ref, st, 0.5 * (quiet[0] + quiet[1])
                ),
                "holds": [],
                "quiet_window": {
                    "t_start_ns": start_ns + int(round(quiet[0] * 1e9)),
                    "t_end_ns": start_ns + int(round(quiet[1] * 1e9)),
                },
                "quiet_window_after": None
                if tr.quiet_after_s is None
                else {
                    "t_start_ns": start_ns + int(round(tr.quiet_after_s[0] * 1e9)),
                    "t_end_ns": start_ns + int(round(tr.quiet_after_s[1] * 1e9)),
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
            log, failures, plate = tr.log, tr.failures, tr.plate
            write_plate = write_controller = True
        res = record_log(
            out,
            spec,
            log,
            duration,
            motion,
            el,
            zero[name],
            ref,
            failures,
            plate,
            write_plate,
            write_controller,
            events,
            start_ns,
            log_rng,
            encoding,
            summary,
            st,
            clock,
            ring_format,
        )
        results.append(res)
        t_log += duration + LOG_GAP_S
    return results
