"""Force uncertainty and the model-violation monitor of the ``forces`` stage.

**Standard errors** (:mod:`pipeline.physics.uncertainty`): per sample, the standard error of
each ring's and the vehicle's F_y and F_z [N], propagated linearly through the fit's
pseudo-inverse from the quiet-window covariance of the dynamic pressures (module noise and
attitude noise), the quiet-window offset estimate, the calibration slopes' standard errors
(``slope_se_counts_per_pa``), the latency's (``clock_offset_se_s``, 0 when the calibration
has none) and, where ``dynamic`` compensated a play hysteresis (its ``hysteresis_pa``
column), the loop widths' (``hysteresis_width_se_pa``), and the alignment of the other
rings onto the first ring's times (the remainder of their linear interpolation, or where a
ring has no bracketing pair its nearest sample's time offset times its force's rate), with
the noise of an interpolated ring's chord; with a quiet window after the disturbance and the
linear drift correction, that window's own offset error and the zero's random walk between
the windows (U2'', U8); and the stamps' jitter times the static-pressure rate (U9). The quiet
window is the one ``dynamic`` used (its
``<trial>.offsets.json``); without
it there is no noise estimate and the standard errors are NaN (with a warning).

**Model-violation monitor.** Where a ring has more valid modules than the fit's rank, the fit
leaves a residual r_k = dP_dyn,k - (A_F C)_k. In the quiet window it is noise alone; its RMS
during the rest of the trial against its quiet-window RMS says whether the field holds modes
the fit cannot represent or a sensor misbehaves (ratio near 1: fine; above
:data:`VIOLATION_RATIO` flagged). Reported per trial and module in the forces sidecar. With a
single redundant reading (six modules, rank 5) the residual lies along one direction and
every module of the ring shows the same ratio: it says *that* the ring's readings disagree
with the fitted modes, not which module; with more redundancy the ratios differ.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.config import Campaign, Processing, Ring
from pipeline.estimation.dynamic import COMPENSATION_SMOOTH_S
from pipeline.estimation.hysteresis_fit import BOUND_SIGMAS
from pipeline.estimation.ring_fit import fitted_modes, ring_fit
from pipeline.estimation.trial_context import TrialContext
from pipeline.io.contracts import DynamicTable
from pipeline.physics.fourier import BatchFit, design_matrix, mask_patterns
from pipeline.physics.hysteresis import PLAY_WEIGHT, play_state
from pipeline.physics.hysteresis import smoothed as hy_smoothed
from pipeline.physics.model_error import WINDOW_S, model_variance, prior_fraction, visibility
from pipeline.physics.resample import brackets, chord
from pipeline.physics.trial_summary import SummarySums
from pipeline.physics.uncertainty import (
    ErrorModel,
    ForceVariance,
    batch_means_inflation,
    bridge_remainder,
    chord_noise_factor,
    constant_sensitivities,
    drift_shape,
    force_variance,
    force_weights,
    interpolation_error,
    lag1_correlation,
    quiet_covariance,
    spacing_histogram,
    stamp_jitter_s,
    walk_cap,
    walk_variance,
    window_diffusion,
)
from pipeline.physics.width_prior import truncated_moments

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: Residual RMS outside the quiet window above this multiple of the quiet one is flagged: the
#: redundant readings then carry more than twice (1.5^2) the power that noise explains.
VIOLATION_RATIO = 1.5

_NS = 1_000_000_000


@dataclass(frozen=True)
class CalibrationErrors:
    """What the calibration JSON says about its own uncertainty.

    Attributes:
        slope_rel_se: se(slope) / slope per (ring, module) [-].
        latency_se_s: standard error of the clock offset [s] (0 when absent).
        has_latency: whether the JSON had ``clock_offset_se_s``.
        clock_offset_s: the calibration's clock-offset estimate [s] (0 when absent).
        hysteresis_width: ``(hysteresis_width_pa, hysteresis_width_se_pa)`` per (ring, module)
            [Pa], where the JSON has both.
        hysteresis_width_bound: ``hysteresis_width_bound_pa`` per (ring, module) [Pa] of the
            widths the calibration did not identify.
    """

    slope_rel_se: dict[tuple[str, int], float]
    latency_se_s: float = 0.0
    has_latency: bool = False
    clock_offset_s: float = 0.0
    hysteresis_width: dict[tuple[str, int], tuple[float, float]] = field(default_factory=dict)
    hysteresis_width_bound: dict[tuple[str, int], float] = field(default_factory=dict)

    def latency_rms_error_s(self, applied_s: float | None) -> float:
        """RMS clock error of the attitude alignment [s]: the estimate's standard error and,
        when ``dynamic`` applied another offset than the estimate (e.g. none, because the
        estimate lay within two standard errors of zero), their difference:
        sqrt(se^2 + (estimate - applied)^2), the expected error of the applied value."""
        bias = 0.0 if applied_s is None else self.clock_offset_s - applied_s
        return math.sqrt(self.latency_se_s**2 + bias**2)


@dataclass(frozen=True)
class AfterWindow:
    """The quiet window after the disturbance as ``dynamic`` used it for the linear drift
    correction (U2'', U8; its ``<trial>.offsets.json``).

    Attributes:
        window_ns: its first and last sample time [ns].
        drift_pa: per (ring, module), o_after - o_before [Pa] (absent: none measured).
        n_samples: per (ring, module), its valid samples inside the window (absent: an older
            sidecar; then the quiet window's count scaled by the windows' durations).
    """

    window_ns: tuple[int, int]
    drift_pa: dict[tuple[str, int], float] = field(default_factory=dict)
    n_samples: dict[tuple[str, int], int] = field(default_factory=dict)


def pivot(table: DynamicTable, ring: Ring, column: str) -> FloatArray:
    """One ring's ``column`` of a dynamic table as (T, K), T its sorted unique times."""
    return table.matrix(ring.name, ring.n_modules, column)


