"""The streaming force estimator: one pressure sample of every ring in, ring and vehicle forces
with standard errors and validity out, in O(1) time and memory (docs/online.md).

Per ring and sample, the offline stages' steps in their causal form (pipeline/online/causal.py):
counts -> Pa with the calibration (:func:`pipeline.physics.sensor.dp_from_counts`'s map), the
play compensation (H4) on a trailing mean, minus the static reading at the attitude of
t - c (the static map is :func:`pipeline.physics.hydrostatics.ring_static_reading` itself,
evaluated once on a basis: it is affine in g_b and the height), minus the quiet-window offset,
optionally the causal low-pass; the force is w(mask) . dP_dyn with the weights of
:func:`pipeline.physics.uncertainty.force_weights` (the forces stage's fit, S(23)) for every
validity mask, made once when the estimator is built.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.config import Campaign, Ring, load_campaign
from pipeline.estimation.dynamic import (
    Corrections,
    SensorCalibration,
    ring_clock_offset_s,
)
from pipeline.estimation.uncertainty import CalibrationErrors, width_floor_var
from pipeline.io.calibration_json import read_calibration_doc
from pipeline.io.sidecars import read_calibration, read_calibration_errors, read_corrections
from pipeline.online.causal import (
    CausalLowpass,
    History,
    PlayInverse,
    QuietSums,
    StuckTracker,
    TrailingMean,
)
from pipeline.online.interp import Held
from pipeline.physics.failures import GAP_PERIODS
from pipeline.physics.hydrostatics import ring_static_reading
from pipeline.physics.lowpass import sos
from pipeline.physics.uncertainty import (
    RATE_WINDOW_S,
    force_weights,
)

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

#: attitudes kept for the clock offset's look-back (at 200 Hz: 1.3 s, far above any offset)
HISTORY = 256
#: widest gap between attitudes interpolated across [ns] (the ingest's default pose gap)
MAX_POSE_GAP_NS = 0.1e9
#: the most modules of one ring whose every validity mask gets its weights up front
MAX_PRECOMPUTED_MODULES = 12

#: span of the trailing mean the play compensation runs on [s] (docs/online.md): the causal
#: stand-in for the offline centred smoothing over COMPENSATION_SMOOTH_S; a trailing mean lags
#: by half its span, so a shorter one is used (4 samples at 200 Hz; measured closest to the
#: offline forces among 0, 0.02, 0.05 and 0.1 s on the example campaign)
ONLINE_SMOOTH_S = 0.02

#: reference updates a sample is held where rings have their own stamps, until the other
#: rings' samples either side of it have arrived (docs/online.md): two, so that a ring whose
#: stamps fall near the reference ones, with jitter under half a period, has its next sample
HOLD_UPDATES = 2

#: the estimator's phases
ZEROING, RUNNING = "zeroing", "running"

#: a ring's per-sample row (:class:`pipeline.online.interp.Held`): F_y, F_z [N], their
#: variances [N^2], the per-sample parts independent between modules (U3, U5) [N^2], each
#: force's rate through the static readings (U4's, [N/s]: the clock error is shared by the
#: rings, so a vehicle adds these before squaring), the valid modules, then the fit's weights
#: of F_y and of F_z (K each) [N/Pa]
FY, FZ, VAR, PER, LAT, N_VALID, WEIGHTS = 0, 1, 2, 4, 6, 8, 9


@dataclass
class Estimate:
    """What :meth:`OnlineEstimator.update` returns; the same object, updated in place, every
    call (copy what you keep). Forces [N], standard errors [N]; NaN where not valid.

    Attributes:
        t_ns: the pressure stamp [ns] of the reference (first) ring's sample the estimate is
            about.
        phase: ``zeroing`` (inside the quiet window: no force yet) or ``running``.
        ring_fy_n, ring_fz_n, ring_fy_se_n, ring_fz_se_n: per ring, shape (R,).
        ring_valid: a ring force exists (at least ``processing.min_modules`` valid modules and
            the offsets known), shape (R,).
        ring_n_valid: valid modules per ring, shape (R,).
        module_valid: per ring, its modules' validity (K_r,) (calibration, rail, silent,
            stuck, pose) at its latest sample.
        fy_n, fz_n, fy_se_n, fz_se_n: the vehicle (sum over rings; NaN when any ring is).
        valid: every ring valid.
        delay_ns: the update's stamp minus ``t_ns`` [ns]: 0 where every ring shares the
            stamp, :data:`HOLD_UPDATES` reference periods where rings have their own stamps
            (the other rings are interpolated onto ``t_ns``, which needs their sample after
            it).
        ready: False on the first update with own ring stamps, which only takes the sample
            in (its estimate comes with the next update, or :meth:`OnlineEstimator.flush`).
    """

    t_ns: int
    phase: str
    ring_fy_n: FloatArray
    ring_fz_n: FloatArray
    ring_fy_se_n: FloatArray
    ring_fz_se_n: FloatArray
    ring_valid: BoolArray
    ring_n_valid: IntArray
    module_valid: list[BoolArray]
    fy_n: float = math.nan
    fz_n: float = math.nan
    fy_se_n: float = math.nan
    fz_se_n: float = math.nan
    valid: bool = False
    delay_ns: int = 0
    ready: bool = True


@dataclass
class _Ring:
    """One ring's constants and preallocated state."""

    ring: Ring
    cols: slice
    slope: FloatArray
    offset_counts: FloatArray
    cal_ok: BoolArray
    rail_hi: float | None
    lags_ns: list[tuple[float, IntArray]]
    static_a: FloatArray  # (K, 4): static reading = a @ [gx, gy, gz, h] + c
    static_c: FloatArray
    smooth: TrailingMean
    play: PlayInverse
    stuck: StuckTracker
    lowpass: CausalLowpass | None
    w_y: FloatArray  # (2^K, K) force weights per validity mask (NaN rows: no fit)
    w_z: FloatArray
    bits: IntArray
    slope_rel_se: FloatArray
    hyst_rel_se: FloatArray
    hyst_floor: FloatArray
    history: History
    dp: FloatArray = field(init=False)
    residual: FloatArray = field(init=False)  # dP - dP_s, before the low-pass [Pa]
    dyn: FloatArray = field(init=False)
    valid: BoolArray = field(init=False)
    feed: BoolArray = field(init=False)
    offset_pa: FloatArray = field(init=False)
    dp_quiet: FloatArray = field(init=False)
    h_quiet: FloatArray = field(init=False)
    # per validity mask, after zeroing: noise + offset variance of F_y and F_z [N^2]
    var_y: FloatArray = field(init=False)
    var_z: FloatArray = field(init=False)
    # this sample's row (FY ... WEIGHTS), the rows of the last few samples, one row's scratch
    row: FloatArray = field(init=False)
    held: Held = field(init=False)
    row_at: FloatArray = field(init=False)
    last_t_ns: int | None = None
    # the hot path's Python-list forms (pipeline/online/causal.py: with K <= 12, scalar math
    # beats numpy calls); the arrays above are kept equal to them after every step
    fast: _Lists = field(init=False)
    floor0: FloatArray = field(init=False)  # hyst_floor, NaN as 0 [Pa^2]

    def __post_init__(self) -> None:
        k = self.ring.n_modules
        for name in ("dp", "residual", "dyn", "offset_pa", "dp_quiet", "h_quiet"):
            setattr(self, name, np.zeros(k))
        self.valid = np.zeros(k, dtype=bool)
        self.feed = np.zeros(k, dtype=bool)
        self.var_y = np.zeros(self.w_y.shape[0])
        self.var_z = np.zeros(self.w_z.shape[0])
        self.row = np.full(WEIGHTS + 2 * k, np.nan)
        self.held = Held(WEIGHTS + 2 * k)
        self.row_at = np.full(WEIGHTS + 2 * k, np.nan)
        self.floor0 = np.where(np.isfinite(self.hyst_floor), self.hyst_floor, 0.0)


