"""The ``flow`` stage: the relative and ambient flow at each ring from its Fourier modes.

Method, equations and limits: docs/flow.md; the inversion :mod:`pipeline.physics.flow_inversion`
of the shared hull-flow model :mod:`pipeline.physics.hydro`; the output: docs/contracts.md
"flow".

Per ring, on the forces table's time base (the first ring's samples): the ring's fit (the
same :func:`pipeline.stages.forces.compute_forces` the forces stage runs), its force standard
errors from the forces table, the hull's motion from the ingest folder's pose (taken at the
pressure sample's instant on the mocap clock: its stamp minus the clock offset ``dynamic``
applied) and the attitude from the aligned table at the same instant. The model's KC is that
of the flow the ring sees: starting from the steady values, the disturbed part's ambient
acceleration amplitude over its dominant angular frequency gives U_m and KC = U_m / (f D),
three times over. The velocity terms of mode 1 (drag, lift) are removed with the velocity of
the previous pass (two passes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline import layout
from pipeline.config import Campaign, Ring, load_campaign
from pipeline.errors import StageError
from pipeline.estimation.flow import (
    axial_in_body,
    fill_gaps,
    fit_patterns,
    from_body,
    interp_quaternions,
    mean_removal_variance,
    near_change,
    plane_map,
    rotate_var,
    segment_means,
    to_body,
    to_world,
)
from pipeline.io.atomic import atomic_path, write_json
from pipeline.io.contracts import (
    Columns,
    read_dynamic,
    read_forces,
    read_forces_sidecar,
    read_ingest_table,
)
from pipeline.io.labels import Labels
from pipeline.io.parquet import write_columns
from pipeline.physics.attitude import rotation_matrices
from pipeline.physics.body_kinematics import body_kinematics
from pipeline.physics.flow_inversion import (
    ACCEL_LOWPASS_HZ,
    CROSSOVER_HZ,
    VELOCITY_SNR,
    InertiaInverse,
    complementary_velocity,
    dominant_frequency_hz,
    high_pass,
    high_pass_gain,
    integrate,
    iteration_gain,
    record_variance,
    split_m1_variance,
    start_variance,
    transition_variance,
    velocity_variance,
)
from pipeline.physics.hydro import HYDRODYNAMICS, MEASURED, HullFlow, keulegan_carpenter
from pipeline.physics.lowpass import lowpass, noise_gain

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

_NS = 1e-9
#: Band searched for the flow's dominant frequency [Hz].
FREQUENCY_BAND_HZ = (0.05, 5.0)
#: The velocity is not observable within this many time constants 1 / (2 pi f_c) of the
#: trial's ends, where the filter's start-up transients are [-].
EDGE_PERIODS = 3.0
#: The last pass may change the acceleration by at most this share of its RMS [-].
CONVERGENCE = 0.02
#: Passes of the KC and velocity-term iteration (module docstring).
_PASSES = 3


@dataclass(frozen=True)
class FlowResult:
    """Output of :func:`compute_flow`: the table's columns, a summary per ring, warnings."""

    table: Columns
    summary: dict[str, dict[str, Any]]
    warnings: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class RingInputs:
    """What the inversion of one ring needs, on the forces table's time base.

    Attributes:
        t_s: times [s] from the first sample (pressure clock).
        coefficients: the ring's fit ``[a_1..a_N, b_1..b_N]`` [Pa], (T, 2N), NaN where none.
        se_m1: standard errors of (b_1, a_1) [Pa], (T, 2).
        white_share: the share of var(m_1) that is white (module noise), (2,) [-]
            (:func:`budget_shares`; 0 without a budget: all of it then counts as following
            the flow).
        constant_share: its share constant in time (the quiet-window offset and the loop
            widths' floor), (2,) [-].
        rotation: R_wb at each sample's instant, (T, 3, 3) (NaN without a pose).
        body_velocity: the hull's world (y, z) velocity [m/s], (T, 2).
        body_acceleration: its world (y, z) acceleration [m/s^2], (T, 2).
        body_acceleration_se: its standard error per world axis (y, z) [m/s^2], (2,) (of the
            low-passed acceleration where the inversion low-passes it, F1).
        body_velocity_se: the velocity's, (2,) [m/s].
        disturbed: samples after the quiet window (for the amplitude and frequency), (T,).
        pattern: the ring fit's validity pattern per sample (one id per distinct set of
            valid modules, -1 without a fit), (T,): where it changes, so does the constant
            error of m_1 (F4).
        term_shares: each term of the forces budget that follows the flow (calibration,
            latency, hysteresis, model, drift, ...: :func:`budget_term_shares`) as its share
            of var(m_1), (2,) each [-]; only for the sidecar's ``se_budget`` (empty: one
            ``rest``).
    """

    t_s: FloatArray
    coefficients: FloatArray
    se_m1: FloatArray
    white_share: FloatArray
    constant_share: FloatArray
    rotation: FloatArray
    body_velocity: FloatArray
    body_acceleration: FloatArray
    body_acceleration_se: FloatArray
    body_velocity_se: FloatArray
    disturbed: BoolArray
    pattern: IntArray
    term_shares: dict[str, FloatArray] = field(default_factory=dict)