@dataclass
class UncertaintyResult:
    """Columns for the forces table and the sidecar records."""

    columns: dict[str, FloatArray]
    budget: dict[str, dict[str, float | None]] = field(default_factory=dict)
    monitor: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    model_error: dict[str, dict[str, Any]] = field(default_factory=dict)
    vehicle_variance: dict[str, ForceVariance] = field(default_factory=dict)
    #: with a :class:`TrialContext` (a trial in chunks): every force's variance by budget key
    #: (``ring1_fy``, ``fy``, ...) and each ring's fit residuals at its own samples, which
    #: the chunked stage sums into the budget and the monitor
    variances: dict[str, ForceVariance] = field(default_factory=dict)
    residuals: dict[str, FloatArray] = field(default_factory=dict)
    #: per vehicle force: its weight rows, the row of each sample and the error model, for
    #: the constant parameters' signed sensitivities of a trial summary (U7')
    vehicle_weights: dict[str, tuple[FloatArray, IntArray, ErrorModel]] = field(
        default_factory=dict
    )


def _rms(x: FloatArray) -> float | None:
    v = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(v * v))) if v.size else None


def force_uncertainty(
    campaign: Campaign,
    table: DynamicTable,
    ring_times: list[IntArray],
    alignment: list[tuple[IntArray, BoolArray]],
    quiet: tuple[int, int] | None,
    calibration: CalibrationErrors | None,
    trial: str = "",
    applied_clock_offset_s: float | None = None,
    fits: Sequence[BatchFit] | None = None,
    context: TrialContext | None = None,
    after: AfterWindow | None = None,
) -> UncertaintyResult:
    """Standard-error columns and the monitor (module docstring).

    Args:
        campaign: geometry and processing settings.
        table: the dynamic table (``dp_pa``, ``static_dp_pa``, ``dynamic_dp_pa``, ``valid``).
        ring_times: each ring's own sorted sample times [ns].
        alignment: per ring, the index into its samples of each reference sample and whether
            it lies within one period (:func:`pipeline.stages.forces.align_to`).
        quiet: the quiet window [ns] or None.
        calibration: the calibration's uncertainties or None.
        trial: trial name for the warnings.
        applied_clock_offset_s: the clock offset ``dynamic`` applied (None: as estimated).
        fits: each ring's fit at its own samples as ``forces`` made it
            (:attr:`pipeline.stages.forces.ForcesResult.fits`): the monitor takes the
            residuals of a differential ring's fit instead of fitting again (None: fitted
            here).
        context: the trial's own values where ``table`` is a part of the trial (None: taken
            from ``table``): its reference period, each ring's sample spacing and modes
            fitted; the result then also keeps :attr:`UncertaintyResult.variances` and
            :attr:`UncertaintyResult.residuals`.
        after: the quiet window after the disturbance (None: none); with
            ``processing.drift_correction = "linear"`` its offsets' own error (U2'') and the
            drift's departure from the line (U8) enter the standard errors.
    """
    v, proc = campaign.vehicle, campaign.processing
    n_ref = alignment[0][0].size
    label = f"trial {trial!r}: " if trial else ""
    res = UncertaintyResult({})
    names = ["fy", "fz"]
    if quiet is None:
        res.warnings.append(
            f"{label}no quiet window (dynamic sidecar missing): force standard errors are NaN"
        )
        for ring in v.rings:
            for n in names:
                res.columns[f"{ring.name}_{n}_se_n"] = np.full(n_ref, np.nan)
        for n in names:
            res.columns[f"{n}_se_n"] = np.full(n_ref, np.nan)
        return res
    if calibration is None:
        res.warnings.append(
            f"{label}no calibration given: slope and latency uncertainty left out of the "
            "force standard errors"
        )
    m_total = sum(ring.n_modules for ring in v.rings)
    # the readings of all rings at the reference samples, side by side (ring r in its columns)
    # (one allocation: numpy asks for huge pages for it, so a fresh child faults in fewer pages)
    keys = ("dq", "rate", "hq", "mv", "hs")
    fraction = prior_fraction()
    stacked = dict(zip(keys, np.empty((len(keys), n_ref, m_total)), strict=True))
    # per ring: its dynamic pressures and where they are valid inside the quiet window, at its
    # own samples (the covariance takes them at the reference samples inside the window)
    quiet_parts: list[tuple[FloatArray, BoolArray, IntArray | None, BoolArray]] = []
    noise_scale = np.ones((n_ref, m_total))
    t_ref = ring_times[0][alignment[0][0]]
    period_ns = context.period_ns if context is not None else None
    align: dict[str, list[FloatArray]] = {n: [] for n in names}
    hyst_rel: list[float] = []
    hyst_floor: list[float] = []
    state_quiet: list[float] = []
    state_after: list[float] = []
    has_hyst = "hysteresis_pa" in table.columns
    n_quiet: list[FloatArray] = []
    n_after: list[FloatArray] = []
    drift_pa: list[FloatArray] = []
    walk_d: list[tuple[float, float]] = []  # (U8'): each ring's windows' own diffusion, SE
    jitter_s: list[FloatArray] = []
    jitter_group: list[IntArray] = []
    use_after = after is not None and proc.drift_correction == "linear"
    rel: list[float] = []
    # per ring: the weights of each distinct validity pattern (P, K) and, per reference
    # sample, the pattern of the ring sample used (-1: none within one period)
    pattern_w: list[dict[str, FloatArray]] = []
    pattern_of: list[IntArray] = []
    start = 0
    for r, (ring, t_r, (idx, ok)) in enumerate(zip(v.rings, ring_times, alignment, strict=True)):
        cols = slice(start, start + ring.n_modules)
        start += ring.n_modules
        # the ring's own samples are the reference samples: no gather
        own_samples = idx.size == t_r.size and bool(ok.all()) and np.array_equal(t_r, t_ref)
        at = None if own_samples else idx
        dyn = pivot(table, ring, "dynamic_dp_pa")
        valid = pivot(table, ring, "valid") == 1.0
        dp = pivot(table, ring, "dp_pa")
        dps = pivot(table, ring, "static_dp_pa")
        inq = (t_r >= quiet[0]) & (t_r <= quiet[1])
        use_q = inq[:, None] & valid & np.isfinite(dp)
        with np.errstate(invalid="ignore", divide="ignore"):
            dp_q = np.where(use_q, dp, 0.0).sum(axis=0) / use_q.sum(axis=0)
        t_s = (t_r - t_r[0]) * 1e-9
        rate = np.gradient(dps, t_s, axis=0) if t_r.size > 1 else np.zeros_like(dps)
        patterns, inverse = mask_patterns(valid)
        wy_p, wz_p = force_weights(
            patterns,
            ring.gamma,
            ring.port_separation_rad,
            proc.fourier_modes,
            proc.min_modules,
            proc.mode_rule,
            ring.radius_m,
            ring.segment_length_m,
            ring.absolute,
        )  # the weights depend on the pattern alone: one row each
        pattern_w.append({"fy": wy_p, "fz": wz_p})
        pattern_of.append(np.where(ok, inverse[idx], -1))
        use = np.where(valid & np.isfinite(dyn), dyn, 0.0)
        for n, w_p in (("fy", wy_p), ("fz", wz_p)):
            own = (w_p[inverse] * use).sum(axis=1)
            ring_dt = context.ring_dt_s[r] if context is not None else None
            align[n].append(interpolation_error(own, t_r, idx, t_ref, period_ns, ring_dt))
        if not own_samples:  # an interpolated ring: the chord's noise (resample, I1)
            period = period_ns if period_ns is not None else _median_step(t_ref)
            b = brackets(t_ref, t_r, 2.0 * period)
            _, on_chord = chord((wy_p[inverse] * use).sum(axis=1), b)
            rho = lag1_correlation(dyn[inq], valid[inq])
            factor = np.where(on_chord, chord_noise_factor(b.weight, rho), 1.0)
            noise_scale[:, cols] = factor[:, None]
        for key, arr in (("dq", dp - dp_q), ("rate", rate)):
            _put(stacked[key], cols, arr, at)
        quiet_parts.append((dyn, valid & inq[:, None], at, ok))
        # the offset's variance by batch means (U2'): n_q / r, r the ring's inflation
        inflation = batch_means_inflation(dyn[inq], valid[inq])
        n_quiet.append(use_q.sum(axis=0).astype(np.float64) / inflation)
        if use_after and after is not None:  # (U2'', U8): the sidecar's counts and drifts
            scale = (after.window_ns[1] - after.window_ns[0]) / max(quiet[1] - quiet[0], 1)
            mods = [(ring.name, k + 1) for k in range(ring.n_modules)]
            n_a = [
                after.n_samples.get(key, n_quiet[-1][k] * inflation * scale)
                for k, key in enumerate(mods)
            ]
            d_k = np.array([after.drift_pa.get(key, np.nan) for key in mods])
            # a module without a drift (no valid after-window sample) keeps o_b: n_a = 0
            n_after.append(np.where(np.isfinite(d_k), np.asarray(n_a) / inflation, 0.0))
            drift_pa.append(d_k)
        # the stamps' jitter (U9): rings on the reference stamps share one draw
        sj = context.ring_jitter_s[r] if context is not None and context.ring_jitter_s else None
        if sj is None:
            sj = stamp_jitter_s(spacing_histogram(t_r))
        jitter_s.append(np.full(ring.n_modules, sj))
        jitter_group.append(np.full(ring.n_modules, 0 if own_samples else r, dtype=np.int64))
        cal = calibration.slope_rel_se if calibration else {}
        rel += [cal.get((ring.name, k + 1), 0.0) for k in range(ring.n_modules)]
        hy = np.zeros_like(dp)
        if has_hyst:
            hy = pivot(table, ring, "hysteresis_pa")
            with np.errstate(invalid="ignore", divide="ignore"):
                hy_q = np.where(use_q, hy, 0.0).sum(axis=0) / use_q.sum(axis=0)
            _put(stacked["hq"], cols, hy - hy_q, at)
        else:
            stacked["hq"][:, cols] = 0.0
        widths = calibration.hysteresis_width if calibration else {}
        bounds = calibration.hysteresis_width_bound if calibration else {}
        play_w = np.zeros(ring.n_modules)
        for k in range(ring.n_modules):
            width, width_se = widths.get((ring.name, k + 1), (0.0, 0.0))
            compensated = has_hyst and width > 0
            hyst_rel.append(width_se / width if compensated else 0.0)
            bound = bounds.get((ring.name, k + 1))
            hyst_floor.append(width_floor_var(width if compensated else 0.0, width_se, bound))
            play_w[k] = width if compensated else _missed_width(width_se, bound)
        # (U5''): the play's state, of the compensation's play (the reading before it), or
        # for a width not compensated of a play of the missed width's mean on the reading
        m_pa = np.where(valid, dp + np.where(np.isfinite(hy), hy, 0.0), np.nan)
        smooth = max(1, int(round(COMPENSATION_SMOOTH_S / max(_median_step(t_r) * 1e-9, 1e-6))))
        state = play_state(hy_smoothed(m_pa, smooth, by_column=True), play_w, PLAY_WEIGHT)
        _put(stacked["hs"], cols, state, at)
        in_after = np.zeros(t_r.size, dtype=bool)
        if use_after and after is not None:
            in_after = (t_r >= after.window_ns[0]) & (t_r <= after.window_ns[1])
            windows = [(dyn[inq], valid[inq]), (dyn[in_after], valid[in_after])]
            walk_d.append(window_diffusion(windows, _median_step(t_r) * 1e-9))
        for k in range(ring.n_modules):
            s_q = state[use_q[:, k], k]
            s_a = state[in_after & valid[:, k], k]
            state_quiet.append(float(s_q.mean()) if s_q.size else 0.0)
            state_after.append(float(s_a.mean()) if s_a.size else math.nan)
        # the monitor and the model-error term (U6): the residuals of forces' own fit
        resid, dof, fit = ring_residuals(
            ring, proc, dyn, valid, fits[r] if fits is not None else None
        )
        n_fit = context.n_fit[r] if context is not None else fitted_modes(fit)
        vis = visibility(ring.gamma, ring.port_separation_rad, n_fit, ring.absolute)
        dt = float(np.median(np.diff(t_s))) if t_s.size > 1 else 1.0
        if context is not None:
            dt = context.ring_dt_s[r]
        mv, source = model_variance(
            resid,
            dof,
            inq,
            np.where(valid, dyn, np.nan),
            int(WINDOW_S / max(dt, 1e-6)),
            vis,
            fraction,
            fit.a0 if ring.absolute else None,
        )
        stacked["mv"][:, cols] = _at(mv, at)[:, None]
        res.model_error[ring.name] = {"source": source, "visibility": vis}
        res.monitor += _monitor(ring, resid, inq, source)
        if context is not None:
            res.residuals[ring.name] = resid
    # the quiet covariance over all modules of all rings, on the reference samples inside it
    dyn_q, valid_q = _quiet_rows(quiet_parts)
    sigma = quiet_covariance(dyn_q, valid_q, np.ones(dyn_q.shape[0], dtype=bool))
    n_q_all = np.concatenate(n_quiet)
    drift_kw: dict[str, Any] = {}
    if use_after and after is not None and quiet[1] > quiet[0]:
        n_a_all = np.concatenate(n_after)
        t_b = 0.5 * (quiet[0] + quiet[1])
        t_a = 0.5 * (after.window_ns[0] + after.window_ns[1])
        lengths = (
            (quiet[1] - quiet[0]) / (t_a - t_b),
            (after.window_ns[1] - after.window_ns[0]) / (t_a - t_b),
        )
        walk = np.zeros(m_total)
        start = 0
        with np.errstate(invalid="ignore", divide="ignore"):
            v_b, v_a = np.diag(sigma) / n_q_all, np.diag(sigma) / n_a_all
        span_s = (t_a - t_b) * 1e-9
        for ring, d, (diff, diff_se) in zip(v.rings, drift_pa, walk_d, strict=True):
            own = slice(start, start + ring.n_modules)
            start += ring.n_modules
            # (U8'): the drifts read as a walk, but never beyond what the windows' own
            # wander allows (a ramp's drift, removed by the line, has none)
            cap = walk_cap(diff, diff_se, span_s)
            walk[own] = min(walk_variance(d, v_b[own], v_a[own], lengths), cap)
        lam = (t_ref.astype(np.float64) - t_b) / (t_a - t_b)
        drift_kw = {
            "drift_frac": lam,
            "drift_shape": drift_shape(lam, lengths),
            "n_after": n_a_all,
            "walk_var": walk,
        }
    model = ErrorModel(
        sigma_q=sigma,
        n_quiet=n_q_all,
        slope_rel_se=np.asarray(rel, dtype=np.float64),
        dp_from_quiet=stacked["dq"],
        static_rate=stacked["rate"],
        latency_se_s=(
            calibration.latency_rms_error_s(applied_clock_offset_s) if calibration else 0.0
        ),
        hysteresis_rel_se=np.asarray(hyst_rel, dtype=np.float64),
        hysteresis_from_quiet=stacked["hq"],
        hysteresis_floor_var=np.asarray(hyst_floor, dtype=np.float64),
        hysteresis_state=stacked["hs"],
        hysteresis_amp=np.sqrt(np.asarray(hyst_floor, dtype=np.float64)),
        hysteresis_state_quiet=np.asarray(state_quiet, dtype=np.float64),
        hysteresis_state_after=np.asarray(state_after, dtype=np.float64),
        model_var=stacked["mv"],
        jitter_s=np.concatenate(jitter_s),
        jitter_group=np.concatenate(jitter_group),
        **drift_kw,
    )
    # full-width weight rows: ring r's patterns in its own columns, zeros elsewhere, and a
    # last all-NaN row for "no sample" (pattern -1)
    full: list[dict[str, FloatArray]] = []
    start = 0
    for ring, w_r in zip(v.rings, pattern_w, strict=True):
        k = ring.n_modules
        f: dict[str, FloatArray] = {}
        for n in names:
            rows = np.zeros((w_r[n].shape[0] + 1, m_total))
            rows[:-1, start : start + k] = w_r[n]
            rows[-1] = np.nan
            f[n] = rows
        full.append(f)
        start += k
    start = 0
    for r, ring in enumerate(v.rings):
        own = slice(start, start + ring.n_modules)
        start += ring.n_modules
        for n in names:
            var = force_variance(
                full[r][n], model, align[n][r], pattern_of[r], own, noise_scale=noise_scale
            )
            res.columns[f"{ring.name}_{n}_se_n"] = np.sqrt(var.total)
            res.budget[f"{ring.name}_{n}"] = _budget(var)
            if context is not None:
                res.variances[f"{ring.name}_{n}"] = var
    # the vehicle: one weight row per combination of the rings' patterns that occurs
    code = np.zeros(n_ref, dtype=np.int64)
    for f, pat in zip(full, pattern_of, strict=True):
        code = code * f["fy"].shape[0] + np.where(pat < 0, f["fy"].shape[0] - 1, pat)
    _, first, combo = np.unique(code, return_index=True, return_inverse=True)
    for n in names:
        vehicle_w = np.zeros((first.size, m_total))
        for f, pat in zip(full, pattern_of, strict=True):
            vehicle_w = vehicle_w + f[n][pat[first]]
        var = force_variance(
            vehicle_w, model, np.sum(align[n], axis=0), combo.reshape(-1), noise_scale=noise_scale
        )
        res.columns[f"{n}_se_n"] = np.sqrt(var.total)
        res.budget[n] = _budget(var)
        res.vehicle_variance[n] = var
        if context is not None:
            res.variances[n] = var
        res.vehicle_weights[n] = (vehicle_w, combo.reshape(-1), model)
    return res


