"""Motion of the vehicle in each log: hand-held calibration holds and the closed-loop trials.

Also the stream clocks (:func:`sample_times`): each stream samples at its own slightly skewed
rate with jitter and, for the mocap, dropouts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.physics.hydro import HullFlow
from pipeline.sim.field import ring_flow_model
from pipeline.sim.motion import (
    LLFF,
    PASSIVE,
    PID,
    Onboard,
    attitude_quaternions,
    oscillator,
    simulate_loop,
)
from pipeline.sim.sensors import RingElectronics
from pipeline.sim.spec import (
    CONTROLLER_EVERY,
    GRID_DT_S,
    RING_X_M,
    STATION_M,
    TABLE4_DEG,
    CalibrationSpec,
    CampaignSpec,
)
from pipeline.sim.sway import SwayHull
from pipeline.sim.wavegen import (
    RingFlow,
    flow_and_rate3,
    plate_flow,
    pressure_hessian_world,
    residual_flow,
)

FloatArray = npt.NDArray[np.float64]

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


def to_ns(log_start_ns: int, t_s: FloatArray) -> npt.NDArray[np.int64]:
    """Absolute, strictly increasing int64 times [ns] of log times ``t_s`` [s]."""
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
    """Grid motion of one log: times (T,), sway (T,), attitude (T,), flows per ring.

    ``dz_m`` (T,) [m] is the height of the reference point above the station (None: 0), the
    depth holds of an absolute-sensor calibration.
    """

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
    dz_m: FloatArray | None = None


#: Flow stirred per rad/s of manual rotation [m/s per rad/s] and its decay [s] in the clean
#: campaign (the hull's own wake only; the realistic values are in tank_imperfections.toml).
CLEAN_STIR_M_S_PER_RAD_S = 0.15
CLEAN_STIR_DECAY_S = 1.2


def calibration_motion(
    spec: CalibrationSpec,
    rng: np.random.Generator,
    n_rings: int,
    stir_m_s_per_rad_s: float = CLEAN_STIR_M_S_PER_RAD_S,
    stir_decay_s: float = CLEAN_STIR_DECAY_S,
    hold_heights_m: tuple[float, ...] = (),
) -> tuple[LogMotion, float]:
    """Hand-held holds joined by smooth manual rotations; returns the motion and duration.

    Each rotation stirs a sloshing flow of ``stir_m_s_per_rad_s`` x its mean rate [m/s] that
    decays with ``stir_decay_s`` [s] into the following hold. With ``hold_heights_m`` the
    hand also raises or lowers the hull during each rotation, hold i at height
    ``hold_heights_m[i % n]`` above the station (the depth holds of absolute modules; the
    move rides on the rotation, so the attitude still marks the holds).
    """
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
                flows[r].append(
                    residual_flow(
                        t, t + spec.rotation_s, stir_m_s_per_rad_s * speed, stir_decay_s, rng
                    )
                )
            t += spec.rotation_s
        holds.append(
            {
                "t_start_s": t,
                "t_end_s": t + spec.hold_s,
                "roll_rad": float(target[0]),
                "pitch_rad": float(target[1]),
            }
            | ({"dz_m": hold_heights_m[i % len(hold_heights_m)]} if hold_heights_m else {})
        )
        prev = target
        t += spec.hold_s
    duration = t + 2.0
    grid = np.arange(0.0, duration, GRID_DT_S)
    roll = np.full(grid.size, holds[0]["roll_rad"])
    pitch = np.full(grid.size, holds[0]["pitch_rad"])
    dz = np.full(grid.size, holds[0].get("dz_m", 0.0))
    for i in range(1, len(holds)):
        h0, h1 = holds[i - 1], holds[i]
        s = _smoothstep((grid - h0["t_end_s"]) / (h1["t_start_s"] - h0["t_end_s"]))
        on = grid >= h0["t_end_s"]
        roll = np.where(on, h0["roll_rad"] + s * (h1["roll_rad"] - h0["roll_rad"]), roll)
        pitch = np.where(on, h0["pitch_rad"] + s * (h1["pitch_rad"] - h0["pitch_rad"]), pitch)
        z0, z1 = h0.get("dz_m", 0.0), h1.get("dz_m", 0.0)
        dz = np.where(on, z0 + s * (z1 - z0), dz)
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
        dz if hold_heights_m else None,
    )
    return motion, duration


def simulate_trials(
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
    fyz = np.zeros((n, n_r, grid.size, 3))  # world (x, y, up)
    dfyz = np.zeros_like(fyz)
    hess = np.zeros((n, n_r, grid.size, 3, 3))
    for i, tr in enumerate(spec.trials):
        t_rng = np.random.default_rng(rng.integers(2**63))
        rf = tuple(plate_flow(tr.plate, spec.tank, RING_X_M[r], t_rng) for r in range(n_r))
        flows.append(rf)
        for r in range(n_r):
            u, du = flow_and_rate3(rf[r], grid)
            fyz[i, r], dfyz[i, r] = u, du
            hess[i, r] = pressure_hessian_world(rf[r], grid, v.fluid_density_kg_m3)
            fy[i, r], dfy[i, r] = u[:, 1], du[:, 1]
    am = spec.attitude
    trim = np.radians(rng.normal(0.0, 1.0, (n, 2)))
    roll = trim[:, :1] + oscillator(
        dfy.mean(axis=1), GRID_DT_S, am.roll_hz, am.roll_damping, am.roll_gain
    )
    pitch = trim[:, 1:] + oscillator(
        dfyz[:, 0, :, 2] - dfyz[:, -1, :, 2],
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
    onboard_args: dict[str, list[FloatArray]] = {
        k: [] for k in ("slope", "offset", "hyst", "cs", "co", "zero", "ft", "fc")
    }
    for r, ring in enumerate(v.rings):
        big = float(2**ring.adc_bits - 1)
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
        noise_counts=electronics[0][0].noise_counts,
        adc_bits=v.rings[0].adc_bits,
        attitude_noise_rad=spec.noise.pose_angle_rad,
        absolute=tuple(ring.absolute for ring in v.rings),
        x_m=tuple(ring.x_m for ring in v.rings),
        radius_m=tuple(ring.radius_m for ring in v.rings),
        height_m=STATION_M[2],
    )
    flows_per_ring = tuple(
        HullFlow.stack(
            [
                ring_flow_model(
                    spec.hydrodynamics, v, spec.tank, tr.plate, RING_X_M[r], v.rings[r].radius_m
                )
                for tr in spec.trials
            ]
        )
        for r in range(n_r)
    )
    loop = simulate_loop(
        hull,
        flows_per_ring,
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
        hessian_yz=hess,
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