class _Lists:
    """One ring's constants and state as Python lists, for :meth:`OnlineEstimator._ring_step`
    and :meth:`OnlineEstimator._ring_row`; built from the :class:`_Ring` arrays (and the
    frozen ones again by :meth:`OnlineEstimator._close_window`)."""

    def __init__(self, st: _Ring, n_hist: int) -> None:
        k = st.ring.n_modules
        self.k = range(k)
        self.absolute = st.ring.absolute
        self.slope: list[float] = st.slope.tolist()
        self.offset_counts: list[float] = st.offset_counts.tolist()
        self.static_a: list[list[float]] = st.static_a.tolist()
        self.static_c: list[float] = st.static_c.tolist()
        self.slope_rel_se: list[float] = st.slope_rel_se.tolist()
        self.hyst_rel_se: list[float] = st.hyst_rel_se.tolist()
        self.lags = [(lag, mods.tolist()) for lag, mods in st.lags_ns]
        self.freeze(st)
        nan = math.nan
        self.static = [nan] * k
        self.dp = [nan] * k
        self.valid = [False] * k
        self.dyn = [nan] * k
        self.removed = [0.0] * k
        self.rate = [nan] * k
        # the static readings of the last n_hist samples, a ring buffer (newest at hist_pos)
        self.hist = [[nan] * k for _ in range(max(1, n_hist))]
        self.hist_pos = 0
        # per validity mask: has a fit, and the weights stacked as (w_y^2, w_z^2, w_y, w_z)
        self.fits: list[bool] = np.isfinite(st.w_y[:, 0]).tolist()
        self.terms_w = np.stack([st.w_y * st.w_y, st.w_z * st.w_z, st.w_y, st.w_z], axis=1)
        self.terms_x = np.zeros((3, k))  # the sample's (cal^2, hyst^2, rate) of reading_terms

    def freeze(self, st: _Ring) -> None:
        """The constants the quiet window sets (or that it changes: ``cal_ok``)."""
        self.cal_ok: list[bool] = st.cal_ok.tolist()
        self.offset_pa: list[float] = st.offset_pa.tolist()
        self.dp_quiet: list[float] = st.dp_quiet.tolist()
        self.h_quiet: list[float] = st.h_quiet.tolist()
        self.var_y: list[float] = st.var_y.tolist()
        self.var_z: list[float] = st.var_z.tolist()