def trial_summary(
    t_ns: IntArray,
    force: FloatArray,
    var: ForceVariance,
    window_ns: tuple[int, int],
    weights: tuple[FloatArray, IntArray, ErrorModel] | None = None,
) -> dict[str, Any]:
    """A trial's mean and RMS of one vehicle force over ``window_ns`` with their standard
    errors (U7, :func:`pipeline.physics.trial_summary.summary_se`): noise white, offset,
    calibration, latency and hysteresis constant (each parameter's signed error kept over
    the trial, U7', :func:`pipeline.physics.uncertainty.constant_sensitivities`, from
    ``weights``: the force's weight rows, each sample's row and the error model; None: the
    per-sample SEs taken at one sign, the bound), the unmodelled field and alignment slowly
    varying, the RMS's part of the unmodelled field at its bound in phase with F (U7''')."""
    sums = SummarySums()
    add_to_summary(sums, t_ns, force, var, window_ns, weights)
    return summary_record(sums, window_ns)


def add_to_summary(
    sums: SummarySums,
    t_ns: IntArray,
    force: FloatArray,
    var: ForceVariance,
    window_ns: tuple[int, int],
    weights: tuple[FloatArray, IntArray, ErrorModel] | None = None,
    keep: BoolArray | None = None,
) -> None:
    """Add the samples of ``force`` inside ``window_ns`` to a trial summary's sums, the
    variance split into white, constant (signed, from ``weights``) and slowly varying terms
    (:func:`trial_summary`; in chunks, ``weights`` and the samples are the chunk's, and
    ``keep`` marks the samples the chunk owns)."""
    sel = (t_ns >= window_ns[0]) & (t_ns <= window_ns[1])
    if keep is not None:
        sel &= keep
    zero = np.zeros(t_ns.size)
    constant = var.offset + var.calibration + var.latency + var.hysteresis
    if weights is not None:
        w, pattern, model = weights
        sens = constant_sensitivities(w, model, np.flatnonzero(sel), pattern)
        sens = np.where(np.isfinite(constant[sel])[:, None], sens, np.nan)
    else:
        sens = np.sqrt(constant[sel])
    slow = (var.model if var.model is not None else zero) + (
        var.alignment if var.alignment is not None else zero
    )
    if var.drift is not None:  # (U8): the bridge beyond its kept terms, or all of it
        lam = weights[2].drift_frac if weights is not None else None
        share = bridge_remainder(lam) if lam is not None else np.ones(t_ns.size)
        slow = slow + var.drift * share
    white = var.noise if var.jitter is None else var.noise + var.jitter  # (U9)
    coherent = var.model[sel] if var.model is not None else None  # (U7''')
    sums.add(force[sel], white[sel], sens, slow[sel], coherent)