def invert_ring(
    inputs: RingInputs,
    hydrodynamics: str,
    ring: Ring,
    length_m: float,
    density_kg_m3: float,
    cutoff_hz: float = CROSSOVER_HZ,
    mode2: bool = False,
    lowpass_hz: float | None = ACCEL_LOWPASS_HZ,
    axial_ratio: float = 0.0,
) -> tuple[dict[str, FloatArray | BoolArray], dict[str, Any]]:
    """The flow columns of one ring (unprefixed names) and its summary (docs/flow.md);
    ``lowpass_hz`` the zero-phase low-pass of m_1 (F1; None: none); ``axial_ratio`` the
    ambient flow's world-x component per world-y one (the manifest's
    ``processing.flow_axial_ratio``, F3)."""
    t = inputs.t_s
    n_t = t.size
    fs = 1.0 / float(np.median(np.diff(t))) if n_t > 1 else math.nan
    if not cutoff_hz < 0.5 * fs:
        raise StageError(
            f"--crossover-hz: {cutoff_hz:g} Hz is not below the Nyquist frequency of the "
            f"{fs:g} Hz samples"
        )
    if lowpass_hz is not None and not 0 < lowpass_hz < 0.5 * fs:
        raise StageError(
            f"--lowpass-hz: {lowpass_hz:g} Hz is not between 0 and the Nyquist frequency of "
            f"the {fs:g} Hz samples"
        )
    rot = inputs.rotation
    a_world = inputs.body_acceleration
    c = inputs.coefficients
    n = c.shape[1] // 2
    m1 = np.stack([c[:, n], c[:, 0]], axis=-1)
    if lowpass_hz is not None:
        # (F1) m_1 and the hull's acceleration through the same zero-phase low-pass, per
        # stretch of valid samples (a gap never smears): the inversion is linear in both, so
        # g is the unfiltered estimate's low-pass; the hull acceleration's standard error is
        # that of its low-pass (``ring_inputs``: the filter's gain on the Savitzky-Golay noise)
        t_ns = np.round(t * 1e9).astype(np.int64)
        m1 = lowpass(m1, np.isfinite(m1), t_ns, lowpass_hz)
        a_world = lowpass(a_world, np.isfinite(a_world), t_ns, lowpass_hz)
    a_body = to_body(rot, a_world)
    m2 = np.stack([c[:, 1], c[:, n + 1]], axis=-1) if n >= 2 else np.zeros((n_t, 2))
    dist = inputs.disturbed if inputs.disturbed.any() else np.ones(n_t, bool)
    kc: float | None = None
    flow = HullFlow.build(hydrodynamics, ring.radius_m, length_m, density_kg_m3, kc=None)
    inv = InertiaInverse.of(flow)
    speed2, psi = inv.speed_from_mode2(m2)
    axis_world = np.nan_to_num(to_world(rot, np.stack([np.sin(psi), np.cos(psi)], axis=-1)))

    k = axial_ratio
    along = axial_in_body(rot)
    # the high-passed world-plane velocity and axial part of the last call (for V6)
    filtered: dict[str, FloatArray] = {}

    def velocity(w_body: FloatArray) -> FloatArray:
        """u in body axes (y, z), (F3): the integral is taken in the world's y-z plane (the
        tank's flow, with its axial part k w_y: :func:`from_body`) and turned back, the
        axial relative velocity k U_y added (the hull's own axial motion left out)."""
        w_plane = from_body(rot, w_body, k)
        g_plane = w_plane - a_world
        integral = integrate(fill_gaps(g_plane, t), t)
        if mode2:  # the sign of the mode-2 axis (that of v_rel = -u) from the integral
            u_plane = complementary_velocity(
                integral, np.nan_to_num(speed2), axis_world, fs, cutoff_hz
            )
        else:
            u_plane = high_pass(integral, fs, cutoff_hz)
        u_b = to_body(rot, u_plane)
        filtered["plane"] = u_plane
        if k != 0.0:
            ambient_y = integrate(fill_gaps(w_plane[:, :1], t), t)
            u_x = k * high_pass(ambient_y, fs, cutoff_hz)
            u_b = u_b + u_x * along
            filtered["axial"] = u_x
        return np.where(np.isfinite(g_plane), u_b, np.nan)

    w_body = inv.ambient_acceleration(m1, a_body)
    f_d = math.nan
    for _ in range(_PASSES):
        u_body = velocity(w_body)
        u_world = to_world(rot, u_body)
        f_d = dominant_frequency_hz(
            np.where(dist[:, None], to_world(rot, w_body), 0.0),
            fs,
            FREQUENCY_BAND_HZ,
            integrate_once=True,
        )
        u_amb = u_world + inputs.body_velocity  # KC of the ambient horizontal flow
        amp = math.sqrt(2.0) * float(np.sqrt(np.nanmean(u_amb[dist, 0] ** 2)))
        if math.isfinite(f_d) and math.isfinite(amp) and amp > 0:
            kc = keulegan_carpenter(amp, f_d, 2 * ring.radius_m)
            flow = HullFlow.build(hydrodynamics, ring.radius_m, length_m, density_kg_m3, kc=kc)
            inv = InertiaInverse.of(flow)
        w_prev = w_body
        w_body = inv.ambient_acceleration(m1, a_body, np.nan_to_num(-u_body))
    # the passes are a fixed-point iteration through the velocity terms of mode 1: where they
    # outweigh its inertia (a drag-dominated flow) it need not converge, and nothing is stated
    change = float(np.sqrt(np.nanmean((w_body - w_prev) ** 2)))
    converged = bool(change <= CONVERGENCE * float(np.sqrt(np.nanmean(w_body**2))))
    # the errors of m_1 constant in time (the offsets, the widths' floor) are a constant
    # error of g, which the relative-flow acceleration's mean over the trial removes (F4): in
    # the world's plane, where the flow's mean acceleration is zero (in body axes it is not:
    # a roll in phase with the heave rectifies it)
    w_plane = from_body(rot, w_body, k)
    w_plane = w_plane - segment_means(w_plane - a_world, inputs.pattern)
    w_body = to_body(rot, w_plane, k)
    g_body = w_body - a_body
    u_body = velocity(w_body)
    w_world = to_world(rot, w_body)
    u_amb = to_world(rot, u_body) + inputs.body_velocity
    white, constant, rest = split_m1_variance(
        inputs.se_m1**2, inputs.white_share, inputs.constant_share
    )
    # the white part through the low-pass (its noise gain) for the acceleration; the velocity's
    # random walk (V1) is set by the noise's spectrum at low frequency, which the low-pass
    # keeps: its per-sample variance before the filter
    white_unfiltered = white
    if lowpass_hz is not None:
        white = white * noise_gain(lowpass_hz, fs)
    var_a_world = np.broadcast_to(inputs.body_acceleration_se**2, (n_t, 2))
    var_a_body = rotate_var(rot, np.asarray(var_a_world), world=False)
    var_w, var_g = inv.acceleration_variance(white + rest, var_a_body)
    # (F4') the mean removal's own bias, (u(end) - u(start)) / T per run, in the world plane
    if math.isfinite(f_d) and f_d > 0:
        var_f4 = mean_removal_variance(filtered["plane"], t, inputs.pattern, 1.0 / f_d)
        var_f4_body = rotate_var(rot, var_f4, world=False)
        var_w, var_g = var_w + var_f4_body, var_g + var_f4_body
    se_g = np.sqrt(var_g)
    se_w_world = np.sqrt(rotate_var(rot, var_w, world=True))
    var_v_world = np.broadcast_to(inputs.body_velocity_se**2, (n_t, 2))
    var_v_body = rotate_var(rot, np.asarray(var_v_world), world=False)
    # (V7) the integral runs in the world plane (F3): g's errors are carried there and back
    var_u = velocity_variance(
        inv, white_unfiltered, rest, var_v_body, fs, cutoff_hz, f_d, u_body, plane_map(rot, k)
    )
    var_u = var_u + transition_variance(np.where(dist[:, None], u_body, 0.0), fs, cutoff_hz)
    # (V6) the finite record's defect, where the high-passes act: the world plane and the
    # axial part, turned into body axes (a body component holds the flow's products with the
    # attitude, whose slow content is real, not the filter's)
    var_rec = np.broadcast_to(record_variance(filtered["plane"], fs, cutoff_hz, dist), (n_t, 2))
    var_u = var_u + rotate_var(rot, np.asarray(var_rec), world=False)
    # (V8) the high-pass's response to the flow's own start and end (a displacement step of
    # unknown size where the flow switches on), likewise in the plane and the axial part
    var_u = var_u + rotate_var(
        rot, start_variance(filtered["plane"], fs, cutoff_hz, f_d, dist), world=False
    )
    if "axial" in filtered:
        var_ax = record_variance(filtered["axial"], fs, cutoff_hz, dist)
        var_ax = var_ax + start_variance(filtered["axial"], fs, cutoff_hz, f_d, dist)
        var_u = var_u + var_ax * along**2
    se_u = np.sqrt(var_u)
    se_u_world = np.sqrt(rotate_var(rot, var_u, world=True))
    terms = _budget_terms(
        inv, inputs, white, white_unfiltered, rest, var_a_body, var_v_body,
        var_f4_body if math.isfinite(f_d) and f_d > 0 else np.zeros((n_t, 2)),
        fs, cutoff_hz, f_d, u_body, rot, k, dist, filtered,
    )  # fmt: skip
    finite = np.isfinite(g_body).all(axis=1) & np.isfinite(se_g).all(axis=1)
    acc_ok = np.asarray(finite & converged, dtype=bool)
    settle = EDGE_PERIODS / (2 * math.pi * cutoff_hz)  # the high-pass's transients
    edge = (t - t[0] >= settle) & (t[-1] - t >= settle)
    # a step in the flow itself (the disturbance starting after the quiet window) starts
    # transients the high-pass takes as long as at the ends to forget (a step of m_1's
    # constant error where the fit's pattern changes is removed with g's mean per pattern)
    onset = np.asarray(inputs.disturbed, dtype=np.int64)
    edge &= ~near_change(t, onset, settle)
    snr_ok = np.hypot(*u_body.T) > VELOCITY_SNR * np.hypot(*se_u.T)
    vel_ok = np.asarray(acc_ok & edge & snr_ok & bool(f_d > 2 * cutoff_hz), dtype=bool)
    amb_ok: BoolArray = vel_ok & np.isfinite(u_amb).all(axis=1)

    def put(x: FloatArray, ok: BoolArray) -> FloatArray:
        return np.where(ok[:, None], x, np.nan)

    cols: dict[str, FloatArray | BoolArray] = {}
    for name, x, se, ok in (
        ("rel_accel", g_body, se_g, acc_ok),
        ("rel_flow", u_body, se_u, vel_ok),
        ("flow_accel_world", w_world, se_w_world, acc_ok),
        ("flow_world", u_amb, se_u_world, amb_ok),
    ):
        unit = "m_s2" if "accel" in name else "m_s"
        xs, ses = put(x, ok), put(se, ok)
        cols[f"{name}_y_{unit}"] = xs[:, 0]
        cols[f"{name}_z_{unit}"] = xs[:, 1]
        cols[f"{name}_y_se_{unit}"] = ses[:, 0]
        cols[f"{name}_z_se_{unit}"] = ses[:, 1]
        cols[f"{name}_observable"] = ok
    sq = np.sum(u_body[dist] ** 2, axis=1)
    sq = sq[np.isfinite(sq)]
    speed = math.sqrt(2.0 * float(sq.mean())) if sq.size else math.nan
    gain = iteration_gain(inv, speed, f_d)
    summary = _summary(u_amb, amb_ok & dist, f_d, kc, flow) | {
        "converged": converged,
        "iteration_gain": gain if math.isfinite(gain) else None,
        "se_budget": {
            "rel_accel": _shares(terms["rel_accel"], var_g, acc_ok & dist),
            "flow_accel_world": _shares(
                {name: rotate_var(rot, v, world=True) for name, v in terms["accel_w"].items()},
                rotate_var(rot, var_w, world=True),
                acc_ok & dist,
            ),
            "rel_flow": _shares(terms["rel_flow"], var_u, vel_ok & dist),
        },
    }
    return cols, summary


