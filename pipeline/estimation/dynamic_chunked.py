"""``dynamic`` of a long trial in bounded memory: each ring read and computed a chunk of
samples at a time, with the values of :func:`pipeline.estimation.dynamic.compute_dynamic` bit
for bit (docs/dynamic-forces.md "Long trials").

Pure: no files. The caller gives, per ring, what one look at its times decides
(:class:`RingSpan`) and a way to read any stretch of its samples forward
(:data:`Opener`); :class:`ChunkedDynamic` then reads every ring a few times over, holding
one chunk (plus :func:`context_samples` either side) and a fixed number of small records:

1. the stuck runs (:func:`pipeline.physics.failures.stuck_mask`), with the open run of each
   module carried from chunk to chunk (a run is stuck or not once it has ended);
2. with the play compensation on, the module readings that bridge a gap in the smoothing
   (:func:`pipeline.physics.hysteresis.smoothed_columns` interpolates a gap from its two
   ends, which may lie chunks away) and the count of usable readings per module;
3. the quiet windows' means (the offsets, their drift): the samples inside the windows kept,
   the play's state carried across the chunks;
4. the rows, chunk by chunk, with the offsets known and the play's state carried again.

What every chunk computes is the whole trial's arithmetic on the same samples: the play
(H2) is a clamp whose state is one number per module; the smoothing's inner values are sums
over their own window, its first and last values the fit of the trial's first and last
samples; the attitude's shift onto the pressure clock interpolates between the samples either
side (:func:`pipeline.estimation.align.shift_onto_clock` with the log's span). The trial's
median sample spacing comes from the caller (:class:`RingSpan`).

Not covered (the caller computes such a trial ring by ring instead,
:class:`pipeline.estimation.dynamic.DynamicPass`): a quiet window found from the data (its
noise floor is a percentile over the whole trial), the low-pass (zero phase over whole
stretches) and the widths refitted on the trial (:func:`supported`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from pipeline.config import Campaign, Ring
from pipeline.errors import StageError
from pipeline.estimation.dynamic import (
    CALIBRATION,
    COMPENSATION_SMOOTH_S,
    FAILURES,
    POSE,
    Corrections,
    DynamicResult,
    RingData,
    RingPart,
    SensorCalibration,
    calibration_arrays,
    offset_line,
    offset_records,
    ring_clock_offset_s,
    ring_widths,
    shifted,
    staggered_static,
)
from pipeline.estimation.quiet import (
    QuietWindow,
    after_from_events,
    from_events,
    from_manifest,
)
from pipeline.physics import failures as fl
from pipeline.physics import hysteresis as hy
from pipeline.physics import savgol
from pipeline.physics.hydrostatics import ring_static_reading
from pipeline.physics.sensor import dp_from_counts

if TYPE_CHECKING:
    import pandas as pd

    from pipeline.io.contracts import Columns

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
CodeArray = npt.NDArray[np.int8]

#: a forward reader of one ring: ``read(a, b)`` gives its samples ``a .. b - 1``; ``a`` and
#: ``b`` never decrease from one call to the next
ChunkReader = Callable[[int, int], RingData]

#: ``open(r, counts_only)``: a fresh :data:`ChunkReader` of ring ``r`` (manifest order); with
#: ``counts_only`` its samples need only times and counts (the attitude may be empty)
Opener = Callable[[int, bool], ChunkReader]


@dataclass(frozen=True)
class RingSpan:
    """What one look at a ring's times (and its plate column) decides for the whole trial.

    Attributes:
        n_samples: T.
        t_first_ns, t_last_ns: its first and last sample time [ns] (increasing times).
        period_ns: ``np.median(np.diff(t_ns))`` of all its times [ns], exactly.
        has_plate: a finite plate position at one of its samples at least.
    """

    n_samples: int
    t_first_ns: int
    t_last_ns: int
    period_ns: float
    has_plate: bool = False


def supported(campaign: Campaign, corr: Corrections) -> bool:
    """Whether a trial's processing is one :class:`ChunkedDynamic` computes (module
    docstring): no low-pass, no widths refitted on the trial, and rings of two modules or
    more (numpy sums a single column pairwise, not row after row: :class:`_Window`)."""
    return (
        campaign.processing.lowpass_hz is None
        and not corr.trial_widths
        and all(r.n_modules > 1 for r in campaign.vehicle.rings)
    )


def plan_windows(
    spans: Sequence[RingSpan],
    events: Columns | pd.DataFrame | None,
    manifest_window_s: tuple[float, float] | None,
) -> tuple[QuietWindow, QuietWindow | None] | None:
    """The quiet windows before and after the disturbance as
    :func:`pipeline.estimation.quiet.find_quiet_window` and
    :func:`pipeline.estimation.quiet.find_quiet_window_after` choose them when neither comes
    from the data; None where one would (the caller computes the trial whole). Whether the
    windows hold a valid sample of the first ring is checked later, on its samples."""
    if not spans or spans[0].n_samples == 0:
        return None  # no samples: the whole read names it
    t_first = int(min(s.t_first_ns for s in spans if s.n_samples))
    ev = None
    if events is not None and len(events):
        labels = np.array([str(x) for x in events["label"]], dtype=object)
        ev = (np.asarray(events["t_ns"], dtype=np.int64), labels)
    before: QuietWindow | None = None
    if manifest_window_s is not None:
        before = from_manifest(manifest_window_s, t_first)
    elif ev is not None and ev[0].size:
        before = from_events(ev[0], ev[1], t_first)
    if before is None:
        return None
    after = None
    if ev is not None and ev[0].size:
        after = after_from_events(ev[0], ev[1], before, spans[0].t_last_ns)
    if after is None and spans[0].has_plate:
        return None  # would come from the data (a plate stream)
    if after is not None and after.t_start_ns <= before.t_end_ns:
        after = None
    return before, after


def context_samples(ring: Ring, corr: Corrections, period_ns: float, smooth: int) -> int:
    """Samples read either side of a chunk: the smoothing's window (and its edge fits, n
    samples) and four times the attitude shift's reach in sample periods (its bracketing
    samples; checked on every chunk)."""
    c = ring_clock_offset_s(ring, corr)
    reach_s = max(abs(c - s) for s in (0.0, *ring.read_stagger_s))
    reach = int(math.ceil(reach_s * 1e9 / period_ns)) if period_ns > 0 else 0
    return max(2 * (smooth | 1) + 2, 4 * reach + 8, 16)


@dataclass
class _Window:
    """One quiet window's sums over one ring's samples, gathered chunk by chunk: the sum of
    the valid residuals and their count per module, and how often each failure code occurs
    in it. numpy sums a (T, K) array over its rows one row after the other (K > 1), so adding
    each chunk's rows to the sum so far gives the whole trial's sum, bit for bit."""

    window: QuietWindow
    n_k: int
    total: FloatArray = field(init=False)
    count: IntArray = field(init=False)
    codes: IntArray = field(init=False)

    def __post_init__(self) -> None:
        self.total = np.zeros(self.n_k)
        self.count = np.zeros(self.n_k, np.int64)
        self.codes = np.zeros((len(FAILURES), self.n_k), np.int64)

    def add(self, t_ns: IntArray, residual: FloatArray, valid: BoolArray, codes: CodeArray) -> None:
        inside = self.window.mask(t_ns)
        if not inside.any():
            return
        rows = np.where(valid[inside], residual[inside], 0.0)
        self.total = np.concatenate([self.total[None, :], rows]).sum(axis=0)
        self.count += valid[inside].sum(axis=0)
        for k in range(self.n_k):
            self.codes[:, k] += np.bincount(codes[inside, k], minlength=len(FAILURES))

    def means(self) -> tuple[FloatArray, IntArray]:
        """The mean valid residual per module (NaN without a valid sample) and the count."""
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(self.count > 0, self.total / self.count, np.nan)
        return mean, self.count


@dataclass
class _Ring:
    """What the passes over one ring decide for its chunks."""

    index: int
    ring: Ring
    span: RingSpan
    slope: FloatArray
    offset: FloatArray
    cal_failed: BoolArray
    widths: FloatArray
    smooth: int
    margin: int
    stuck: list[tuple[IntArray, IntArray]] = field(default_factory=list)
    #: with the smoothing on: usable readings per module, and per chunk the last usable one
    #: before its context and the first after it (index, value) per module
    n_usable: IntArray | None = None
    before: list[list[tuple[int, float] | None]] = field(default_factory=list)
    beyond: list[list[tuple[int, float] | None]] = field(default_factory=list)
    head: FloatArray | None = None  # the smoothing's first m values (m, K)
    tail: FloatArray | None = None  # and its last m
    off: FloatArray | None = None
    drift: FloatArray | None = None
    excluded: dict[int, int] = field(default_factory=dict)  # module -> failure code

    @property
    def hysteresis(self) -> bool:
        return bool((self.widths > 0).any())

    @property
    def smoothing(self) -> bool:
        n = self.smooth if self.smooth % 2 else self.smooth + 1
        return self.hysteresis and n >= 5 and self.span.n_samples >= n


class ChunkedDynamic:
    """The dynamic table of a trial a chunk at a time (module docstring): :meth:`parts`
    yields each ring's rows ``chunk_samples`` samples at a time, in manifest order; then
    :meth:`result` gives the trial's records (as :meth:`DynamicPass.result`)."""

    def __init__(
        self,
        campaign: Campaign,
        calibration: dict[tuple[str, int], SensorCalibration],
        trial: str,
        spans: Sequence[RingSpan],
        open_ring: Opener,
        windows: tuple[QuietWindow, QuietWindow | None],
        corrections: Corrections,
        chunk_samples: int,
    ) -> None:
        if not spans or spans[0].n_samples == 0:
            raise StageError(f"trial {trial!r}: no pressure samples")
        self.campaign, self.calibration, self.trial = campaign, calibration, trial
        self.spans, self.open_ring, self.corr = list(spans), open_ring, corrections
        self.window, self.after = windows
        self.chunk = max(int(chunk_samples), 1)
        self.names = tuple(r.name for r in campaign.vehicle.rings)
        self._early: list[str] = []
        self._late: list[str] = []
        self.width_records: list[dict[str, Any]] = []
        self.offsets: list[dict[str, Any]] = []
        self.intervals: list[dict[str, Any]] = []

    # ----------------------------------------------------------------------------------
    def _chunks(self, n_t: int) -> list[tuple[int, int]]:
        return [(a, min(a + self.chunk, n_t)) for a in range(0, n_t, self.chunk)]

    def _setup(self, r: int) -> _Ring:
        ring = self.campaign.vehicle.rings[r]
        span = self.spans[r]
        slope, offset, cal_failed = calibration_arrays(ring, self.calibration, self._early)
        dt_s = span.period_ns * 1e-9 if span.n_samples > 1 else 0.005
        smooth = max(1, int(round(COMPENSATION_SMOOTH_S / dt_s)))
        empty = RingData(
            ring, np.zeros(0, np.int64), np.zeros((0, ring.n_modules)), np.zeros((0, 3)),
            np.zeros(0, bool), np.zeros(0), np.zeros(0), None,
        )  # fmt: skip
        widths = ring_widths(
            empty, np.zeros((0, ring.n_modules)), slope, np.zeros((0, ring.n_modules)),
            self.corr, smooth, self.width_records,
        )  # fmt: skip
        margin = context_samples(ring, self.corr, span.period_ns, smooth)
        return _Ring(r, ring, span, slope, offset, cal_failed, widths, smooth, margin)

    def _context(self, rg: _Ring, a: int, b: int) -> tuple[int, int]:
        return max(0, a - rg.margin), min(rg.span.n_samples, b + rg.margin)

    # ---------------------------------------------------------------- pass 1: stuck runs
    def _stuck_runs(self, rg: _Ring) -> None:
        """The stuck runs of every module (:func:`pipeline.physics.failures.stuck_mask`: a
        run of equal readings not across a gap, at least ``stuck_window_s`` long, while
        another module changed), the open run of each module carried from chunk to chunk."""
        n_t, n_k = rg.span.n_samples, rg.ring.n_modules
        window_ns = int(round(self.campaign.processing.stuck_window_s * 1e9))
        med = rg.span.period_ns
        found: list[list[tuple[IntArray, IntArray]]] = [[] for _ in range(n_k)]
        if n_t >= 2:
            read = self.open_ring(rg.index, True)
            prev_c: FloatArray | None = None
            prev_t = 0
            others_end = np.zeros(n_k, np.int64)  # the others' changes up to the last sample
            # the open run of each module: first index, its time, finite there, others there
            run = np.zeros((4, n_k), np.int64)
            for a, b in self._chunks(n_t):
                rd = read(a, b)
                c, t = rd.counts, rd.t_ns
                first = prev_c is None
                cc = c if prev_c is None else np.vstack([prev_c[None, :], c])
                tt = t if first else np.concatenate([[prev_t], t])
                ff = np.isfinite(cc)
                step = (cc[1:] != cc[:-1]) & ff[1:] & ff[:-1]
                changed = np.zeros(c.shape, bool)
                changed[c.shape[0] - step.shape[0] :] = step
                new = np.ones(c.shape, bool)  # a run starts here (NaN never equals)
                new[c.shape[0] - step.shape[0] :] = cc[1:] != cc[:-1]
                if n_t >= 3 and med > 0:
                    gap = np.diff(tt) > fl.GAP_PERIODS * med
                    new[t.size - gap.size :] |= gap[:, None]
                n_changed = changed.sum(axis=1)
                for k in range(n_k):
                    others = others_end[k] + np.cumsum(n_changed - changed[:, k])
                    st = np.flatnonzero(new[:, k])
                    if not first and st.size:  # the open run ends before the first start
                        e = int(st[0]) - 1
                        t_e, o_e = (int(t[e]), int(others[e])) if e >= 0 else (prev_t, 0)
                        if e < 0:
                            o_e = int(others_end[k])
                        if t_e - run[1, k] >= window_ns and run[2, k] and o_e - run[3, k] > 0:
                            found[k].append((np.array([run[0, k]]), np.array([a + e])))
                    if st.size:
                        s0, e0 = st[:-1], st[1:] - 1
                        hit = (t[e0] - t[s0] >= window_ns) & np.isfinite(c[s0, k])
                        hit &= others[e0] - others[s0] > 0
                        found[k].append((a + s0[hit], a + e0[hit]))
                        last = int(st[-1])
                        run[:, k] = (a + last, t[last], np.isfinite(c[last, k]), others[last])
                    others_end[k] = int(others[-1])
                prev_c, prev_t = c[-1].copy(), int(t[-1])
            for k in range(n_k):  # the last run ends with the trial
                if prev_t - run[1, k] >= window_ns and run[2, k] and others_end[k] - run[3, k] > 0:
                    found[k].append((np.array([run[0, k]]), np.array([n_t - 1])))
        rg.stuck = [
            (
                np.concatenate([s for s, _ in f] or [np.zeros(0, np.int64)]).astype(np.int64),
                np.concatenate([e for _, e in f] or [np.zeros(0, np.int64)]).astype(np.int64),
            )
            for f in found
        ]

    def _detect(self, rg: _Ring, c: FloatArray, lo: int) -> CodeArray:
        """:func:`pipeline.physics.failures.detect`'s codes of samples ``lo ..`` (counts c),
        their stuck mask from the runs of pass 1."""
        stuck = np.zeros(c.shape, dtype=bool)
        hi = lo + c.shape[0]
        for k, (s, e) in enumerate(rg.stuck):
            j0 = int(np.searchsorted(e, lo, side="left"))
            j1 = int(np.searchsorted(s, hi, side="left"))
            for s_i, e_i in zip(s[j0:j1].tolist(), e[j0:j1].tolist(), strict=True):
                stuck[max(s_i, lo) - lo : min(e_i, hi - 1) + 1 - lo, k] = True
        return fl.failure_codes(c, stuck, rg.ring.adc_bits if rg.ring.in_counts else None)

    # ------------------------------------------------- pass 2: the smoothing's gap bridges
    def _bridges(self, rg: _Ring) -> None:
        """Usable readings per module and, per chunk, the last one before its context and the
        first after it (the ends of a gap the smoothing bridges, module docstring)."""
        n_t, n_k = rg.span.n_samples, rg.ring.n_modules
        chunks = self._chunks(n_t)
        ctx = [self._context(rg, a, b) for a, b in chunks]
        before: list[list[tuple[int, float] | None]] = [[None] * n_k for _ in chunks]
        beyond: list[list[tuple[int, float] | None]] = [[None] * n_k for _ in chunks]
        n_usable = np.zeros(n_k, np.int64)
        last: list[tuple[int, float] | None] = [None] * n_k
        los = np.array([lo for lo, _ in ctx], dtype=np.int64)
        his = np.array([hi for _, hi in ctx], dtype=np.int64)
        pending: list[list[int]] = [[] for _ in range(n_k)]  # chunks still seeking beyond
        asked = 0  # chunks whose context end has been passed
        read = self.open_ring(rg.index, True)
        for a, b in chunks:
            rd = read(a, b)
            dp = dp_from_counts(rd.counts, rg.slope, rg.offset)
            codes = self._detect(rg, rd.counts, a)
            codes[:, rg.cal_failed] = CALIBRATION
            usable = (codes == fl.OK) & np.isfinite(dp)  # a finite feed (POSE is not bad)
            n_usable += usable.sum(axis=0)
            starting = range(
                int(np.searchsorted(los, a, side="left")), int(np.searchsorted(los, b, side="left"))
            )  # the chunks whose context starts here
            new = []
            while asked < len(chunks) and his[asked] < b:
                if his[asked] < n_t:
                    new.append(asked)
                asked += 1
            for k in range(n_k):
                idx = np.flatnonzero(usable[:, k]) + a
                for j in starting:
                    below = idx[idx < los[j]]
                    before[j][k] = (
                        (int(below[-1]), float(dp[below[-1] - a, k])) if below.size else last[k]
                    )
                pending[k].extend(new)
                still = []
                for j in pending[k]:
                    above = idx[idx >= his[j]]
                    if above.size:
                        beyond[j][k] = (int(above[0]), float(dp[above[0] - a, k]))
                    else:
                        still.append(j)
                pending[k] = still
                if idx.size:
                    last[k] = (int(idx[-1]), float(dp[idx[-1] - a, k]))
        rg.n_usable, rg.before, rg.beyond = n_usable, before, beyond

    # ------------------------------------------------------------------- one chunk
    def _compute(
        self, rg: _Ring, j: int, read: ChunkReader, state: list[float | None]
    ) -> tuple[RingData, FloatArray, FloatArray, CodeArray, CodeArray, FloatArray]:
        """Samples of chunk ``j``: the shifted samples, dP, static dP, failure codes, the
        detector's codes and the hysteresis removed (``state``: the play's, carried)."""
        n_t = rg.span.n_samples
        a, b = j * self.chunk, min((j + 1) * self.chunk, n_t)
        lo, hi = self._context(rg, a, b)
        rd_in = read(lo, hi)
        span = (rg.span.t_first_ns, rg.span.t_last_ns)
        c = ring_clock_offset_s(rg.ring, self.corr)
        _check_reach(rd_in.t_ns, lo, a, b, n_t, c, rg.ring, span)
        static = staggered_static(rd_in, c, self.campaign.vehicle, span)
        rd = shifted(rd_in, c, span)
        own = slice(a - lo, b - lo)
        dp = dp_from_counts(rd_in.counts, rg.slope, rg.offset)
        if static is None:
            static = ring_static_reading(rd.g_b, rd.height_m, rg.ring, self.campaign.vehicle)
        det = self._detect(rg, rd_in.counts, lo)
        codes = det.copy()
        codes[~rd.pose_valid[:, None] & (codes == fl.OK)] = POSE
        codes[:, rg.cal_failed] = CALIBRATION
        hyst = np.zeros((b - a, rg.ring.n_modules))
        dp_own = dp[own].copy()
        if rg.hysteresis:
            bad = (codes != fl.OK) & (codes != POSE)
            feed = np.where(bad, np.nan, dp)
            comp = self._compensated(rg, j, feed, lo, a, b, state)
            np.subtract(feed[own], comp, out=hyst)
            hyst[~np.isfinite(hyst)] = 0.0
            dp_own -= hyst
        out = RingData(
            rg.ring, rd.t_ns[own], rd.counts[own], rd.g_b[own], rd.pose_valid[own],
            rd.roll_rad[own], rd.pitch_rad[own],
            None if rd.plate_position_m is None else rd.plate_position_m[own],
            None if rd.height_m is None else rd.height_m[own],
        )  # fmt: skip
        return out, dp_own, static[own], codes[own], det[own], hyst

    def _compensated(
        self, rg: _Ring, j: int, feed: FloatArray, lo: int, a: int, b: int,
        state: list[float | None],
    ) -> FloatArray:  # fmt: skip
        """:func:`pipeline.physics.hysteresis.compensate_by_column` of the trial's feed at
        samples ``a .. b - 1`` (``feed``: its samples from ``lo``)."""
        weight = self.corr.play_weight
        own = slice(a - lo, b - lo)
        if weight == 0.0:
            return feed[own].copy()
        n_k = rg.ring.n_modules
        n = rg.smooth if rg.smooth % 2 else rg.smooth + 1
        out = np.empty((b - a, n_k))
        if rg.smoothing:
            filled = np.column_stack([self._filled(rg, j, feed[:, k], k, lo) for k in range(n_k)])
            m = n // 2
            if lo == 0 and rg.head is None:
                rg.head = savgol.edge_values(filled[:n], n, tail=False)
            if lo + feed.shape[0] == rg.span.n_samples and rg.tail is None:
                rg.tail = savgol.edge_values(filled[filled.shape[0] - n :], n, tail=True)
        a_w = 1.0 - weight
        for k in range(n_k):
            if rg.smoothing:
                ms = self._smoothed(rg, filled[:, k], k, lo, a, b, n, m)
                ms[~np.isfinite(feed[own, k])] = np.nan
            else:
                ms = feed[own, k].copy()
            r = a_w * hy.half_width(rg.widths[k : k + 1], weight)
            p0 = None if state[k] is None else np.array([state[k]])
            q = hy.play(ms[:, None], r, p0)
            fin = np.flatnonzero(np.isfinite(ms))
            if fin.size:
                state[k] = float(q[fin[-1], 0])
            out[:, k : k + 1] = feed[own, k : k + 1] + (weight / a_w) * (ms[:, None] - q)
        return out

    def _filled(self, rg: _Ring, j: int, x: FloatArray, k: int, lo: int) -> FloatArray:
        """The smoothing's gap-bridged column k at samples ``lo ..`` (``x``: its feed)."""
        assert rg.n_usable is not None
        n_t, n_u = rg.span.n_samples, int(rg.n_usable[k])
        if n_u >= 2 and n_u < n_t:
            v = np.isfinite(x)
            xp = np.flatnonzero(v) + lo
            fp = x[v]
            lead, trail = rg.before[j][k], rg.beyond[j][k]
            if lead is not None:
                xp, fp = np.concatenate([[lead[0]], xp]), np.concatenate([[lead[1]], fp])
            if trail is not None:
                xp, fp = np.concatenate([xp, [trail[0]]]), np.concatenate([fp, [trail[1]]])
            out: FloatArray = np.interp(np.arange(lo, lo + x.size), xp, fp)
            return out
        if n_u == 0:
            return np.zeros(x.size)
        return x.copy()

    def _smoothed(
        self, rg: _Ring, filled: FloatArray, k: int, lo: int, a: int, b: int, n: int, m: int
    ) -> FloatArray:
        n_t = rg.span.n_samples
        out = np.empty(b - a)
        p0, p1 = max(a, m), min(b, n_t - m)
        if p1 > p0:
            seg = filled[p0 - m - lo : p1 + m - lo]
            out[p0 - a : p1 - a] = savgol.centred(seg[:, None], n)[:, 0]
        if a < m:
            assert rg.head is not None
            out[: min(b, m) - a] = rg.head[a : min(b, m), k]
        if b > n_t - m:
            assert rg.tail is not None
            first = max(a, n_t - m)
            out[first - a :] = rg.tail[first - (n_t - m) : b - (n_t - m), k]
        return out

    # ------------------------------------------------------------- pass 3: the offsets
    def _offsets(self, rg: _Ring) -> None:
        n_t, n_k = rg.span.n_samples, rg.ring.n_modules
        assert self.window is not None
        win = _Window(self.window, n_k)
        aft = _Window(self.after, n_k) if self.after is not None else None
        read = self.open_ring(rg.index, False)
        state: list[float | None] = [None] * n_k
        for j, (a, b) in enumerate(self._chunks(n_t)):
            if not rg.hysteresis:  # no play state to carry: only the windows' chunks
                lo, hi = self._context(rg, a, b)
                t_rd = read(lo, hi).t_ns[a - lo : b - lo]
                if not _touches(t_rd, self.window) and not (
                    self.after is not None and _touches(t_rd, self.after)
                ):
                    continue
            rd, dp, dp_s, codes, _, _ = self._compute(rg, j, read, state)
            residual = dp - dp_s
            valid = (codes == fl.OK) & np.isfinite(residual)
            win.add(rd.t_ns, residual, valid, codes)
            if aft is not None:
                aft.add(rd.t_ns, residual, valid, codes)
        if rg.index == 0:
            if not win.codes[fl.OK].any():
                w = self.window
                raise StageError(
                    f"trial {self.trial!r}: quiet window [{w.t_start_ns}, {w.t_end_ns}] ns "
                    f"(from {w.source}) holds no valid pressure sample"
                )
            if aft is not None and not aft.codes[fl.OK].any():
                self.after, aft = None, None
        off, n_in = win.means()
        for k in np.flatnonzero(n_in == 0):
            seen = win.codes[1:, k]
            kind = 1 + int(np.argmax(seen)) if seen.any() else fl.SILENT
            rg.excluded[int(k)] = kind
            if kind != CALIBRATION:
                self._late.append(
                    f"trial {self.trial!r}: {rg.ring.name} module {k + 1} has no valid sample in "
                    f"the quiet window ({FAILURES[kind]}): excluded for the whole trial"
                )
        nan = np.full(n_k, np.nan)
        off_a, drift, n_a = nan, nan, np.zeros(n_k, np.int64)
        if aft is not None:
            off_a, n_a = aft.means()
            excluded = list(rg.excluded)  # no valid sample in the window after either
            off_a[excluded], n_a[excluded] = np.nan, 0
            drift = off_a - off
        self.offsets.extend(offset_records(rg.ring, off, n_in, off_a, drift, n_a))
        rg.off, rg.drift = off, drift

    # ------------------------------------------------------------------ pass 4: rows
    def parts(self) -> Iterator[RingPart]:
        """Each ring's rows, ``chunk_samples`` samples at a time, in manifest order."""
        for r in range(len(self.spans)):
            rg = self._setup(r)
            self._stuck_runs(rg)
            if rg.smoothing:
                self._bridges(rg)
            self._offsets(rg)
            yield from self._rows(rg)

    def _rows(self, rg: _Ring) -> Iterator[RingPart]:
        n_t, n_k = rg.span.n_samples, rg.ring.n_modules
        assert rg.off is not None and rg.drift is not None and self.window is not None
        read = self.open_ring(rg.index, False)
        state: list[float | None] = [None] * n_k
        runs: list[list[tuple[int, int, int, int]]] = [[] for _ in range(n_k)]
        open_run: list[list[int] | None] = [None] * n_k  # code, first index, its time, last t
        for j in range(len(self._chunks(n_t))):
            rd, dp, dp_s, codes, det, hyst = self._compute(rg, j, read, state)
            for k, kind in rg.excluded.items():
                codes[codes[:, k] == fl.OK, k] = kind
            residual = dp - dp_s
            valid = (codes == fl.OK) & np.isfinite(residual)
            off_t = offset_line(rd.t_ns, rg.off, rg.drift, self.window, self.after, self.corr)
            off_tk = np.broadcast_to(off_t, dp.shape)
            dyn = np.subtract(residual, off_tk, out=residual)
            _runs_of(det, rd.t_ns, open_run, runs)
            yield RingPart(rg.index, rd, dp, dp_s, off_tk, dyn, valid, codes, hyst)
        for k in range(n_k):
            run = open_run[k]
            if run is not None and run[0] != fl.OK:
                runs[k].append((run[0], run[2], run[1], run[3]))
        for k in range(n_k):
            if rg.cal_failed[k]:
                continue
            for code, first, t0, t1 in runs[k]:
                self.intervals.append(
                    {
                        "ring": rg.ring.name,
                        "module": k + 1,
                        "kind": fl.NAMES[code],
                        "t_start_ns": t0,
                        "t_end_ns": t1,
                        "n_samples": first,
                    }
                )

    def result(self, n_rows: int) -> DynamicResult:
        """The trial's records after :meth:`parts` (the rows written, ``n_rows`` of them)."""
        assert self.window is not None
        return DynamicResult(
            {}, self.window, self.offsets, self.intervals, self._early + self._late,
            self.after, self.corr, self.width_records, n_rows,
        )  # fmt: skip