def summary_record(sums: SummarySums, window_ns: tuple[int, int]) -> dict[str, Any]:
    """The sidecar's ``trial_summary`` record of summed samples (:func:`trial_summary`)."""
    n_blocks = (window_ns[1] - window_ns[0]) * 1e-9 / WINDOW_S
    out = sums.result(n_blocks)
    return {"t_start_ns": int(window_ns[0]), "t_end_ns": int(window_ns[1])} | {
        k: (v if math.isfinite(v) else None) for k, v in out.items()
    }


def _median_step(t_ns: IntArray) -> float:
    """Median spacing of sample times [ns] (``inf`` for fewer than two)."""
    return float(np.median(np.diff(t_ns))) if t_ns.size > 1 else float("inf")


def _at(arr: npt.NDArray[Any], at: IntArray | None) -> npt.NDArray[Any]:
    """The rows ``at`` of ``arr`` (None: all of them, in order, without a copy)."""
    return arr if at is None else arr[at]


def _put(dest: npt.NDArray[Any], cols: slice, arr: npt.NDArray[Any], at: IntArray | None) -> None:
    """``dest[:, cols]`` = the rows ``at`` of ``arr`` (None: all, in order)."""
    dest[:, cols] = _at(arr, at)


def _quiet_rows(
    parts: Sequence[tuple[FloatArray, BoolArray, IntArray | None, BoolArray]],
) -> tuple[FloatArray, BoolArray]:
    """The rings' dynamic pressures and validity side by side (ring r in its columns) on the
    reference samples where some ring has a valid reading inside the quiet window, in order:
    shapes (n, M), the rows :func:`pipeline.physics.uncertainty.quiet_covariance` uses.

    ``parts``: per ring, its readings (T_r, K_r), their validity inside the window (T_r, K_r),
    the ring sample of each reference sample (None: the same sample) and whether it lies
    within one period (T,)."""
    in_ref = np.zeros(parts[0][3].size, dtype=bool)
    for _, quiet_valid, at, ok in parts:
        in_ref |= _at(np.asarray(quiet_valid.any(axis=1)), at) & ok
    rows = np.flatnonzero(in_ref)
    dyn_cols, valid_cols = [], []
    for dyn, quiet_valid, at, ok in parts:
        sel = rows if at is None else at[rows]
        dyn_cols.append(dyn[sel])
        valid_cols.append(quiet_valid[sel] & ok[rows][:, None])
    return np.hstack(dyn_cols), np.hstack(valid_cols)