def _budget_terms(
    inv: InertiaInverse,
    inputs: RingInputs,
    white: FloatArray,
    white_unfiltered: FloatArray,
    rest: FloatArray,
    var_a_body: FloatArray,
    var_v_body: FloatArray,
    var_f4_body: FloatArray,
    fs: float,
    cutoff_hz: float,
    f_d: float,
    u_body: FloatArray,
    rot: FloatArray,
    k: float,
    dist: BoolArray,
    filtered: dict[str, FloatArray],
) -> dict[str, dict[str, FloatArray]]:
    """The stated variances' terms, each (T, 2) (docs/flow.md "The budget of the stated
    SE"): by linearity, the same calls as :func:`invert_ring` with one input at a time; for
    ``rel_accel`` (g), ``accel_w`` (w, body axes) and ``rel_flow`` (u). Their sums are the
    stated variances (tests/stages/test_flow_stage.py)."""
    zero = np.zeros_like(white)
    rest_total = np.asarray(np.sum(list(inputs.term_shares.values()), axis=0))
    parts: dict[str, FloatArray] = {}
    for name, share in inputs.term_shares.items():
        parts[name] = rest * np.where(
            rest_total > 0, share / np.where(rest_total > 0, rest_total, 1), 0
        )
    if not parts:
        parts["rest"] = rest
    g: dict[str, FloatArray] = {}
    w: dict[str, FloatArray] = {}
    for name, var_m1, var_a in (
        ("noise", white, zero),
        *((n, v, zero) for n, v in parts.items()),
        ("mocap", zero, var_a_body),
    ):
        w[name], g[name] = inv.acceleration_variance(var_m1, var_a)
    g["f4_mean_removal"] = w["f4_mean_removal"] = var_f4_body
    amap = plane_map(rot, k)

    def vv(var_white: FloatArray, var_rest: FloatArray, var_v: FloatArray) -> FloatArray:
        return velocity_variance(
            inv, var_white, var_rest, var_v, fs, cutoff_hz, f_d, np.zeros_like(u_body), amap
        )

    u: dict[str, FloatArray] = {"V1_noise": vv(white_unfiltered, zero, zero)}
    u |= {f"V3_{n}": vv(zero, v, zero) for n, v in parts.items()}
    u["V2_mocap"] = vv(zero, zero, var_v_body)
    loss = 1.0 - float(high_pass_gain(f_d, cutoff_hz)) if f_d > 0 else math.nan
    u["V4_hp_loss"] = (loss * u_body) ** 2
    u["V5_transition"] = np.broadcast_to(
        transition_variance(np.where(dist[:, None], u_body, 0.0), fs, cutoff_hz), (len(dist), 2)
    )
    rec = np.broadcast_to(record_variance(filtered["plane"], fs, cutoff_hz, dist), (len(dist), 2))
    u["V6_record"] = rotate_var(rot, np.asarray(rec), world=False)
    u["V8_start"] = rotate_var(
        rot, start_variance(filtered["plane"], fs, cutoff_hz, f_d, dist), world=False
    )
    if "axial" in filtered:
        along2 = axial_in_body(rot) ** 2
        u["V6_record"] = (
            u["V6_record"] + record_variance(filtered["axial"], fs, cutoff_hz, dist) * along2
        )
        u["V8_start"] = (
            u["V8_start"] + start_variance(filtered["axial"], fs, cutoff_hz, f_d, dist) * along2
        )
    return {"rel_accel": g, "accel_w": w, "rel_flow": u}