def _touches(t_ns: IntArray, window: QuietWindow) -> bool:
    if not t_ns.size:
        return False
    return int(t_ns[0]) <= window.t_end_ns and int(t_ns[-1]) >= window.t_start_ns


def _runs_of(
    det: CodeArray,
    t_ns: IntArray,
    open_run: list[list[int] | None],
    runs: list[list[tuple[int, int, int, int]]],
) -> None:
    """Carry :func:`pipeline.physics.failures.intervals`' runs of equal codes over a chunk:
    ``runs[k]`` gets ``(code, samples, t_start, t_end)`` of each finished run of a failure."""
    for k in range(det.shape[1]):
        col = det[:, k]
        edges = np.flatnonzero(col[1:] != col[:-1]) + 1
        starts = np.concatenate([[0], edges]).tolist()
        ends = np.concatenate([edges - 1, [col.size - 1]]).tolist()
        for s, e in zip(starts, ends, strict=True):
            code = int(col[s])
            run = open_run[k]
            if run is not None and run[0] == code:
                run[2], run[3] = run[2] + (e - s + 1), int(t_ns[e])
                continue
            if run is not None and run[0] != fl.OK:
                runs[k].append((run[0], run[2], run[1], run[3]))
            open_run[k] = [code, int(t_ns[s]), e - s + 1, int(t_ns[e])]


def _check_reach(
    t_ns: IntArray, lo: int, a: int, b: int, n_t: int, c: float, ring: Ring,
    span: tuple[int, int],
) -> None:  # fmt: skip
    """Every shifted time of samples ``a .. b - 1`` inside the log lies between two samples of
    the context ``lo ..`` (else the chunk's shift would not be the whole log's)."""
    tf = t_ns.astype(np.float64)
    own = tf[a - lo : b - lo]
    for s in {c - x for x in (0.0, *ring.read_stagger_s)}:
        if s == 0:
            continue
        q = own - s * 1e9
        inside = (q >= span[0]) & (q <= span[1])
        i = np.searchsorted(tf, q[inside], side="right") - 1
        low_ok = lo == 0 or (i >= 0).all()
        high_ok = lo + t_ns.size == n_t or (i <= t_ns.size - 2).all()
        if not (low_ok and high_ok):
            raise StageError(
                f"ring {ring.name!r}: the clock offset reaches beyond the {t_ns.size - (b - a)} "
                "samples of context of a chunk (sample times too irregular for the chunked path)"
            )