def budget_terms(var: Any) -> dict[str, FloatArray | None]:
    """The variance of each source of the error budget by key [N^2] (None: a term the force
    does not have, 0 in the budget)."""
    return {
        "noise_n": var.noise,
        "offset_n": var.offset,
        "calibration_n": var.calibration,
        "latency_n": var.latency,
        "hysteresis_n": var.hysteresis,
        "hysteresis_floor_n": var.hysteresis_floor,
        "drift_n": var.drift,
        "jitter_n": var.jitter,
        "alignment_n": var.alignment,
        "model_n": var.model,
        "total_n": var.total,
    }


def _budget(var: Any) -> dict[str, float | None]:
    """RMS standard error of each source over the trial [N]."""
    return {k: (_rms(np.sqrt(v)) if v is not None else 0.0) for k, v in budget_terms(var).items()}


def missed_width_moments(se_pa: float, bound_pa: float | None) -> tuple[float, float] | None:
    """``(E[w], E[w^2])`` [Pa, Pa^2] of a width the calibration did not identify (U5'''):
    N(c, se^2) truncated to w >= 0, its centre c = max(raw, floor) recovered from the bound
    B = c + BOUND_SIGMAS se (:func:`pipeline.estimation.hysteresis_fit.width_bound`; the
    floor is the width the calibration's noise hides, or in an older JSON one ADC count or
    the 5 Pa grid step, each JSON's own). None without a bound."""
    if bound_pa is None or not math.isfinite(bound_pa) or bound_pa <= 0:
        return None
    se = se_pa if math.isfinite(se_pa) and se_pa > 0 else 0.0
    centre = max(bound_pa - BOUND_SIGMAS * se, 0.0)
    return truncated_moments(centre, se)


