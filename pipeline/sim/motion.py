"""Vehicle motion in the tank: passive roll/pitch and the closed sway loop of a trial.

Roll and pitch are passive (the vehicle is passively stable, Supp. Discussion): each is a damped
linear oscillator about a small ballast trim,

    phi'' + 2 zeta_r w_r phi' + w_r^2 (phi - phi_0) = g_r dU_y/dt          (roll)
    theta'' + 2 zeta_p w_p theta' + w_p^2 (theta - theta_0) = g_p (dU_z,1 - dU_z,2)/dt  (pitch)

driven by the horizontal flow acceleration (the pressure-gradient force acts at the centre of
buoyancy, above the centre of gravity) and by the difference of the vertical flow between the
two rings (a pitching couple from the non-uniform wave). Roll resonates near 0.55 Hz, so the
high-frequency disturbance rolls the hull most (towards 30 degrees, Supp. Fig. 2a).

Sway is 1-DOF along world y (S(24), corrected), with the flow differing per ring: each ring's
strip (length l_r) feels the force of the shared hull-flow model
(:meth:`pipeline.physics.hydro.HullFlow.segment_force`) for its own flow, in body axes and
turned back to world y,

    (m + sum_r m_a,r) dv/dt = sum_r [(f_k rho pi R^2 l_r + m_a,r) dU_r/dt + F_vel,r(v - U_r)]_y
                              + F_c,

(the Froude-Krylov and added-mass inertia and the drag and lift of each strip), which for equal
flows and an upright hull is exactly :meth:`pipeline.sim.sway.SwayHull.acceleration`.
The controller runs at its own
rate (zero-order hold): PID S(15) or LLFF S(17) from :mod:`pipeline.sim.controllers`; LLFF feeds
forward the world-horizontal part of the force the vehicle estimates from its own simulated
sensor readings with the pipeline's physics (counts -> calibrated dP -> minus static -> minus
hysteresis -> Fourier fit). All cells (trials) are integrated together, vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt
from scipy import signal

from pipeline.physics.attitude import (
    quaternion_from_roll_pitch_yaw,
    quaternion_multiply,
    rotation_matrices,
)
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import batch_fit, fit, modes_for, module_readings
from pipeline.physics.hydro import HullFlow
from pipeline.physics.hydrostatics import static_reading
from pipeline.physics.sensor import counts_from_dp, dp_from_counts, quantise
from pipeline.sim.controllers import PIDGains, llff_force, pid_force
from pipeline.sim.field import FIT_MODES, body_relative_r, ring_coefficients
from pipeline.sim.sway import SwayHull

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

PASSIVE, PID, LLFF = 0, 1, 2
MODE_NAMES = {PASSIVE: "passive", PID: "pid", LLFF: "llff"}


@dataclass(frozen=True)
class AttitudeModel:
    """Passive roll/pitch oscillators (see module docstring).

    Attributes:
        roll_hz: roll natural frequency w_r / 2 pi [Hz].
        roll_damping: zeta_r [-].
        roll_gain: g_r, roll acceleration per unit flow acceleration [rad/m]; like the pitch
            gain, set so that the plate runs reach the source's roll operating region (about
            30 degrees at 0.6 Hz, Supp. Fig. 2a): it scales with 1 / G of the flow transfer
            (5.858 for G = 0.991, the source setting's 1.35 for G = 4.3; pitch 17.356 and 4.0).
        pitch_hz: pitch natural frequency [Hz].
        pitch_damping: zeta_p [-].
        pitch_gain: g_p [rad/m].
    """

    roll_hz: float = 0.55
    roll_damping: float = 0.12
    roll_gain: float = 5.858
    pitch_hz: float = 0.7
    pitch_damping: float = 0.15
    pitch_gain: float = 17.356


def oscillator(
    drive: npt.ArrayLike, dt_s: float, natural_hz: float, damping: float, gain: float
) -> FloatArray:
    """Response x of x'' + 2 zeta w x' + w^2 x = gain * drive, sampled every ``dt_s`` [s].

    Exact zero-order-hold discretisation, filtered along the last axis (starts at rest).
    """
    w = 2 * np.pi * natural_hz
    num, den = [gain], [1.0, 2 * damping * w, w * w]
    bd, ad, _ = signal.cont2discrete((num, den), dt_s, method="zoh")
    out: FloatArray = signal.lfilter(np.ravel(bd), ad, np.asarray(drive, np.float64), axis=-1)
    return out


@dataclass(frozen=True)
class Onboard:
    """What the vehicle's computer knows for LLFF, per cell and ring.

    Attributes:
        gamma: module azimuths per ring [rad], list of (K,) arrays.
        alpha: port separation per ring [rad].
        segment_m: segment length per ring [m].
        slope: true ADC slopes per ring, (cells, K) [counts/Pa].
        offset: true ADC offsets per ring, (cells, K) [counts].
        hysteresis_pa: true hysteresis offsets per ring, (cells, K) [Pa].
        cal_slope: slopes the vehicle uses (its calibration), (cells, K) [counts/Pa].
        cal_offset: offsets it uses, (cells, K) [counts].
        zero_pa: its hysteresis zeroing per ring, (cells, K) [Pa].
        fail_t_s: failure time per ring, (cells, K) [s] (inf: healthy); failed modules are
            detected and dropped (the recovery refit with fewer modes).
        fail_code: code a failed module reads per ring, (cells, K) (NaN: silent).
        noise_counts: ADC noise [counts].
        adc_bits: ADC resolution.
        attitude_noise_rad: rms error of the vehicle's attitude estimate [rad].
        absolute: per ring, one-port modules reading P(gamma_k) and the head of their depth
            (empty: all differential).
        x_m: per ring, axial position of the ring [m] (the absolute modules' head).
        radius_m: per ring, hull radius at the ring [m] (empty: the hull's).
        height_m: height of the reference point in the trials [m] (the station's).
    """

    gamma: tuple[FloatArray, ...]
    alpha: tuple[float, ...]
    segment_m: tuple[float, ...]
    slope: tuple[FloatArray, ...]
    offset: tuple[FloatArray, ...]
    hysteresis_pa: tuple[FloatArray, ...]
    cal_slope: tuple[FloatArray, ...]
    cal_offset: tuple[FloatArray, ...]
    zero_pa: tuple[FloatArray, ...]
    fail_t_s: tuple[FloatArray, ...]
    fail_code: tuple[FloatArray, ...]
    noise_counts: float
    adc_bits: int
    attitude_noise_rad: float
    absolute: tuple[bool, ...] = ()
    x_m: tuple[float, ...] = ()
    radius_m: tuple[float, ...] = ()
    height_m: float = 0.0


@dataclass(frozen=True)
class LoopResult:
    """Closed-loop trajectories on the simulation grid, each of shape (cells, T).

    Attributes:
        t_s: grid times [s], shape (T,).
        y_m: sway position (world y) [m].
        v_m_s: sway velocity [m/s].
        a_m_s2: sway acceleration [m/s^2].
        command_force_n: control force F_c held by the controller [N].
        measured_force_n: LLFF's lateral-line force estimate F_m [N] (NaN for other modes).
    """

    t_s: FloatArray
    y_m: FloatArray
    v_m_s: FloatArray
    a_m_s2: FloatArray
    command_force_n: FloatArray
    measured_force_n: FloatArray


def _onboard_force(
    ob: Onboard,
    hull: SwayHull,
    flows: tuple[HullFlow, ...],
    t_s: float,
    v: FloatArray,
    a: FloatArray,
    u: FloatArray,
    du: FloatArray,
    q: FloatArray,
    rng: np.random.Generator,
    hess: FloatArray | None = None,
) -> FloatArray:
    """LLFF's force estimate per cell [N] from simulated module readings at time ``t_s``."""
    r_true = rotation_matrices(q)
    g_true = -r_true[:, 2, :]  # R^T (-e_z): the generated worlds are Z-up
    tilt = rng.normal(0.0, ob.attitude_noise_rad, size=g_true.shape)
    g_meas = g_true + np.cross(tilt, g_true)
    g_meas /= np.linalg.norm(g_meas, axis=-1, keepdims=True)
    half = 0.5 * tilt  # the same small attitude error applied to the quaternion
    dq = np.concatenate([half, np.ones((half.shape[0], 1))], axis=-1)
    r_meas = rotation_matrices(quaternion_multiply(q, dq))
    total = np.zeros(v.shape)
    rho, g = hull.density_kg_m3, 9.81
    height = np.full(v.shape, ob.height_m)
    for ri in range(len(ob.gamma)):
        r_m = ob.radius_m[ri] if ob.radius_m else hull.radius_m
        ab = bool(ob.absolute[ri]) if ob.absolute else False
        x_r = ob.x_m[ri] if ob.x_m else 0.0

        def static(
            g_b: FloatArray, ri: int = ri, r_m: float = r_m, ab: bool = ab, x_r: float = x_r
        ) -> FloatArray:
            """What the ring's modules read of the hydrostatic field (H1 for absolute)."""
            return static_reading(g_b, height, ob.gamma[ri], ob.alpha[ri], rho, g, r_m, ab, x_r)

        rel = _relative(v, u[:, ri])
        drel = _relative(a, du[:, ri])
        h_ri = None if hess is None else hess[:, ri]
        coef = ring_coefficients(flows[ri], r_true, rel, drel, du[:, ri], h_ri)
        dp = module_readings(coef, ob.gamma[ri], ob.alpha[ri], ab)
        dp += static(g_true) + ob.hysteresis_pa[ri]
        counts = counts_from_dp(dp, ob.slope[ri], ob.offset[ri])
        counts = quantise(counts + rng.normal(0.0, ob.noise_counts, counts.shape), ob.adc_bits)
        failed = t_s >= ob.fail_t_s[ri]
        counts = np.where(failed, ob.fail_code[ri], counts)
        valid = ~failed  # the vehicle detects rail codes and silence and drops the module
        meas = dp_from_counts(counts, ob.cal_slope[ri], ob.cal_offset[ri])
        meas -= static(g_meas) + ob.zero_pa[ri]
        if failed.any():
            coef_fit = batch_fit(
                meas, valid, ob.gamma[ri], ob.alpha[ri], FIT_MODES, absolute=ab
            ).coefficients
        else:
            n_fit = modes_for(len(ob.gamma[ri]), FIT_MODES, ab) if ab else FIT_MODES
            coef_fit = fit(meas, ob.gamma[ri], ob.alpha[ri], n_fit, ab).coefficients
        fy, fz = ring_force(coef_fit, r_m, ob.segment_m[ri])
        # thrust is allocated in the world: the horizontal (world y) part of the body force
        total += np.nan_to_num(r_meas[:, 1, 1] * fy + r_meas[:, 1, 2] * fz)
    return total


def _relative(v: FloatArray, flow: FloatArray) -> FloatArray:
    """World hull-relative vector of a hull moving along world y at ``v`` in ``flow``.

    ``flow`` is world (y, up), shape (cells, 2), or (x, y, up), shape (cells, 3); the result
    has the same components: (v - U_y, -U_z) or (-U_x, v - U_y, -U_z).
    """
    if flow.shape[-1] == 3:
        return np.stack([-flow[..., 0], v - flow[..., 1], -flow[..., 2]], axis=-1)
    return np.stack([v - flow[..., 0], -flow[..., 1]], axis=-1)


def _subset(ob: Onboard, cells: npt.NDArray[np.int64]) -> Onboard:
    """The onboard data of some cells only."""

    def pick(xs: tuple[FloatArray, ...]) -> tuple[FloatArray, ...]:
        return tuple(x[cells] for x in xs)

    return replace(
        ob,
        slope=pick(ob.slope),
        offset=pick(ob.offset),
        hysteresis_pa=pick(ob.hysteresis_pa),
        cal_slope=pick(ob.cal_slope),
        cal_offset=pick(ob.cal_offset),
        zero_pa=pick(ob.zero_pa),
        fail_t_s=pick(ob.fail_t_s),
        fail_code=pick(ob.fail_code),
    )


def simulate_loop(
    hull: SwayHull,
    flows: tuple[HullFlow, ...],
    t_s: FloatArray,
    flow_y: FloatArray,
    flow_rate_y: FloatArray,
    flow_yz: FloatArray,
    flow_rate_yz: FloatArray,
    quaternions: FloatArray,
    modes: npt.NDArray[np.int64],
    gains: tuple[PIDGains, PIDGains],
    controller_every: int,
    onboard: Onboard,
    rng: np.random.Generator,
    position_noise_m: float = 2e-4,
    hessian_yz: FloatArray | None = None,
) -> LoopResult:
    """Integrate the sway loop of every cell on the uniform grid ``t_s`` [s].

    Args:
        hull: the hull (its rigid-body mass).
        flows: the hull-flow model per ring, coefficients stacked over cells
            (:meth:`pipeline.physics.hydro.HullFlow.stack`).
        t_s: uniform grid times, shape (T,) [s].
        flow_y: world horizontal flow per ring, (cells, rings, T) [m/s].
        flow_rate_y: its rate, (cells, rings, T) [m/s^2].
        flow_yz: world (y, up) flow per ring, (cells, rings, T, 2), or (x, y, up),
            (cells, rings, T, 3) [m/s] (for the field).
        flow_rate_yz: its rate, the same shape [m/s^2].
        quaternions: body-to-world attitude, (cells, T, 4).
        modes: controller per cell (PASSIVE, PID or LLFF), shape (cells,).
        gains: (PID gains, LLFF PD gains).
        controller_every: grid steps per controller tick (zero-order hold in between).
        onboard: the vehicle's sensing for LLFF.
        rng: random generator (measurement noise).
        position_noise_m: rms noise of the mocap position the controller uses [m].
        hessian_yz: the wave pressure's world Hessian per ring, (cells, rings, T, 3, 3), or its
            (d2p/dy dz, d2p/dz2), (cells, rings, T, 2) [Pa/m^2]
            (:func:`pipeline.sim.field.body_hessian`; None: uniform flows).
    """
    n_cells, n_rings, n_t = flow_y.shape
    dt = float(t_s[1] - t_s[0])
    seg = onboard.segment_m
    m_added = sum(
        np.asarray(f.added_mass_kg(s)) * np.ones(n_cells) for f, s in zip(flows, seg, strict=True)
    )
    m_tot = hull.mass_kg + m_added
    fk_mass = [f.froude_krylov * f.displaced_mass_kg(s) for f, s in zip(flows, seg, strict=True)]
    added = [np.asarray(f.added_mass_kg(s)) for f, s in zip(flows, seg, strict=True)]
    rot = rotation_matrices(quaternions)  # (cells, T, 3, 3)
    y = np.zeros(n_cells)
    v = np.zeros(n_cells)
    a = np.zeros(n_cells)
    f_c = np.zeros(n_cells)
    f_m = np.full(n_cells, np.nan)
    integral = np.zeros(n_cells)
    ys = np.empty((n_cells, n_t))
    vs = np.empty((n_cells, n_t))
    accs = np.empty((n_cells, n_t))
    fcs = np.empty((n_cells, n_t))
    fms = np.empty((n_cells, n_t))
    is_pid, is_llff = modes == PID, modes == LLFF
    any_llff = bool(is_llff.any())
    llff_cells = np.flatnonzero(is_llff)
    ob_llff = _subset(onboard, llff_cells)
    flows_llff = tuple(f.take(llff_cells) for f in flows)
    for i in range(n_t):
        if i % controller_every == 0:
            y_meas = y + rng.normal(0.0, position_noise_m, n_cells)
            e = -y_meas  # setpoint y_d = 0
            e_dot = -v
            integral += e * dt * controller_every
            f_pid = pid_force(gains[0], e, e_dot, integral)
            if any_llff:
                f_m = np.full(n_cells, np.nan)
                f_m[llff_cells] = _onboard_force(
                    ob_llff,
                    hull,
                    flows_llff,
                    float(t_s[i]),
                    v[llff_cells],
                    a[llff_cells],
                    flow_yz[llff_cells, :, i],
                    flow_rate_yz[llff_cells, :, i],
                    quaternions[llff_cells, i],
                    rng,
                    None if hessian_yz is None else hessian_yz[llff_cells, :, i],
                )
                f_ll = llff_force(gains[1], e, e_dot, np.nan_to_num(f_m))
            else:
                f_ll = np.zeros(n_cells)
            f_c = np.where(is_pid, f_pid, np.where(is_llff, f_ll, 0.0))
        r_i = rot[:, i]
        hydro = np.zeros(n_cells)
        for r in range(n_rings):
            rel = _relative(v, flow_yz[:, r, i])
            f_vel = flows[r].velocity_force(body_relative_r(r_i, rel), seg[r])
            # world y = R[1, 1] body y + R[1, 2] body z
            f_vel_y = r_i[:, 1, 1] * f_vel[:, 0] + r_i[:, 1, 2] * f_vel[:, 1]
            hydro += (fk_mass[r] + added[r]) * flow_rate_y[:, r, i] + f_vel_y
        a = (hydro + f_c) / m_tot
        ys[:, i], vs[:, i], accs[:, i], fcs[:, i] = y, v, a, f_c
        fms[:, i] = np.where(is_llff, f_m, np.nan)
        v = v + a * dt  # semi-implicit Euler
        y = y + v * dt
    return LoopResult(t_s, ys, vs, accs, fcs, fms)


def attitude_quaternions(
    roll: npt.ArrayLike, pitch: npt.ArrayLike, yaw: npt.ArrayLike, world_up: npt.ArrayLike
) -> FloatArray:
    """Body-to-world quaternions ``[x, y, z, w]`` of roll, pitch, yaw [rad] (ZYX)."""
    return quaternion_from_roll_pitch_yaw(roll, pitch, yaw, world_up)
