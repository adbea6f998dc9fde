"""The quiet window of a trial: vehicle at rest, disturbance not yet arrived (docs/conventions.md).

The hysteresis offset of each module is its mean static-removed pressure over this window
(see :mod:`pipeline.stages.dynamic`). Three sources, in order of precedence:

1. ``manifest``: ``quiet_window_s = [a, b]`` in the trial's manifest entry, seconds from the
   first pressure sample of the log;
2. ``events``: ``quiet_start`` / ``disturbance_start`` labels of the log's ``/events`` topic
   (``PROCESSED/ingest/<log>/events.parquet``): the window runs from the first ``quiet_start``
   (or the first pressure sample, if there is none) to just before the first
   ``disturbance_start`` after it;
3. ``data``: the longest stretch before the plate first moves in which the plate is at rest and
   the pressure activity is low (without a plate stream: the first such stretch long enough).

Pressure activity at a sample is the median over valid modules of the standard deviation of
the static-removed pressure over a window of ``activity_window_s`` centred on it [Pa] (centred,
so that the activity rises half a window *before* the disturbance arrives and the window ends
early rather than late); it counts as low when it is at most ``max(2 a_5, a_5 + 1 Pa)``, with
a_5 the 5th percentile of the activity over the trial (the sensor noise floor). The plate is
at rest while it stays within ``max(0.5 mm, 2 % of its range)`` of its median position over
the first ``activity_window_s``. The window is the stretch less its last
``activity_window_s`` (a safety margin), and must last ``processing.quiet_min_duration_s``.
A trial without a usable window raises :class:`pipeline.errors.StageError` naming the trial.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import numpy.typing as npt

from pipeline.errors import StageError

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

ACTIVITY_WINDOW_S = 0.5
PLATE_TOL_M = 0.5e-3
PLATE_TOL_FRACTION = 0.02
NOISE_FLOOR_PERCENTILE = 5.0
ACTIVITY_FACTOR = 2.0
ACTIVITY_MARGIN_PA = 1.0


@dataclass(frozen=True)
class QuietWindow:
    """A quiet window: samples with ``t_start_ns <= t_ns <= t_end_ns``.

    Attributes:
        t_start_ns: start [ns].
        t_end_ns: end, inclusive [ns].
        source: ``manifest``, ``events`` or ``data``.
    """

    t_start_ns: int
    t_end_ns: int
    source: str

    def mask(self, t_ns: npt.ArrayLike) -> BoolArray:
        """True for the sample times inside the window."""
        t = np.asarray(t_ns, dtype=np.int64)
        out: BoolArray = (t >= self.t_start_ns) & (t <= self.t_end_ns)
        return out

    @property
    def duration_s(self) -> float:
        """Length of the window [s]."""
        return (self.t_end_ns - self.t_start_ns) * 1e-9


def from_manifest(window_s: tuple[float, float], t_first_ns: int) -> QuietWindow:
    """The manifest's ``quiet_window_s = [a, b]`` [s from ``t_first_ns``] as a window."""
    a, b = window_s
    return QuietWindow(
        int(t_first_ns + round(a * 1e9)), int(t_first_ns + round(b * 1e9)), "manifest"
    )


def from_events(
    event_t_ns: npt.ArrayLike, labels: npt.ArrayLike, t_first_ns: int
) -> QuietWindow | None:
    """Window from ``quiet_start`` / ``disturbance_start`` events, or None if they do not give one.

    Args:
        event_t_ns: event times [ns].
        labels: event labels (strings), same length.
        t_first_ns: first pressure sample of the log [ns] (start when there is no
            ``quiet_start``).
    """
    t = np.asarray(event_t_ns, dtype=np.int64)
    lab = np.asarray(labels, dtype=object)
    order = np.argsort(t, kind="stable")
    t, lab = t[order], lab[order]
    qs = t[lab == "quiet_start"]
    start = int(qs[0]) if qs.size else int(t_first_ns)
    ds = t[(lab == "disturbance_start") & (t > start)]
    if ds.size:
        return QuietWindow(start, int(ds[0]) - 1, "events")
    if qs.size:  # quiet_start without disturbance_start: up to the next other event
        later = t[(t > start) & (lab != "quiet_start")]
        if later.size:
            return QuietWindow(start, int(later[0]) - 1, "events")
    return None