def _missed_width(se_pa: float, bound_pa: float | None) -> float:
    """The loop width of the play whose state stands for a width not compensated (U5'') [Pa]:
    the missed width's mean E[w] under N+(c, se) (U5'''; before, B / 2 of a uniform prior on
    [0, B]), or its SE without a bound (0 without either: every motion moves the state)."""
    moments = missed_width_moments(se_pa, bound_pa)
    if moments is not None:
        return moments[0]
    return se_pa if math.isfinite(se_pa) and se_pa > 0 else 0.0


def width_floor_var(width_pa: float, se_pa: float, bound_pa: float | None) -> float:
    """Variance [Pa^2] a loop width's error leaves in a module's dynamic pressure beyond the
    engaged-play term (docs/dynamic-forces.md 2.2, U5): inside the dead band dh/dw = -+1/2, so
    a width error d_w moves the reading by up to d_w / 2 whatever h is. A compensated width
    (``width_pa`` > 0): ``(se_w / 2)^2``. A width not identified, with upper bound B
    (``hysteresis_width_bound_pa``): the missed play w is N(c, se^2) truncated to w >= 0
    (U5''', :func:`missed_width_moments`), whose engaged play leaves +-w / 2 in the reading,
    so the variance is E[w^2] / 4 (before: w uniform on [0, B], B^2 / 12, whose floor of one
    ADC count or 5 Pa and whose 2 se above it stated several times the fit's own spread).
    Without a bound, ``(se_w / 2)^2`` as for a compensated one."""
    se = se_pa if math.isfinite(se_pa) and se_pa > 0 else 0.0
    if width_pa <= 0:
        moments = missed_width_moments(se, bound_pa)
        if moments is not None:
            return moments[1] / 4.0
    return (se / 2.0) ** 2


