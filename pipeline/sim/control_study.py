"""The closed-loop control study of docs/control-sim.md (Supp. Table 1, Fig. 4), over cells.

The configuration it runs on is read and checked by :mod:`pipeline.sim.control_config`.

A cell is one simulation: controller (pid, llff, sliding, adaptive, adaptive_ll), model form
(29a, 29b, 29c for sliding/adaptive; 37 for the adaptive lateral line; none for PID and LLFF,
which do not use a vehicle model), noise level (0.1, 0.3) and seed. The plant is always the
true hull (:class:`pipeline.sim.sway.SwayHull`: nonlinear drag with White's C_d(Re), added mass,
the oscillating flow of :class:`pipeline.sim.sway.OscillatingFlow`). Controllers update at
``rate_hz`` and hold their force between updates (zero-order hold), like the source's ODE45 runs
between control iterations. Two integrators advance the plant between updates:

- ``"ivp"`` (reference): scipy ``solve_ivp`` RK45 at rtol 1e-10, atol 1e-12, cell by cell;
- ``"rk4"`` (fast path): fixed-step RK4 with ``substeps`` steps per control period, all cells
  at once.

Noise (per seed, shared by every controller and noise level of that seed: common random
numbers): the lateral line gets Gaussian noise of std ``noise * mean |dP|`` on each module
(mean over the held hull's own readings, :func:`pipeline.sim.lateral_line.held_hull_readings`);
U^ and dU^/dt get white noise of std ``noise`` times the RMS of U and dU/dt; the model
coefficients m_a^, C^ and the lateral-line gain C_F^ start at ``true * (1 + noise * xi)``.

Sensing (``[sensing]``, :mod:`pipeline.sim.sensing`): with ``ideal`` LLFF and the adaptive
lateral line get the fit of those noisy readings; with ``estimator`` each of their cells turns
the same readings into counts (the example campaign's sensor model) and feeds forward what its
own :class:`pipeline.online.OnlineEstimator` returns, in a loop over those cells.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from scipy.integrate import solve_ivp

from pipeline.progress import progress
from pipeline.sim.control_config import ControlSimConfig
from pipeline.sim.controllers import PIDGains, llff_force, pid_force, pid_gains_from_bandwidth
from pipeline.sim.lateral_line import (
    SimulatedLateralLine,
    held_hull_readings,
    mean_pressure_magnitude,
)
from pipeline.sim.sensing import ESTIMATOR
from pipeline.sim.sliding import (
    FORM_29A,
    FORM_29B,
    FORM_29C,
    FORM_NAMES,
    SlidingGains,
    adaptation_rate,
    adaptive_ll_force,
    adaptive_ll_rate,
    regressor,
    sliding_force,
    sliding_state,
)
from pipeline.sim.vehicle_sensor import VehicleSensor

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

CONTROLLERS = ("pid", "llff", "sliding", "adaptive", "adaptive_ll")
PID, LLFF, SLIDING, ADAPTIVE, ADAPTIVE_LL = range(5)
#: form code of the adaptive lateral line (S(37)) and of the model-free PID / LLFF
FORM_37, FORM_NONE = 3, -1
MODEL_NAMES = (*FORM_NAMES, "37")

REF_RTOL = 1e-10
REF_ATOL = 1e-12


# --------------------------------------------------------------------------------------------
# design: gains and scales derived from the configuration


@dataclass(frozen=True)
class Design:
    """Gains and scales derived from the configuration (docs/control-sim.md, "Parameters").

    Attributes:
        pid: PD/PID gains (K_i = 0 for LLFF's PD part).
        sliding: sliding-mode gains (lambda = w_n, k_d = M lambda).
        c_true: "true" model coefficient C per form 29a, 29b, 29c: the describing-function
            linear drag (rho/2) C_d D L (8 a_d / (3 pi)) for 29a [N s/m], (rho/2) C_d D L for
            29b and 29c [N s^2/m^2], C_d at Re of the flow amplitude.
        gamma: adaptation weights [gamma_1, gamma_2, gamma_3] per form, shape (3, 3), each
            gamma_i = Phi_i,rms^2 / (M w_a^2) so that gamma_i Theta_i~^2 / 2 is an energy [J]
            (units: m^2/(s^2 kg) for m_a; m^2 for the linear C; m^4/(s^2 kg) for the
            quadratic C; s^2/kg for F_d).
        gamma_cf: adaptation weight of C_F^ in S(37b), F_rms^2 / (m w_a^2) [J].
        p_mean_pa: mean |dP| of the held hull's readings [Pa] (the noise reference).
        u_rms_m_s: RMS of U [m/s].
        du_rms_m_s2: RMS of dU/dt [m/s^2].
        f_rms_n: RMS of the held hull's hydrodynamic force [N].
        f_bound_n: peak unmodelled force bound [N].
    """

    pid: PIDGains
    sliding: SlidingGains
    c_true: FloatArray
    gamma: FloatArray
    gamma_cf: float
    p_mean_pa: float
    u_rms_m_s: float
    du_rms_m_s2: float
    f_rms_n: float
    f_bound_n: float


def lateral_line(cfg: ControlSimConfig) -> SimulatedLateralLine:
    """The study's simulated lateral line."""
    return SimulatedLateralLine(cfg.hull, cfg.rings, cfg.n_modes)


def design(cfg: ControlSimConfig) -> Design:
    """Gains from the stability conditions and bandwidths; noise and regressor scales."""
    h, fl = cfg.hull, cfg.flow
    inertia = h.mass_kg + h.added_mass_kg
    wn, wa = cfg.bandwidth_rad_s, cfg.adaptation_bandwidth_rad_s
    pid = pid_gains_from_bandwidth(
        inertia, wn, cfg.damping_ratio, cfg.integral_corner_ratio, cfg.f_max_n
    )
    a, w = fl.amplitude_m_s, fl.omega_rad_s
    cd = float(h.flow.drag_coefficient(a))
    c_quad = 0.5 * h.density_kg_m3 * cd * h.diameter_m * h.length_m
    c_lin = c_quad * 8.0 * a / (3.0 * math.pi)
    f_bound = h.flow_inertia_kg * w * a + c_quad * a * a
    sliding = SlidingGains(
        lambda_rad_s=wn,
        kd_n_s_m=inertia * wn,
        ks_n=cfg.switching_margin * f_bound,
        epsilon_m_s=wn * cfg.boundary_layer_m,
        f_max_n=cfg.f_max_n,
    )
    u_rms, du_rms = a / math.sqrt(2.0), a * w / math.sqrt(2.0)
    q_rms = a * a * math.sqrt(3.0 / 8.0)  # RMS of |U| U
    scale = inertia * wa * wa
    gamma = np.array(
        [
            [du_rms**2 / scale, u_rms**2 / scale, 1.0 / scale],
            [du_rms**2 / scale, q_rms**2 / scale, 1.0 / scale],
            [du_rms**2 / scale, q_rms**2 / scale, 1.0 / scale],
        ]
    )
    n_ref = max(1, int(round(cfg.duration_s * fl.frequency_hz))) / fl.frequency_hz
    line = lateral_line(cfg)
    dp = held_hull_readings(line, fl, n_ref, cfg.rate_hz)
    f_ref = line.force(dp)
    f_rms = float(np.sqrt(np.mean(f_ref**2)))
    return Design(
        pid=pid,
        sliding=sliding,
        c_true=np.array([c_lin, c_quad, c_quad]),
        gamma=gamma,
        gamma_cf=f_rms**2 / (h.mass_kg * wa * wa),
        p_mean_pa=mean_pressure_magnitude(dp),
        u_rms_m_s=u_rms,
        du_rms_m_s2=du_rms,
        f_rms_n=f_rms,
        f_bound_n=f_bound,
    )


# --------------------------------------------------------------------------------------------
# cells and their random draws


@dataclass(frozen=True)
class Cells:
    """The simulated cells, one entry each.

    Attributes:
        controller: index into :data:`CONTROLLERS`.
        form: model form (0, 1, 2 = 29a, 29b, 29c; 3 = 37; -1 = none).
        noise: noise / model-error level [-].
        seed: the seed value.
        seed_index: index of the seed in the draws.
    """

    controller: IntArray
    form: IntArray
    noise: FloatArray
    seed: IntArray
    seed_index: IntArray

    @property
    def n(self) -> int:
        """Number of cells."""
        return int(self.controller.size)

    def subset(self, index: npt.ArrayLike) -> Cells:
        """The cells at ``index``."""
        i = np.asarray(index)
        return Cells(
            self.controller[i], self.form[i], self.noise[i], self.seed[i], self.seed_index[i]
        )


def build_cells(cfg: ControlSimConfig) -> Cells:
    """Every (controller, form, noise, seed) cell of the study."""
    rows: list[tuple[int, int, float, int, int]] = []
    for si, seed in enumerate(cfg.seeds):
        for noise in cfg.noise_levels:
            rows.append((PID, FORM_NONE, noise, seed, si))
            rows.append((LLFF, FORM_NONE, noise, seed, si))
            for ctrl in (SLIDING, ADAPTIVE):
                for form in (FORM_29A, FORM_29B, FORM_29C):
                    rows.append((ctrl, form, noise, seed, si))
            rows.append((ADAPTIVE_LL, FORM_37, noise, seed, si))
    c, f, n, s, i = zip(*rows, strict=True)
    return Cells(
        np.array(c, dtype=np.int64),
        np.array(f, dtype=np.int64),
        np.array(n, dtype=np.float64),
        np.array(s, dtype=np.int64),
        np.array(i, dtype=np.int64),
    )


@dataclass(frozen=True)
class Draws:
    """Standard-normal draws per seed (shared by all cells of a seed).

    Attributes:
        lateral_line: shape (n_seeds, n_steps, n_rings, K).
        u: shape (n_seeds, n_steps), for U^.
        du: shape (n_seeds, n_steps), for dU^/dt.
        coefficients: shape (n_seeds, 3), for m_a^, C^ and C_F^.
    """

    lateral_line: FloatArray
    u: FloatArray
    du: FloatArray
    coefficients: FloatArray


def make_draws(cfg: ControlSimConfig) -> Draws:
    """Draws for every seed; deterministic in the seed values."""
    k = max(r.n_modules for r in cfg.rings)
    ll, u, du, co = [], [], [], []
    for seed in cfg.seeds:
        rng = np.random.default_rng(seed)
        co.append(rng.standard_normal(3))
        u.append(rng.standard_normal(cfg.n_steps))
        du.append(rng.standard_normal(cfg.n_steps))
        ll.append(rng.standard_normal((cfg.n_steps, len(cfg.rings), k)))
    return Draws(np.array(ll), np.array(u), np.array(du), np.array(co))


# --------------------------------------------------------------------------------------------
# sensors


def noise_std_pa(noise: npt.ArrayLike, dsg: Design) -> FloatArray:
    """Lateral-line noise std per module [Pa]: ``noise`` x mean |dP| of the held hull."""
    return np.asarray(np.asarray(noise, dtype=np.float64) * dsg.p_mean_pa, dtype=np.float64)


def flow_estimates(
    u: float,
    du: float,
    noise: npt.ArrayLike,
    dsg: Design,
    xi_u: npt.ArrayLike,
    xi_du: npt.ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """U^ [m/s] and dU^/dt [m/s^2]: truth plus white noise of ``noise`` x their RMS."""
    sigma = np.asarray(noise, dtype=np.float64)
    u_hat = u + sigma * dsg.u_rms_m_s * np.asarray(xi_u)
    du_hat = du + sigma * dsg.du_rms_m_s2 * np.asarray(xi_du)
    return np.asarray(u_hat, dtype=np.float64), np.asarray(du_hat, dtype=np.float64)


def vehicle_sensors(cfg: ControlSimConfig, cells: Cells) -> dict[int, VehicleSensor]:
    """With ``sensing = "estimator"``: a zeroed :class:`VehicleSensor` per LLFF and
    adaptive-lateral-line cell (by cell index); else none.

    The cells of one seed carry the same vehicle and ADC noise (common random numbers), and
    the pre-roll is the hull at rest, the same for all of them: it runs once per seed, and the
    seed's other cells start from a copy of the zeroed sensor (the same state to the bit)."""
    if cfg.sensing.mode != ESTIMATOR:
        return {}
    out = {}
    zeroed: dict[int, VehicleSensor] = {}
    k = max(r.n_modules for r in cfg.rings)
    for i in np.flatnonzero((cells.controller == LLFF) | (cells.controller == ADAPTIVE_LL)):
        seed = int(cells.seed[i])
        if seed not in zeroed:
            sensor = VehicleSensor(cfg.vehicle, cfg.sensing, seed, cfg.rate_hz)
            sensor.pre_roll(np.zeros((len(cfg.rings), k)))
            zeroed[seed] = copy.deepcopy(sensor)
        else:
            sensor = copy.deepcopy(zeroed[seed])
        out[int(i)] = sensor
    return out


# --------------------------------------------------------------------------------------------
# simulation


@dataclass(frozen=True)
class Trajectories:
    """Sampled closed-loop runs at the control instants t_k (and the end).

    Attributes:
        t_s: times [s], shape (n_steps + 1,).
        y_m: sway position [m], shape (n_cells, n_steps + 1).
        v_m_s: sway velocity [m/s], same shape.
        f_c_n: control force held over [t_k, t_k+1) [N], shape (n_cells, n_steps).
        theta_hat: final [m_a^, C^, F_d^] per cell, shape (n_cells, 3).
        cf_hat: C_F^ per cell at the end [-], shape (n_cells,).
    """

    t_s: FloatArray
    y_m: FloatArray
    v_m_s: FloatArray
    f_c_n: FloatArray
    theta_hat: FloatArray
    cf_hat: FloatArray


Advance = Callable[[FloatArray, FloatArray, FloatArray, float], tuple[FloatArray, FloatArray]]


def _rk4_advance(cfg: ControlSimConfig) -> Advance:
    h, fl = cfg.hull, cfg.flow
    dt = 1.0 / cfg.rate_hz
    n_sub = cfg.substeps

    def acc(v: FloatArray, t: float, f: FloatArray) -> FloatArray:
        return h.acceleration(v, fl.velocity(t), fl.acceleration(t), f)

    def advance(
        y: FloatArray, v: FloatArray, f: FloatArray, t0: float
    ) -> tuple[FloatArray, FloatArray]:
        step = dt / n_sub
        for i in range(n_sub):
            t = t0 + i * step
            k1y, k1v = v, acc(v, t, f)
            k2y, k2v = v + 0.5 * step * k1v, acc(v + 0.5 * step * k1v, t + 0.5 * step, f)
            k3y, k3v = v + 0.5 * step * k2v, acc(v + 0.5 * step * k2v, t + 0.5 * step, f)
            k4y, k4v = v + step * k3v, acc(v + step * k3v, t + step, f)
            y = y + step / 6.0 * (k1y + 2 * k2y + 2 * k3y + k4y)
            v = v + step / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        return y, v

    return advance


def _ivp_advance(cfg: ControlSimConfig) -> Advance:
    h, fl = cfg.hull, cfg.flow
    dt = 1.0 / cfg.rate_hz

    def advance(
        y: FloatArray, v: FloatArray, f: FloatArray, t0: float
    ) -> tuple[FloatArray, FloatArray]:
        y_new, v_new = np.empty_like(y), np.empty_like(v)
        for i in range(y.size):
            fi = float(f[i])

            def rhs(t: float, x: FloatArray, fi: float = fi) -> list[float]:
                a = h.acceleration(x[1], fl.velocity(t), fl.acceleration(t), fi)
                return [float(x[1]), float(a)]

            sol = solve_ivp(
                rhs,
                (t0, t0 + dt),
                [float(y[i]), float(v[i])],
                method="RK45",
                rtol=REF_RTOL,
                atol=REF_ATOL,
            )
            y_new[i], v_new[i] = sol.y[0, -1], sol.y[1, -1]
        return y_new, v_new

    return advance


def simulate(
    cfg: ControlSimConfig,
    cells: Cells,
    method: str = "rk4",
    draws: Draws | None = None,
    dsg: Design | None = None,
) -> Trajectories:
    """Run every cell in closed loop; ``method`` "rk4" (fast, batched) or "ivp" (reference).

    At each control instant t_k: the lateral line measures F_m from the state and the
    acceleration just before t_k (force F_c,k-1 still held; the new command cannot be in the
    pressure it is computed from), U^ and dU^/dt are read, every law computes its force, the
    adaptive estimates take one explicit Euler step of S(36) / S(37b), and the plant is
    advanced to t_k+1 with F_c,k held.
    """
    if method not in ("rk4", "ivp"):
        raise ValueError(f"unknown integration method {method!r}")
    d = dsg if dsg is not None else design(cfg)
    dr = draws if draws is not None else make_draws(cfg)
    advance = _rk4_advance(cfg) if method == "rk4" else _ivp_advance(cfg)
    h, fl = cfg.hull, cfg.flow
    line = lateral_line(cfg)
    n, n_steps, dt = cells.n, cfg.n_steps, 1.0 / cfg.rate_hz
    si = cells.seed_index
    sigma = cells.noise
    # every law is evaluated for every cell and the cell's own is picked; PID, LLFF and S(37)
    # cells carry a placeholder form (29c) for the model-based laws they do not use
    form = np.where((cells.form >= 0) & (cells.form <= FORM_29C), cells.form, FORM_29C)
    xi_c = dr.coefficients[si]
    theta = np.zeros((n, 3))
    theta[:, 0] = h.added_mass_kg * (1.0 + sigma * xi_c[:, 0])
    theta[:, 1] = d.c_true[form] * (1.0 + sigma * xi_c[:, 1])
    cf = 1.0 + sigma * xi_c[:, 2]
    gamma = d.gamma[form]
    noise_pa = noise_std_pa(sigma, d)
    is_adaptive = (cells.controller == ADAPTIVE)[:, None]
    is_ll = cells.controller == ADAPTIVE_LL
    pd_gains = replace(d.pid, ki_n_m_s=0.0)
    # the Froude-Krylov mass the corrected S(29a,b) models carry (0 for the source's forms)
    m_fk = h.flow.froude_krylov * h.flow.displaced_mass_kg()

    sensors = vehicle_sensors(cfg, cells)
    uses_ll = np.array(sorted(sensors), dtype=np.int64)

    y = np.full(n, cfg.initial_offset_m)
    v = np.zeros(n)
    f_prev = np.zeros(n)
    e_int = np.zeros(n)
    ys, vs = np.empty((n, n_steps + 1)), np.empty((n, n_steps + 1))
    fs = np.empty((n, n_steps))
    for k in progress(range(n_steps), label="control-sim", length=n_steps):
        t = k * dt
        ys[:, k], vs[:, k] = y, v
        u, du = float(fl.velocity(t)), float(fl.acceleration(t))
        # sensors
        a_prev = h.acceleration(v, u, du, f_prev)
        f_m = line.measure(v - u, a_prev - du, noise_pa, dr.lateral_line[si, k], du)
        if sensors:
            dp = line.noisy_readings(
                v[uses_ll] - u,
                a_prev[uses_ll] - du,
                noise_pa[uses_ll],
                dr.lateral_line[si[uses_ll], k],
                du,
            )
            for j, i in enumerate(uses_ll):
                f_m[i] = sensors[int(i)].force(k, dp[j])
        u_hat, du_hat = flow_estimates(u, du, sigma, d, dr.u[si, k], dr.du[si, k])
        # laws
        e, e_dot = -y, -v  # S(5): e_1 = y_d - y with y_d = 0
        st = sliding_state(y, v, d.sliding.lambda_rad_s)
        f_pid = pid_force(d.pid, e, e_dot, e_int)
        f_llff = llff_force(pd_gains, e, e_dot, f_m)
        f_sl = sliding_force(form, theta, h.mass_kg, v, st, u_hat, du_hat, d.sliding, m_fk)
        f_ad = sliding_force(form, theta, h.mass_kg, v, st, u_hat, du_hat, d.sliding, m_fk, False)
        f_all = adaptive_ll_force(cf, f_m, h.mass_kg, st, d.sliding)
        f = np.choose(cells.controller, [f_pid, f_llff, f_sl, f_ad, f_all])
        # adaptation (explicit Euler over the control period) and the PID integral
        phi = regressor(form, v, st, u_hat, du_hat)
        theta = theta + dt * np.where(is_adaptive, adaptation_rate(phi, st.s, gamma), 0.0)
        cf = cf + dt * np.where(is_ll, adaptive_ll_rate(st.s, f_m, d.gamma_cf), 0.0)
        e_int = e_int + e * dt
        fs[:, k] = f
        y, v = advance(y, v, f, t)
        f_prev = f
    ys[:, n_steps], vs[:, n_steps] = y, v
    t_s = np.arange(n_steps + 1, dtype=np.float64) * dt
    return Trajectories(t_s, ys, vs, fs, theta, cf)


# --------------------------------------------------------------------------------------------
# results


def cell_metrics(cfg: ControlSimConfig, cells: Cells, traj: Trajectories) -> pd.DataFrame:
    """Per-cell mean |y| / D and RMS y / D over t >= metric_start_s."""
    keep = traj.t_s >= cfg.metric_start_s
    err = traj.y_m[:, keep] / cfg.hull.diameter_m
    return pd.DataFrame(
        {
            "controller": [CONTROLLERS[c] for c in cells.controller],
            "form": cells.form,
            "noise": cells.noise,
            "seed": cells.seed,
            "mean_error_over_d": np.mean(np.abs(err), axis=1),
            "rms_error_over_d": np.sqrt(np.mean(err * err, axis=1)),
            "max_error_over_d": np.max(np.abs(err), axis=1),
        }
    )


def summary_table(per_cell: pd.DataFrame) -> pd.DataFrame:
    """Supp. Table 1: mean and spread over seeds per (model, controller, noise).

    PID and LLFF use no vehicle model, so each of their runs is listed under every model form
    29a, 29b and 29c (the same numbers), which lets each form be read as a complete comparison.
    """
    rows: list[dict[str, Any]] = []
    for model_code, model in enumerate(MODEL_NAMES):
        for ctrl in CONTROLLERS:
            if ctrl in ("pid", "llff"):
                if model == "37":
                    continue
                sel = per_cell[(per_cell.controller == ctrl) & (per_cell.form == FORM_NONE)]
            else:
                if (ctrl == "adaptive_ll") != (model == "37"):
                    continue
                sel = per_cell[(per_cell.controller == ctrl) & (per_cell.form == model_code)]
            for noise in sorted(float(x) for x in sel.noise.unique()):
                grp = sel[sel.noise == noise]
                rows.append(
                    {
                        "model": model,
                        "controller": ctrl,
                        "noise": noise,
                        "mean_error_over_d": float(grp.mean_error_over_d.mean()),
                        "mean_error_over_d_std": float(grp.mean_error_over_d.std(ddof=0)),
                        "rms_error_over_d": float(grp.rms_error_over_d.mean()),
                        "rms_error_over_d_std": float(grp.rms_error_over_d.std(ddof=0)),
                        "max_error_over_d": float(grp.max_error_over_d.mean()),
                        "seeds": int(grp.seed.nunique()),
                    }
                )
    return pd.DataFrame(rows)


@dataclass(frozen=True)
class StudyResult:
    """Everything the study produces.

    Attributes:
        config: the configuration run.
        design: the derived gains and scales.
        cells: the cells.
        trajectories: the closed-loop runs.
        per_cell: per-cell metrics.
        table: Supp. Table 1.
    """

    config: ControlSimConfig
    design: Design
    cells: Cells
    trajectories: Trajectories
    per_cell: pd.DataFrame
    table: pd.DataFrame


def run_study(cfg: ControlSimConfig, method: str = "rk4") -> StudyResult:
    """Simulate every cell and tabulate (deterministic for the configuration's seeds)."""
    d = design(cfg)
    cells = build_cells(cfg)
    traj = simulate(cfg, cells, method=method, dsg=d)
    per_cell = cell_metrics(cfg, cells, traj)
    return StudyResult(cfg, d, cells, traj, per_cell, summary_table(per_cell))