def _shares(
    terms: dict[str, FloatArray], total: FloatArray, ok: BoolArray
) -> dict[str, dict[str, float] | None]:
    """Per component: each term's share of the mean stated variance over the samples ``ok``
    (flagged, disturbed part) and the RMS standard error ``se_rms`` [m/s or m/s^2]."""
    out: dict[str, dict[str, float] | None] = {}
    for j, c in enumerate("yz"):
        sel = ok & np.isfinite(total[:, j])
        mean = float(np.mean(total[sel, j])) if sel.any() else 0.0
        if not mean > 0:
            out[c] = None
            continue
        rec = {n: float(np.nanmean(v[sel, j])) / mean for n, v in terms.items()}
        out[c] = rec | {"se_rms": math.sqrt(mean)}
    return out


def _summary(
    u_world: FloatArray, ok: BoolArray, f_d: float, kc: float | None, flow: HullFlow
) -> dict[str, Any]:
    """Amplitude (sqrt 2 RMS of the speed), dominant frequency and direction (principal axis,
    degrees from world +y towards +z, in [-90, 90)) of the ambient flow where observable."""
    u = u_world[ok]
    out: dict[str, Any] = {
        "dominant_frequency_hz": f_d if math.isfinite(f_d) else None,
        "kc": kc,
        "added_mass_coefficient": float(np.asarray(flow.added_mass_coefficient)),
        "observable_fraction": float(ok.mean()) if ok.size else 0.0,
        "amplitude_m_s": None,
        "direction_deg": None,
    }
    if u.shape[0] >= 3:
        out["amplitude_m_s"] = float(math.sqrt(2.0 * np.mean(np.sum(u**2, axis=1))))
        cov = np.cov((u - u.mean(axis=0)).T)
        vals, vecs = np.linalg.eigh(cov)
        e = vecs[:, int(np.argmax(vals))]
        deg = math.degrees(math.atan2(e[1], e[0]))
        out["direction_deg"] = float((deg + 90.0) % 180.0 - 90.0)
    return out