def ring_residuals(
    ring: Ring,
    processing: Processing,
    dyn: FloatArray,
    valid: BoolArray,
    fit: BatchFit | None = None,
) -> tuple[FloatArray, IntArray, BatchFit]:
    """The fit's residuals r = dP_dyn - (A_F C) (T, K) [Pa] where the sample is redundant
    (NaN elsewhere), the redundancy K_valid - rank per sample (T,) and the fit: the same
    design as ``forces`` (a_0 included for absolute rings, whose mode rule counts it).

    ``fit``: that fit (:func:`pipeline.estimation.ring_fit.ring_fit` of ``dyn`` and ``valid``
    with these settings), if already made; None: fitted here.
    """
    if fit is None:
        fit = ring_fit(ring, processing, dyn, valid)
    max_modes = processing.fourier_modes
    a = design_matrix(ring.gamma, ring.port_separation_rad, max_modes, ring.absolute)
    pred = fit.coefficients @ a[:, : 2 * max_modes].T
    if ring.absolute and fit.a0 is not None:
        pred = pred + fit.a0[:, None]
    dof = np.where(fit.rank > 0, fit.n_valid - fit.rank, 0).astype(np.int64)
    r = np.where(valid & (dof > 0)[:, None], dyn - pred, np.nan)
    return np.asarray(r, dtype=np.float64), dof, fit