def _static_map(ring: Ring, campaign: Campaign) -> tuple[FloatArray, FloatArray]:
    """The affine map of :func:`ring_static_reading`: readings = A [g_b, h] + c, from the
    function itself on the origin and the four unit inputs (it is affine in both)."""
    v = campaign.vehicle
    basis = np.vstack([np.zeros(4), np.eye(4)])
    h = basis[:, 3] if ring.absolute else None
    out = ring_static_reading(basis[:, :3], h, ring, v)
    c = out[0]
    return (out[1:] - c).T.copy(), c.copy()


def _mask_weights(ring: Ring, campaign: Campaign) -> tuple[FloatArray, FloatArray, IntArray]:
    """Force weights (2^K, K) [N/Pa] for every validity mask, row = sum_k valid_k 2^k."""
    k = ring.n_modules
    if k > MAX_PRECOMPUTED_MODULES:
        raise ValueError(
            f"ring {ring.name!r}: {k} modules; the online estimator precomputes every "
            f"validity mask for up to {MAX_PRECOMPUTED_MODULES}"
        )
    bits = (1 << np.arange(k)).astype(np.int64)
    masks = (np.arange(2**k)[:, None] & bits[None, :]) > 0
    p = campaign.processing
    wy, wz = force_weights(
        masks,
        ring.gamma,
        ring.port_separation_rad,
        p.fourier_modes,
        p.min_modules,
        p.mode_rule,
        ring.radius_m,
        ring.segment_length_m,
        ring.absolute,
    )
    return wy, wz, bits