def budget_shares(budget: dict[str, Any], ring: str) -> tuple[FloatArray, FloatArray]:
    """Shares of a ring's (F_y, F_z) variance that are white (``noise_n``) and constant in
    time (``offset_n`` and ``hysteresis_floor_n``), each (2,) [-], from the forces sidecar's
    ``error_budget`` (RMS over the trial, so a share, not a value: a module failing mid-trial
    scales every part of a sample's variance); zeros where the budget has no record."""
    shares = np.zeros((2, 2))
    for j, c in enumerate(("fy", "fz")):
        rec = budget.get(f"{ring}_{c}") or {}
        total = float(rec.get("total_n") or 0.0)
        if total > 0:
            noise = float(rec.get("noise_n") or 0.0)
            const = math.hypot(
                float(rec.get("offset_n") or 0.0), float(rec.get("hysteresis_floor_n") or 0.0)
            )
            shares[0, j] = min(1.0, (noise / total) ** 2)
            shares[1, j] = min(1.0 - shares[0, j], (const / total) ** 2)
    return shares[0], shares[1]


#: Terms of the forces budget that are not its white noise or its constant part (F4): they
#: follow the flow (docs/dynamic-forces.md 2.2).
_WHITE_TERMS = ("noise_n",)
_CONSTANT_TERMS = ("offset_n", "hysteresis_floor_n")