def monitor_sums(residual: FloatArray, in_quiet: BoolArray) -> FloatArray:
    """Per module, the sum of squared finite residuals and their count inside and outside
    the quiet window: shape (4, K), rows ``[sum_quiet, n_quiet, sum_rest, n_rest]`` (additive
    over parts of a trial; :func:`monitor_records`)."""
    by_module = np.ascontiguousarray(residual.T)  # (K, T): each module's residuals one row
    out = np.zeros((4, by_module.shape[0]))
    for row, part in ((0, by_module[:, in_quiet]), (2, by_module[:, ~in_quiet])):
        for k, x in enumerate(part):
            v = x[np.isfinite(x)]
            out[row, k], out[row + 1, k] = float(np.sum(v * v)), v.size
    return out


def _monitor(
    ring: Ring,
    residual: FloatArray,
    in_quiet: BoolArray,
    model_source: str,
) -> list[dict[str, Any]]:
    """The monitor's records of one ring's residuals (:func:`monitor_records`)."""
    return monitor_records(ring, monitor_sums(residual, in_quiet), model_source)


def _rms_of(total: float, n: float) -> float | None:
    return math.sqrt(total / n) if n > 0 else None


def monitor_records(ring: Ring, sums: FloatArray, model_source: str) -> list[dict[str, Any]]:
    """Per module: fit residual RMS in and outside the quiet window where the fit is
    redundant (:func:`ring_residuals`, summed by :func:`monitor_sums`); ``se_effect`` says
    what a flag does to the standard error: ``inflated`` (the residuals enter it through the
    model-error term, U6) or ``none`` (the ring's term is the prior: the residuals cannot see
    the field)."""
    n_rest = sums[3]
    out: list[dict[str, Any]] = []
    for k in range(ring.n_modules):
        q = _rms_of(float(sums[0, k]), float(sums[1, k]))
        d = _rms_of(float(sums[2, k]), float(sums[3, k]))
        ratio = d / q if (q and d is not None) else None
        flagged = bool(ratio is not None and ratio > VIOLATION_RATIO)
        out.append(
            {
                "ring": ring.name,
                "module": k + 1,
                "redundant_samples": int(n_rest[k]),
                "quiet_residual_rms_pa": q,
                "residual_rms_pa": d,
                "ratio": ratio,
                "flagged": flagged,
                "se_effect": ("inflated" if model_source == "residuals" else "none")
                if flagged
                else None,
            }
        )
    return out