class OnlineEstimator:
    """Ring and vehicle forces, sample by sample, from a calibration and a campaign manifest.

    Args:
        campaign: the campaign (vehicle geometry and ``processing`` settings).
        calibration: per (ring, module) slope, offset and failed flag
            (:func:`pipeline.io.sidecars.read_calibration`).
        corrections: clock offset, loop widths and play weight
            (:func:`pipeline.io.sidecars.read_corrections`).
        errors: the calibration's stated errors, for the standard errors (None: noise and
            offset terms only).
        sample_rate_hz: the pressure sample rate, for the smoothing span, the static rate and
            the low-pass (``processing.lowpass_hz``).
        quiet_window_ns: the quiet window [ns] whose mean zeroes each module; None: from the
            first sample for ``processing.quiet_min_duration_s``, unless :meth:`event` gives
            ``quiet_start`` / ``disturbance_start`` first (the offline rule, causally).
        smooth_s: span of the trailing mean the play compensation runs on [s].
        quiet_window_s: the manifest's ``quiet_window_s`` of the trial [s from the first
            sample] (wins over the events, as offline).
    """

    def __init__(
        self,
        campaign: Campaign,
        calibration: dict[tuple[str, int], SensorCalibration],
        corrections: Corrections,
        errors: CalibrationErrors | None = None,
        sample_rate_hz: float = 200.0,
        quiet_window_ns: tuple[int, int] | None = None,
        smooth_s: float = ONLINE_SMOOTH_S,
        quiet_window_s: tuple[float, float] | None = None,
    ) -> None:
        self.campaign = campaign
        self.corrections = corrections
        self.errors = errors
        self.sample_rate_hz = float(sample_rate_hz)
        dt = 1.0 / self.sample_rate_hz
        proc = campaign.processing
        self._min_modules = proc.min_modules
        self._window = quiet_window_ns
        self._window_s = quiet_window_s
        self._explicit = quiet_window_ns is not None or quiet_window_s is not None
        self._zero_ns = int(round(proc.quiet_min_duration_s * 1e9))
        smooth_n = max(1, int(round(smooth_s / dt)))
        self._rate_n = max(1, int(round(RATE_WINDOW_S / dt)))
        sections = sos(proc.lowpass_hz, self.sample_rate_hz) if proc.lowpass_hz else None
        self.rings: list[_Ring] = []
        start = 0
        for ring in campaign.vehicle.rings:
            k = ring.n_modules
            slope = np.full(k, np.nan)
            off = np.full(k, np.nan)
            ok = np.zeros(k, dtype=bool)
            for m in range(k):
                s = calibration.get((ring.name, m + 1))
                if s is None:
                    continue
                good = math.isfinite(s.slope_counts_per_pa) and s.slope_counts_per_pa != 0
                good = good and math.isfinite(s.offset_counts) and not s.failed
                ok[m] = good
                slope[m] = s.slope_counts_per_pa if good else np.nan
                off[m] = s.offset_counts if good else np.nan
            c = ring_clock_offset_s(ring, corrections)
            stagger = ring.read_stagger_s or (0.0,) * k
            lags = [
                ((c - s_k) * 1e9, np.array([j for j in range(k) if stagger[j] == s_k]))
                for s_k in sorted(set(stagger))
            ]
            widths = np.array(
                [corrections.widths_pa.get((ring.name, m + 1), 0.0) for m in range(k)]
            )
            a, c0 = _static_map(ring, campaign)
            wy, wz, bits = _mask_weights(ring, campaign)
            rel = np.zeros(k)
            h_rel = np.zeros(k)
            floor = np.zeros(k)
            if errors is not None:
                for m in range(k):
                    key = (ring.name, m + 1)
                    rel[m] = errors.slope_rel_se.get(key, 0.0)
                    w, w_se = errors.hysteresis_width.get(key, (0.0, 0.0))
                    compensated = widths[m] > 0 and w > 0
                    h_rel[m] = w_se / w if compensated else 0.0
                    floor[m] = width_floor_var(
                        w if compensated else 0.0, w_se, errors.hysteresis_width_bound.get(key)
                    )
            st = _Ring(
                ring=ring,
                cols=slice(start, start + k),
                slope=slope,
                offset_counts=off,
                cal_ok=ok,
                rail_hi=float(2**ring.adc_bits - 1) if ring.in_counts else None,
                lags_ns=lags,
                static_a=a,
                static_c=c0,
                smooth=TrailingMean(k, smooth_n),
                play=PlayInverse(widths, corrections.play_weight),
                stuck=StuckTracker(k, proc.stuck_window_s, GAP_PERIODS),
                lowpass=CausalLowpass(sections, k) if sections is not None else None,
                w_y=wy,
                w_z=wz,
                bits=bits,
                slope_rel_se=rel,
                hyst_rel_se=h_rel,
                hyst_floor=floor,
                history=History(HISTORY),
            )
            st.fast = _Lists(st, self._rate_n + 1)
            self.rings.append(st)
            start += k
        m_total = start
        self._m = m_total
        # quiet-window sums over all modules: the readings the forces are made of (after the
        # low-pass, if any) give the noise covariance (U1), as offline; the offsets are means
        # of the readings before it, as offline, and their covariance (U2) is the unfiltered
        # readings' over n (the same sums where there is no low-pass)
        self._quiet = QuietSums(m_total)
        self._res = np.zeros(m_total)
        self._raw = np.zeros(m_total)
        filtered = sections is not None
        self._quiet_raw = QuietSums(m_total) if filtered else self._quiet
        self._q_dp = np.zeros(m_total)
        self._q_h = np.zeros(m_total)
        self._ok = np.zeros(m_total)
        self.sigma_q = np.zeros((m_total, m_total))
        self._sigma_off = np.zeros((m_total, m_total))
        self._sigma_sum = np.zeros((m_total, m_total))  # sigma_q + sigma_off, once zeroed
        self._w_v = np.zeros((2, m_total))
        self._tmp = np.zeros(m_total)
        self._t_first: int | None = None
        self._from_events = False
        self._n = 0
        # the clock offset applied (0: none, the estimate within two SEs of zero): its
        # difference from the estimate is an error too, as offline (CalibrationErrors)
        self._lat_se = errors.latency_rms_error_s(corrections.clock_offset_s) if errors else 0.0
        self.phase = ZEROING
        self.period_ns = 1e9 / self.sample_rate_hz
        # own ring stamps (fixed by the first update): the reference sample is held one update
        self._own: bool | None = None
        self._t_held = np.zeros(HOLD_UPDATES + 1, dtype=np.int64)
        self._phase_held = [ZEROING] * (HOLD_UPDATES + 1)
        self._n_held = 0
        r = len(self.rings)
        self._new = np.zeros(r, dtype=bool)
        self._stamps = np.zeros(r, dtype=np.int64)
        self.estimate = Estimate(
            0,
            ZEROING,
            np.full(r, np.nan),
            np.full(r, np.nan),
            np.full(r, np.nan),
            np.full(r, np.nan),
            np.zeros(r, dtype=bool),
            np.zeros(r, dtype=np.int64),
            [st.valid for st in self.rings],
        )

    @classmethod
    def from_files(
        cls,
        calibration_path: str | Path,
        campaign: Campaign | str | Path,
        sample_rate_hz: float = 200.0,
        quiet_window_ns: tuple[int, int] | None = None,
        quiet_window_s: tuple[float, float] | None = None,
    ) -> OnlineEstimator:
        """The estimator of a calibration JSON (docs/contracts.md "calibrate") and a campaign
        manifest (or the raw folder holding it, or the loaded campaign)."""
        camp = campaign if isinstance(campaign, Campaign) else load_campaign(campaign, False)
        path = Path(calibration_path)
        doc: dict[str, Any] = read_calibration_doc(path)
        return cls(
            camp,
            read_calibration(path, doc),
            read_corrections(path, camp, doc),
            read_calibration_errors(path),
            sample_rate_hz,
            quiet_window_ns,
            quiet_window_s=quiet_window_s,
        )

    # ----------------------------------------------------------------------------------------

    def event(self, t_ns: int, label: str) -> None:
        """An event of the log (docs/contracts.md "ingest" events): ``quiet_start`` opens the
        quiet window, ``disturbance_start`` closes it (the offline ``events`` rule)."""
        if self._explicit or self.phase != ZEROING:
            return
        if label == "quiet_start" and not self._from_events:
            self._window = (int(t_ns), 2**62)
            self._from_events = True
            self._reset_sums()  # the samples before it were not quiet
        elif label == "disturbance_start":
            start = self._window[0] if self._from_events and self._window else self._t_first
            self._window = (int(start if start is not None else t_ns), int(t_ns) - 1)
            self._from_events = True

    def update(
        self,
        t_ns: int,
        counts: Sequence[npt.ArrayLike],
        g_b: npt.ArrayLike,
        height_m: float | npt.ArrayLike = math.nan,
        ring_t_ns: Sequence[int] | None = None,
    ) -> Estimate:
        """One sample: every ring's counts (K_r,) at pressure stamp ``t_ns`` [ns] (NaN: no
        value), the body-frame gravity direction g_b (3,) of the pose at that stamp (NaN: no
        pose) and, for absolute rings, the height p . up of the mocap reference point [m].
        ``ring_t_ns``: each ring's own stamp [ns] where rings have their own electronics
        (None: every ring at ``t_ns``); ``g_b`` (R, 3) and ``height_m`` (R,) then give the
        attitude at each ring's stamp (one (3,) and one scalar: the same for every ring).

        Returns the same :class:`Estimate` every call, updated in place.
        """
        t = int(t_ns)
        if self._t_first is None:
            self._t_first = t
            if self._window_s is not None:
                a, b = self._window_s
                self._window = (t + int(round(a * 1e9)), t + int(round(b * 1e9)))
            elif self._window is None:
                self._window = (t, t + self._zero_ns)
        if self._own is None:
            self._own = ring_t_ns is not None and len(self.rings) > 1
        g_all = np.asarray(g_b, dtype=np.float64)
        h_all = np.asarray(height_m, dtype=np.float64)
        stamps = self._stamps
        for r, st in enumerate(self.rings):
            t_r = t if ring_t_ns is None else int(ring_t_ns[r])
            # another ring's sample seen before (its latest, given again) is not a new one
            self._new[r] = r == 0 or st.last_t_ns is None or t_r > st.last_t_ns
            stamps[r] = t_r
            if not self._new[r]:
                continue
            st.last_t_ns = t_r
            g_r = g_all[r] if g_all.ndim == 2 else g_all
            h_r = float(h_all[r]) if h_all.ndim == 1 else float(h_all)
            st.history.push(t_r, g_r, h_r)
        window = self._window
        assert window is not None
        if self.phase == ZEROING and t > window[1]:
            self._close_window()
        self._ok.fill(False)
        self._res.fill(0.0)
        self._raw.fill(0.0)
        in_window = False
        for r, st in enumerate(self.rings):
            if self._new[r]:
                in_window |= self._take(st, int(stamps[r]), counts[r], window)
        self._accumulate(in_window)
        self._n += 1
        est = self.estimate
        if not self._own:
            est.t_ns, est.phase, est.delay_ns, est.ready = t, self.phase, 0, True
            self._assemble([st.row for st in self.rings])
            return est
        self._t_held[self._n_held] = t
        self._phase_held[self._n_held] = self.phase
        self._n_held += 1
        if self._n_held <= HOLD_UPDATES:
            for st in self.rings:
                st.row_at.fill(np.nan)
            self._assemble([st.row_at for st in self.rings])
            est.t_ns, est.phase, est.delay_ns, est.ready = t, self.phase, 0, False
            return est
        return self._pop(t)

    def ring_sample(
        self,
        r: int,
        t_ns: int,
        counts: npt.ArrayLike,
        g_b: npt.ArrayLike,
        height_m: float = math.nan,
    ) -> None:
        """One sample of ring ``r`` >= 1 (own electronics) stamped ``t_ns`` [ns], taken in
        before the next :meth:`update`: for a ring that gives two samples within one reference
        period (jitter), so that each of its samples is used, as offline. The sample the
        next update gives for that ring must then be a later one (or the same, skipped)."""
        st = self.rings[r]
        t = int(t_ns)
        if self._window is None or (st.last_t_ns is not None and t <= st.last_t_ns):
            return
        self._own = True
        st.last_t_ns = t
        st.history.push(t, np.asarray(g_b, dtype=np.float64), float(height_m))
        if self.phase == ZEROING and t > self._window[1]:
            self._close_window()
        self._ok.fill(False)
        self._res.fill(0.0)
        self._raw.fill(0.0)
        self._accumulate(self._take(st, t, counts, self._window))

    def _take(self, st: _Ring, t_r: int, counts: npt.ArrayLike, window: tuple[int, int]) -> bool:
        """Step one ring on a new sample; its row held; whether it lies in the quiet window."""
        self._ring_step(st, t_r, np.asarray(counts, dtype=np.float64))
        inside = self.phase == ZEROING and window[0] <= t_r <= window[1]
        # each ring's samples inside the window by its own stamp (offline: window.mask)
        if inside:
            self._res[st.cols] = np.where(st.valid, st.dyn, 0.0)
            self._raw[st.cols] = np.where(st.valid, st.residual, 0.0)
            self._ok[st.cols] = st.valid
            self._q_dp[st.cols] += np.where(st.valid, st.dp, 0.0)
            self._q_h[st.cols] += np.where(st.valid, st.fast.removed, 0.0)
        if self.phase == RUNNING:
            self._ring_row(st)
        else:
            st.row.fill(np.nan)
            st.row[N_VALID] = int(np.count_nonzero(st.valid))
        if self._own:
            st.held.push(t_r, st.row)
        return inside

    def _accumulate(self, in_window: bool) -> None:
        """The quiet window's sums over the modules sampled together (``_res``, ``_ok``)."""
        if in_window:
            self._quiet.add(self._res, self._ok)
            if self._quiet_raw is not self._quiet:
                self._quiet_raw.add(self._raw, self._ok)

    def flush(self) -> Estimate:
        """The estimate of the oldest reference sample still held (own ring stamps), from the
        samples known now; ``ready`` False when none is held (call until then at a log's
        end)."""
        if not self._own or self._n_held == 0:
            self.estimate.ready = False
            return self.estimate
        return self._pop(int(self._t_held[self._n_held - 1]))

    def _pop(self, t_now: int) -> Estimate:
        t_q, phase_q = int(self._t_held[0]), self._phase_held[0]
        self._t_held[:-1] = self._t_held[1:]
        self._phase_held[:-1] = self._phase_held[1:]
        self._n_held -= 1
        return self._emit(t_q, phase_q, t_now)

    def _emit(self, t_q: int, phase_q: str, t_now: int) -> Estimate:
        """The estimate at reference stamp ``t_q``: every ring's held rows there (the first
        ring's own sample; the chord of another's, docs/online.md)."""
        first = self.rings[0].held  # its own sample at t_q (the chord there, w = 0)
        rows = [first.rows[int(np.searchsorted(first.t_ns[: first.size], t_q))]]
        rows += [st.held.at(t_q, self.period_ns, st.row_at) for st in self.rings[1:]]
        self._assemble(rows)
        est = self.estimate
        est.t_ns, est.phase, est.delay_ns, est.ready = t_q, phase_q, t_now - t_q, True
        return est

    # ----------------------------------------------------------------------------------------

    def _ring_step(self, st: _Ring, t: int, counts: FloatArray) -> None:
        """Calibrated, compensated, static-free reading of one ring's modules (in ``st``)."""
        f = st.fast
        c = counts.tolist()
        stuck = st.stuck.step_values(t, c)
        rail = st.rail_hi
        ok, off, slope = f.cal_ok, f.offset_counts, f.slope
        feed = [False] * len(c)
        dp = f.dp
        for k, v in enumerate(c):
            feed[k] = math.isfinite(v) and ok[k] and not stuck[k] and (rail is None or 0 < v < rail)
            dp[k] = (v - off[k]) / slope[k]
        ms = st.smooth.push_values(dp, feed)
        hyst = st.play.step_values(ms, feed)
        static, sa = f.static, f.static_a
        for lag, mods in f.lags:
            g0, g1, g2, g3 = st.history.values_at(t - lag, MAX_POSE_GAP_NS)
            for k in mods:
                a = sa[k]
                v = a[0] * g0 + a[1] * g1 + a[2] * g2
                static[k] = v + a[3] * g3 if f.absolute else v
        valid, residual, sc = f.valid, [0.0] * len(c), f.static_c
        for k in f.k:
            dp[k] -= hyst[k]
            static[k] += sc[k]
            valid[k] = feed[k] and math.isfinite(static[k])
            residual[k] = dp[k] - static[k]
        # from the first sample on, the quiet window's too (its noise covariance is the
        # filtered readings', as offline); linear with unit DC gain, so filtering the
        # residual and then removing the offset is filtering dP - dP_s - o
        dyn = residual if st.lowpass is None else st.lowpass.step_values(residual, valid)
        # static rate over RATE_WINDOW_S, backwards (the latency term)
        f.hist_pos = (f.hist_pos + 1) % len(f.hist)
        f.hist[f.hist_pos][:] = static
        oldest = f.hist[(f.hist_pos + 1) % len(f.hist)]
        per_s = self.sample_rate_hz / self._rate_n
        o, rate = f.offset_pa, f.rate
        for k in f.k:
            f.dyn[k] = dyn[k] - o[k]
            rate[k] = (static[k] - oldest[k]) * per_s
        f.removed[:] = hyst
        st.dp[:] = dp
        st.residual[:] = residual
        st.dyn[:] = f.dyn
        st.valid[:] = valid
        st.feed[:] = feed

    def _reset_sums(self) -> None:
        self._quiet.reset()
        self._quiet_raw.reset()
        for a in (self._q_dp, self._q_h):
            a.fill(0.0)

    def _close_window(self) -> None:
        """Freeze the offsets and the quiet covariance; precompute the masks' variances."""
        n = self._quiet.count()
        mean = self._quiet_raw.mean()  # the offsets: means of the unfiltered readings
        self.sigma_q = self._quiet.covariance()
        with np.errstate(invalid="ignore", divide="ignore"):
            so = self._quiet_raw.covariance() / np.sqrt(np.outer(n, n))
        self._sigma_off = np.where(np.isfinite(so), so, 0.0)
        for st in self.rings:
            k_n = n[st.cols]
            st.offset_pa[:] = mean[st.cols]
            with np.errstate(invalid="ignore", divide="ignore"):
                st.dp_quiet[:] = self._q_dp[st.cols] / k_n
                st.h_quiet[:] = self._q_h[st.cols] / k_n
            # a module without a quiet sample is invalid for the rest of the trial
            st.cal_ok &= k_n > 0
            blk = self.sigma_q[st.cols, st.cols]
            blk_o = self._sigma_off[st.cols, st.cols]
            hf = st.floor0
            for w, var in ((st.w_y, st.var_y), (st.w_z, st.var_z)):
                w0 = np.where(np.isfinite(w), w, 0.0)
                var[:] = np.einsum("pk,kl,pl->p", w0, blk + blk_o, w0) + (w0 * w0) @ hf
                var[~np.isfinite(w).all(axis=1)] = np.nan
            st.fast.freeze(st)
        self._sigma_sum = self.sigma_q + self._sigma_off
        self.phase = RUNNING

    def _ring_row(self, st: _Ring) -> None:
        """This sample's force of one ring into ``st.row`` (:data:`ROW`; NaN forces where the
        ring is not valid): the fit w(mask) . dP_dyn (S(23)) and its variances."""
        row = st.row
        f = st.fast
        k = st.ring.n_modules
        code = n_valid = 0
        for j, v in enumerate(f.valid):
            if v:
                code |= 1 << j
                n_valid += 1
        if not (n_valid >= self._min_modules and f.fits[code]):
            row.fill(np.nan)
            row[N_VALID] = n_valid
            return
        wy, wz = st.w_y[code], st.w_z[code]
        x = self._tmp[:k]
        x[:] = [d if v else 0.0 for d, v in zip(f.dyn, f.valid, strict=True)]
        fy, fz = float(wy @ x), float(wz @ x)
        row[WEIGHTS : WEIGHTS + k] = wy
        row[WEIGHTS + k : WEIGHTS + 2 * k] = wz
        # the forces stage's per-sample terms (pipeline.physics.uncertainty: scaled_square and
        # reading_terms, here on lists and in one einsum of the same sums of products)
        cal_sq, hyst_sq, rate = [0.0] * k, [0.0] * k, [0.0] * k
        for j in f.k:
            a = (f.dp[j] - f.dp_quiet[j]) * f.slope_rel_se[j]
            cal_sq[j] = a * a if math.isfinite(a) else 0.0
            b = (f.removed[j] - f.h_quiet[j]) * f.hyst_rel_se[j]
            hyst_sq[j] = b * b if math.isfinite(b) else 0.0
            r = f.rate[j]
            rate[j] = r if math.isfinite(r) else 0.0
        tx = f.terms_x
        tx[0], tx[1], tx[2] = cal_sq, hyst_sq, rate
        (cy, hy, _), (cz, hz, _), (_, _, ly), (_, _, lz) = np.einsum(
            "pk,qk->pq", f.terms_w[code], tx
        ).tolist()
        lat_var = self._lat_se**2
        per_y, per_z = cy + hy, cz + hz
        var_y = f.var_y[code] + per_y + ly**2 * lat_var
        var_z = f.var_z[code] + per_z + lz**2 * lat_var
        row[:WEIGHTS] = (fy, fz, var_y, var_z, per_y, per_z, ly, lz, n_valid)

    def _assemble(self, rows: Sequence[FloatArray]) -> None:
        """The estimate from each ring's row at one instant (its own sample's, or the chord of
        two of its samples): ring forces, the vehicle's sums and standard errors."""
        est = self.estimate
        self._w_v.fill(0.0)
        fy_v = fz_v = 0.0
        var_v = [0.0, 0.0]
        lat_v = [0.0, 0.0]
        all_valid = True
        for r, (st, row_a) in enumerate(zip(self.rings, rows, strict=True)):
            k = st.ring.n_modules
            row: list[float] = row_a[:WEIGHTS].tolist()
            nv = row[N_VALID]
            est.ring_n_valid[r] = int(round(nv)) if math.isfinite(nv) else 0
            fy, fz = row[FY], row[FZ]
            ok = math.isfinite(fy) and math.isfinite(fz)
            est.ring_valid[r] = ok
            if not ok:
                est.ring_fy_n[r] = est.ring_fz_n[r] = math.nan
                est.ring_fy_se_n[r] = est.ring_fz_se_n[r] = math.nan
                all_valid = False
                continue
            est.ring_fy_n[r], est.ring_fz_n[r] = fy, fz
            fy_v += fy
            fz_v += fz
            self._w_v[0, st.cols] = row_a[WEIGHTS : WEIGHTS + k]
            self._w_v[1, st.cols] = row_a[WEIGHTS + k : WEIGHTS + 2 * k]
            # max(., 0): a noise-free quiet window's covariance rounds to -1e-17
            est.ring_fy_se_n[r] = math.sqrt(max(row[VAR], 0.0))
            est.ring_fz_se_n[r] = math.sqrt(max(row[VAR + 1], 0.0))
            for i in range(2):
                var_v[i] += row[PER + i]  # the per-module terms add over rings
                lat_v[i] += row[LAT + i]  # the rates, before squaring
        est.valid = all_valid
        if not all_valid:
            est.fy_n = est.fz_n = est.fy_se_n = est.fz_se_n = math.nan
            return
        est.fy_n, est.fz_n = fy_v, fz_v
        for i in range(2):
            w = self._w_v[i]
            np.dot(self._sigma_sum, w, out=self._tmp)
            base = float(w @ self._tmp)
            lat = lat_v[i] ** 2 * self._lat_se**2
            se = math.sqrt(max(base + var_v[i] + lat + self._vehicle_floor(w), 0.0))
            if i == 0:
                est.fy_se_n = se
            else:
                est.fz_se_n = se

    def _vehicle_floor(self, w: FloatArray) -> float:
        tot = 0.0
        for st in self.rings:
            ws = w[st.cols]
            tot += float((ws * ws) @ st.floor0)
        return tot