def budget_term_shares(budget: dict[str, Any], ring: str) -> dict[str, FloatArray]:
    """Each flow-following term of a ring's forces budget (``latency_n``, ``calibration_n``,
    ...) as its share (term / total)^2 of the (F_y, F_z) variance, (2,) each [-], keyed by
    the name without ``_n``; {} where the budget has no record."""
    recs = [budget.get(f"{ring}_{c}") or {} for c in ("fy", "fz")]
    names = sorted({n for r in recs for n in r} - {"total_n", *_WHITE_TERMS, *_CONSTANT_TERMS})
    out: dict[str, FloatArray] = {}
    for name in names:
        share = np.zeros(2)
        for j, r in enumerate(recs):
            total = float(r.get("total_n") or 0.0)
            if total > 0:
                share[j] = (float(r.get(name) or 0.0) / total) ** 2
        out[name.removesuffix("_n")] = share
    return out


def ring_inputs(
    campaign: Campaign,
    ring_index: int,
    coefficients: FloatArray,
    forces: Columns,
    pose: Columns,
    aligned: Columns,
    clock_offset_s: float,
    quiet_end_ns: int | None,
    budget: dict[str, Any] | None = None,
    pattern: IntArray | None = None,
    lowpass_hz: float | None = ACCEL_LOWPASS_HZ,
) -> RingInputs:
    """The inputs of one ring's inversion (module docstring); ``budget`` the forces sidecar's
    ``error_budget`` (its ring's ``noise_n`` and ``offset_n`` split the standard error);
    ``lowpass_hz`` the low-pass the inversion puts the hull's acceleration through (F1), whose
    standard error is then that of the filtered acceleration (None: unfiltered)."""
    ring = campaign.vehicle.rings[ring_index]
    t_ns = np.asarray(forces["t_ns"], dtype=np.int64)
    t0 = int(t_ns[0])
    t_s = np.asarray((t_ns - t0) * _NS, dtype=np.float64)
    scale = math.pi * ring.radius_m * ring.segment_length_m
    se_m1 = np.stack(
        [
            np.asarray(forces[f"{ring.name}_fy_se_n"], np.float64) / scale,
            np.asarray(forces[f"{ring.name}_fz_se_n"], np.float64) / scale,
        ],
        axis=-1,
    )
    white, constant = budget_shares(budget or {}, ring.name)
    t_mocap = t_s - clock_offset_s  # the instant of each sample on the mocap clock
    t_pose = (np.asarray(pose["t_ns"], np.int64) - t0) * _NS
    pos = np.stack([np.asarray(pose[c], np.float64) for c in ("x_m", "y_m", "z_m")], axis=1)
    kin = body_kinematics(t_pose, pos, t_mocap, campaign.processing.max_gap_s)
    labels = aligned.labels("ring")
    rows = np.flatnonzero(labels.codes == labels.code(campaign.vehicle.rings[0].name))
    t_al = np.asarray((np.asarray(aligned["t_ns"], np.int64)[rows] - t0) * _NS, np.float64)
    q = np.stack([np.asarray(aligned[c], np.float64)[rows] for c in ("qx", "qy", "qz", "qw")], 1)
    good = np.isfinite(q).all(axis=1)
    if good.sum() < 2:
        raise StageError(f"{aligned.path}: no valid attitude for ring {ring.name!r}")
    q_at = interp_quaternions(t_mocap, t_al[good], q[good])
    outside = (t_mocap < t_al[good][0]) | (t_mocap > t_al[good][-1])
    q_at[outside] = np.nan
    rot = rotation_matrices(np.nan_to_num(q_at, nan=0.0) + np.where(outside[:, None], 1.0, 0.0))
    rot[outside] = np.nan
    disturbed = t_ns > quiet_end_ns if quiet_end_ns is not None else np.ones(t_ns.size, dtype=bool)
    return RingInputs(
        t_s,
        coefficients,
        se_m1,
        white,
        constant,
        rot,
        kin.velocity[:, 1:],
        kin.acceleration[:, 1:],
        kin.acceleration_se_lowpassed(lowpass_hz)[1:],
        kin.velocity_se[1:],
        np.asarray(disturbed, dtype=bool),
        np.full(t_s.size, 0, dtype=np.int64) if pattern is None else pattern,
        budget_term_shares(budget or {}, ring.name),
    )