def rolling_std(x: npt.ArrayLike, valid: npt.ArrayLike, window: int) -> FloatArray:
    """Trailing standard deviation over ``window`` samples per column, valid samples only.

    Entries with fewer than ``max(2, window // 2)`` valid samples in their window are NaN.
    Computed from cumulative sums about each column's mean, shape (T, K).
    """
    v = np.asarray(valid, dtype=bool) & np.isfinite(np.asarray(x, dtype=np.float64))
    xv = np.where(v, np.asarray(x, dtype=np.float64), 0.0)
    n_v = v.sum(axis=0)
    mean = np.divide(xv.sum(axis=0), n_v, out=np.zeros(xv.shape[1]), where=n_v > 0)
    xc = np.where(v, xv - mean, 0.0)

    def trailing(a: FloatArray) -> FloatArray:
        c = np.cumsum(np.vstack([np.zeros((1, a.shape[1])), a]), axis=0)
        lo = np.maximum(np.arange(1, a.shape[0] + 1) - window, 0)
        out: FloatArray = c[1:] - c[lo]
        return out

    n = trailing(v.astype(np.float64))
    s1 = trailing(xc)
    s2 = trailing(xc * xc)
    with np.errstate(invalid="ignore", divide="ignore"):
        var = (s2 - s1 * s1 / n) / (n - 1)
    std = np.sqrt(np.clip(var, 0.0, None))
    return np.where(n >= max(2, window // 2), std, np.nan)


def row_median(x: npt.ArrayLike) -> FloatArray:
    """Median of each row of ``x`` (T, K) over its non-NaN entries, NaN for a row without one.

    ``np.nanmedian(x, axis=1)`` to the bit (the middle value of the sorted entries, or the
    mean (lo + hi) / 2 of the two middle ones), from one sort of the whole array instead of
    numpy's masked-array median, which costs ten times more on the short rows of a ring.
    """
    a = np.asarray(x, dtype=np.float64)
    n_t, n_k = a.shape
    if n_k == 0:
        return np.full(n_t, np.nan)
    s = np.sort(a, axis=1)  # NaN last
    n = (~np.isnan(a)).sum(axis=1)
    hi = n // 2
    lo = np.where(n % 2 == 1, hi, hi - 1)
    rows = np.arange(n_t)
    low = s[rows, np.clip(lo, 0, n_k - 1)]
    high = s[rows, np.clip(hi, 0, n_k - 1)]
    out: FloatArray = np.where(n > 0, (low + high) / 2.0, np.nan)
    return out


@dataclass(frozen=True)
class RingActivity:
    """The pressure activity of one ring's samples (module docstring), made when first needed
    and then kept: the windows before and after the disturbance test the same samples.

    Attributes:
        t_ns: sample times, shape (T,) [ns].
        residual_pa: calibrated minus static pressure per module, shape (T, K) [Pa].
        valid: usable samples, shape (T, K).
        window_s: the activity window [s].
    """

    t_ns: IntArray
    residual_pa: FloatArray
    valid: BoolArray
    window_s: float = ACTIVITY_WINDOW_S

    @cached_property
    def window(self) -> int:
        """The activity window in samples (median sample spacing; at least 3)."""
        dt_s = float(np.median(np.diff(self.t_ns))) * 1e-9
        return max(3, int(round(self.window_s / dt_s)))

    @cached_property
    def trailing(self) -> FloatArray:
        """Activity over the window ending at each sample, shape (T,) [Pa]: the median over
        modules of :func:`rolling_std` (NaN where no module has one)."""
        return row_median(rolling_std(self.residual_pa, self.valid, self.window))

    def centred(self) -> FloatArray:
        """Activity over the window centred on each sample, shape (T,) [Pa]: the trailing
        one ending ``window // 2`` samples later (NaN for the last ``window // 2``)."""
        t = self.trailing
        half = self.window // 2
        out = np.full(t.size, np.nan)
        out[: t.size - half] = t[half:]
        return out


def _activity(
    t: IntArray,
    residual_pa: npt.ArrayLike,
    valid: npt.ArrayLike,
    window_s: float,
    given: RingActivity | None,
) -> RingActivity:
    """``given``, or the activity of these samples."""
    if given is not None:
        return given
    x = np.asarray(residual_pa, dtype=np.float64)
    return RingActivity(t, x, np.asarray(valid, dtype=bool), window_s)


def _calm(level: FloatArray) -> BoolArray:
    """Samples whose activity ``level`` (T,) [Pa] lies near the trial's noise floor (its
    :data:`NOISE_FLOOR_PERCENTILE` percentile): at most :data:`ACTIVITY_FACTOR` times it or
    :data:`ACTIVITY_MARGIN_PA` above it, whichever is larger (module docstring)."""
    floor = float(np.nanpercentile(level, NOISE_FLOOR_PERCENTILE))
    calm: BoolArray = np.isfinite(level) & (
        level <= max(ACTIVITY_FACTOR * floor, floor + ACTIVITY_MARGIN_PA)
    )
    return calm


def _runs(mask: BoolArray) -> list[tuple[int, int]]:
    """(start, end) inclusive index pairs of the True runs of ``mask``."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(
        zip(np.flatnonzero(d == 1).tolist(), (np.flatnonzero(d == -1) - 1).tolist(), strict=True)
    )


def from_data(
    t_ns: npt.ArrayLike,
    residual_pa: npt.ArrayLike,
    valid: npt.ArrayLike,
    plate_position_m: npt.ArrayLike | None,
    min_duration_s: float,
    activity_window_s: float = ACTIVITY_WINDOW_S,
    *,
    activity: RingActivity | None = None,
) -> QuietWindow | None:
    """Detect the quiet window from the data (module docstring), or None if there is none.

    Args:
        t_ns: sample times, shape (T,) [ns].
        residual_pa: calibrated minus static pressure per module, shape (T, K) [Pa].
        valid: usable samples, shape (T, K).
        plate_position_m: plate position at the sample times, shape (T,) [m] (NaN where
            unknown), or None without a plate stream.
        min_duration_s: shortest acceptable window [s].
        activity_window_s: window of the activity measure [s].
        activity: the activity of these samples (:class:`RingActivity`, the same
            ``activity_window_s``), if already made; None: made here.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    if t.size < 3:
        return None
    act = _activity(t, residual_pa, valid, activity_window_s, activity)
    w = act.window
    with np.errstate(all="ignore"):
        level = act.centred()  # centred: rises half a window before the disturbance arrives
    if not np.isfinite(level).any():
        return None
    quiet = _calm(level)
    onset = t.size  # first sample of the disturbance, by the plate
    have_plate = False
    if plate_position_m is not None:
        p = np.asarray(plate_position_m, dtype=np.float64)
        known = np.isfinite(p)
        if known.sum() >= w:
            have_plate = True
            first = p[known][:w]
            ref = float(np.median(first))
            span = float(np.nanmax(p) - np.nanmin(p))
            tol = max(PLATE_TOL_M, PLATE_TOL_FRACTION * span)
            moving = known & (np.abs(p - ref) > tol)
            if moving.any():
                onset = int(np.flatnonzero(moving)[0])
            quiet &= known
    quiet[onset:] = False
    min_ns = int(round(min_duration_s * 1e9))
    margin_ns = int(round(activity_window_s * 1e9))
    # each stretch gives up its last activity window: a safety margin before the disturbance
    runs = [(int(t[s]), int(t[e]) - margin_ns) for s, e in _runs(quiet)]
    runs = [(a, b) for a, b in runs if b - a >= min_ns]
    if not runs:
        return None
    a, b = max(runs, key=lambda r: r[1] - r[0]) if have_plate else runs[0]
    return QuietWindow(a, b, "data")


def find_quiet_window(
    trial: str,
    t_ns: npt.ArrayLike,
    residual_pa: npt.ArrayLike,
    valid: npt.ArrayLike,
    *,
    t_first_ns: int,
    min_duration_s: float,
    manifest_window_s: tuple[float, float] | None = None,
    events: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
    plate_position_m: npt.ArrayLike | None = None,
    activity: RingActivity | None = None,
) -> QuietWindow:
    """The trial's quiet window: manifest, else events, else data (module docstring).

    Args:
        trial: trial name (for the error message).
        t_ns: sample times of the reference ring, shape (T,) [ns].
        residual_pa: its calibrated minus static pressures, shape (T, K) [Pa].
        valid: its usable samples, shape (T, K).
        t_first_ns: first pressure sample of the log [ns] (origin of ``manifest_window_s``).
        min_duration_s: ``processing.quiet_min_duration_s`` [s] (for the data window).
        manifest_window_s: the manifest's ``quiet_window_s`` [s], if given.
        events: (times [ns], labels) of the log's events, if it has them.
        plate_position_m: plate position at ``t_ns`` [m], if there is a plate stream.
        activity: the activity of these samples, if already made (:func:`from_data`).

    Raises:
        StageError: no usable window (none found, or no valid sample inside it).
    """
    t = np.asarray(t_ns, dtype=np.int64)
    v = np.asarray(valid, dtype=bool)
    window: QuietWindow | None = None
    if manifest_window_s is not None:
        window = from_manifest(manifest_window_s, t_first_ns)
    elif events is not None and np.asarray(events[0]).size:
        window = from_events(events[0], events[1], t_first_ns)
    if window is None:
        window = from_data(t, residual_pa, v, plate_position_m, min_duration_s, activity=activity)
        if window is None:
            raise StageError(
                f"trial {trial!r}: no usable quiet window (no events, no manifest "
                f"quiet_window_s, and no stretch of at least {min_duration_s:g} s with the plate "
                "at rest and low pressure activity); set quiet_window_s in the manifest"
            )
    inside = window.mask(t)
    if not (inside[:, None] & v).any():
        raise StageError(
            f"trial {trial!r}: quiet window [{window.t_start_ns}, {window.t_end_ns}] ns "
            f"(from {window.source}) holds no valid pressure sample"
        )
    return window


# --------------------------------------------------------------------------------------------
# The quiet window after the disturbance (drift; docs/dynamic-forces.md "Drift")
# --------------------------------------------------------------------------------------------

#: the tank counts as settled this long after the plate last moved [s] (3 time constants of a
#: tank's flow decay of about 6 s; docs/synth.md)
AFTER_SETTLE_S = 20.0
#: longest window after the disturbance [s]: its last part, the most settled
AFTER_MAX_S = 7.0


def after_from_events(
    event_t_ns: npt.ArrayLike, labels: npt.ArrayLike, before: QuietWindow, t_last_ns: int
) -> QuietWindow | None:
    """The last ``quiet_start`` after the window before (and after a ``disturbance_start``)
    to the next ``quiet_end`` / ``disturbance_start``, or the last pressure sample."""
    t = np.asarray(event_t_ns, dtype=np.int64)
    lab = np.asarray(labels, dtype=object)
    order = np.argsort(t, kind="stable")
    t, lab = t[order], lab[order]
    dist = t[(lab == "disturbance_start") & (t > before.t_end_ns - 1)]
    if not dist.size:
        return None
    qs = t[(lab == "quiet_start") & (t > dist[0])]
    if not qs.size:
        return None
    start = int(qs[-1])
    ends = t[((lab == "quiet_end") | (lab == "disturbance_start")) & (t > start)]
    end = int(ends[0]) - 1 if ends.size else int(t_last_ns)
    return QuietWindow(start, end, "events") if end > start else None


def after_from_data(
    t_ns: npt.ArrayLike,
    residual_pa: npt.ArrayLike,
    valid: npt.ArrayLike,
    plate_position_m: npt.ArrayLike | None,
    before: QuietWindow,
    min_duration_s: float,
    activity_window_s: float = ACTIVITY_WINDOW_S,
    *,
    activity: RingActivity | None = None,
) -> QuietWindow | None:
    """The settled window at the end of a trial, from the data (needs a plate stream).

    The final stretch of low pressure activity (the test of :func:`from_data`) that starts at
    least :data:`AFTER_SETTLE_S` after the plate last moved and reaches the log's end; its last
    :data:`AFTER_MAX_S` at most, and at least ``min_duration_s``. None without a plate stream
    (an unknown disturbance end), or when the trial ends before the tank has settled.
    ``activity``: as for :func:`from_data`.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    if plate_position_m is None or t.size < 3:
        return None
    p = np.asarray(plate_position_m, dtype=np.float64)
    known = np.isfinite(p)
    act = _activity(t, residual_pa, valid, activity_window_s, activity)
    w = act.window
    if known.sum() < w:
        return None
    ref = float(np.median(p[known][:w]))
    tol = max(PLATE_TOL_M, PLATE_TOL_FRACTION * float(np.nanmax(p) - np.nanmin(p)))
    moving = known & (np.abs(p - ref) > tol)
    if not moving.any():
        return None
    settled_ns = int(t[np.flatnonzero(moving)[-1]]) + int(AFTER_SETTLE_S * 1e9)
    with np.errstate(all="ignore"):
        level = act.trailing
    before_act = level[before.mask(t)]
    if not np.isfinite(before_act).any():
        return None
    quiet = _calm(level)
    quiet &= t >= settled_ns
    runs = _runs(quiet)
    if not runs or runs[-1][1] < t.size - 1 - w:
        return None
    s, e = runs[-1]
    a = max(int(t[s]), int(t[e]) - int(AFTER_MAX_S * 1e9))
    b = int(t[e])
    if (b - a) < min_duration_s * 1e9:
        return None
    return QuietWindow(a, b, "data")


def find_quiet_window_after(
    t_ns: npt.ArrayLike,
    residual_pa: npt.ArrayLike,
    valid: npt.ArrayLike,
    *,
    before: QuietWindow,
    min_duration_s: float,
    events: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
    plate_position_m: npt.ArrayLike | None = None,
    activity: RingActivity | None = None,
) -> QuietWindow | None:
    """The quiet window after the disturbance: events, else data; None if there is none.

    ``activity``: the activity of these samples, if already made (:func:`from_data`)."""
    t = np.asarray(t_ns, dtype=np.int64)
    v = np.asarray(valid, dtype=bool)
    window: QuietWindow | None = None
    if events is not None and np.asarray(events[0]).size:
        window = after_from_events(events[0], events[1], before, int(t.max()))
    if window is None:
        window = after_from_data(
            t, residual_pa, v, plate_position_m, before, min_duration_s, activity=activity
        )
    if window is None or window.t_start_ns <= before.t_end_ns:
        return None
    if not (window.mask(t)[:, None] & v).any():
        return None
    return window