def run_flow(
    dynamic_path: str | Path,
    forces_path: str | Path,
    ingest_dir: str | Path,
    campaign_path: str | Path,
    output: str | Path,
    hydrodynamics: str = MEASURED,
    cutoff_hz: float = CROSSOVER_HZ,
    mode2: bool = False,
    lowpass_hz: float | None = ACCEL_LOWPASS_HZ,
) -> FlowResult:
    """The ``flow`` stage: the flow table and its sidecar written atomically.

    Args:
        dynamic_path: ``PROCESSED/dynamic/<trial>.parquet`` (the fits; its sidecar gives the
            quiet window and the applied clock offset).
        forces_path: ``PROCESSED/forces/<trial>.parquet`` (the force standard errors).
        ingest_dir: ``PROCESSED/ingest/<log>/`` (pose and aligned attitude).
        campaign_path: the campaign manifest, or the raw folder holding it.
        output: ``PROCESSED/flow/<trial>.parquet``; the sidecar ``<trial>.flow.json``.
        hydrodynamics: the hull-flow model inverted (``measured`` or ``source``).
        cutoff_hz: crossover f_c of the velocity filter [Hz].
        mode2: take the velocity below f_c from mode 2 (F3) rather than leave it out.
        lowpass_hz: cutoff of the zero-phase low-pass of m_1 (F1) [Hz]; None: none.
    """
    from pipeline.estimation.forces import compute_forces, ring_pressures
    from pipeline.io.sidecars import read_applied_clock_offset, read_quiet_window

    if hydrodynamics not in HYDRODYNAMICS:
        raise StageError(f"--hydrodynamics: {hydrodynamics!r} is not one of {HYDRODYNAMICS}")
    if not cutoff_hz > 0:
        raise StageError(f"--crossover-hz: must be positive, got {cutoff_hz!r}")
    dynamic_path = Path(dynamic_path)
    campaign = load_campaign(campaign_path, check_logs=False)
    table = read_dynamic(dynamic_path, optional=("hysteresis_pa",))
    rings = [ring_pressures(table, r, str(dynamic_path)) for r in campaign.vehicle.rings]
    fitted = compute_forces(campaign, rings, dynamic_path.stem)
    se_cols = [f"{r.name}_{c}_se_n" for r in campaign.vehicle.rings for c in ("fy", "fz")]
    forces = read_forces(forces_path, need=("t_ns", *se_cols), columns=("t_ns", *se_cols))
    t_ref = np.asarray(fitted.table["t_ns"], dtype=np.int64)
    if not np.array_equal(np.asarray(forces["t_ns"], np.int64), t_ref):
        raise StageError(
            f"{forces_path}: column 't_ns' does not match the samples of {dynamic_path} "
            "(forces table of another run?)"
        )
    pose = read_ingest_table(ingest_dir, "pose", ("t_ns", "x_m", "y_m", "z_m"))
    aligned = read_ingest_table(
        ingest_dir, "aligned", ("ring", "t_ns", "qx", "qy", "qz", "qw"),
        ["ring", "t_ns", "qx", "qy", "qz", "qw"],
    )  # fmt: skip
    forces_side = layout.forces_sidecar(Path(forces_path))
    budget = read_forces_sidecar(forces_side)["error_budget"] if forces_side.exists() else None
    sidecar = layout.dynamic_sidecar(dynamic_path)
    offset = read_applied_clock_offset(sidecar) or 0.0
    quiet = read_quiet_window(sidecar)
    v = campaign.vehicle
    cols: dict[str, npt.NDArray[Any] | Labels] = {"t_ns": t_ref}
    summary: dict[str, dict[str, Any]] = {}
    warnings = list(fitted.warnings)
    for i, ring in enumerate(v.rings):
        idx, ok = fitted.alignment[i]
        fit = fitted.fits[i]
        coef = np.where(ok[:, None], fit.coefficients[idx], np.nan)
        inputs = ring_inputs(
            campaign, i, coef, forces, pose, aligned, offset,
            None if quiet is None else quiet[1], budget,
            fit_patterns(fit.n_valid[idx], fit.condition[idx], ok), lowpass_hz,
        )  # fmt: skip
        ring_cols, ring_summary = invert_ring(
            inputs,
            hydrodynamics,
            ring,
            v.length_m,
            v.fluid_density_kg_m3,
            cutoff_hz,
            mode2,
            lowpass_hz,
            campaign.processing.flow_axial_ratio,
        )
        cols |= {f"{ring.name}_{k}": x for k, x in ring_cols.items()}
        summary[ring.name] = ring_summary
        if not ring_summary["converged"]:
            gain = ring_summary["iteration_gain"]
            why = (
                f"the velocity terms' loop gain ||M dd_1/dv|| / omega_d is {gain:.2g}"
                + (" > 1: each pass multiplies the velocity's error" if gain > 1 else "")
                if gain is not None
                else "no flow frequency"
            )
            warnings.append(
                f"trial {dynamic_path.stem!r}: {ring.name}: the inversion did not converge "
                f"({why}; docs/flow.md): nothing observable"
            )
        elif ring_summary["observable_fraction"] == 0.0:
            warnings.append(
                f"trial {dynamic_path.stem!r}: {ring.name}: the flow velocity is nowhere observable"
            )
    result = FlowResult(Columns(Path(output), cols), summary, warnings)
    output = Path(output)
    with atomic_path(output) as tmp:
        write_columns(cols, tmp)
    write_json(
        layout.flow_sidecar(output),
        {
            "trial": dynamic_path.stem,
            "hydrodynamics": hydrodynamics,
            "crossover_hz": cutoff_hz,
            "mode2_below_crossover": mode2,
            "lowpass_hz": lowpass_hz,
            "axial_ratio": campaign.processing.flow_axial_ratio,
            "clock_offset_s": offset,
            "rings": summary,
        },
    )
    return result
