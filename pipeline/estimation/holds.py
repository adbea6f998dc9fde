"""Static calibration holds, found from the aligned attitude (and ``/events`` markers if any).

Before each round of testing the vehicle is held still in several orientations (Supp. Methods,
"Lateral Line Sensor Calibration"). A *hold* is a period in which the gravity direction in the
body frame, g_b, is steady:

1. **Rate.** The gravity-direction rate at sample i is the change of the mean of g_b over the
   window [t_i - w/2, t_i] to the mean over [t_i, t_i + w/2], divided by the time between the
   two window centres [rad/s] (a chord, equal to the rotation angle for small angles). Averaging
   over w = ``RATE_WINDOW_S`` suppresses motion-capture jitter: white jitter of sigma [rad]
   per sample at f_s [Hz] gives a rate noise of about 2 sqrt(2) sigma / (w sqrt(w f_s / 2)).
2. **Still runs.** Samples with a valid pose and a rate below
   ``processing.hold_rate_threshold_rad_s`` form runs; a gap in time longer than
   ``processing.max_gap_s`` ends a run. A run lasting at least
   ``processing.hold_min_duration_s`` is a hold. Its first and last w/2 are dropped (edge
   guard): a hand easing a rotation in or out moves slower than the threshold for a moment.
3. **Settling.** The first ``processing.hold_settle_s`` after the guarded start are dropped: a
   manual rotation leaves a residual flow around the hull that decays over a second or two.
4. **Attitude.** The hold's gravity direction is the normalised mean of g_b over the kept
   samples; its roll and pitch follow from :func:`pipeline.physics.attitude.roll_pitch`.

**Event markers.** When the log's ``/events`` stream has hold markers, only marked holds are
used (unmarked still periods are ignored, e.g. a pause while the operator changes grip):

- ``hold`` or ``hold_start`` at time t_m marks the start of a hold (or any time inside it);
- the hold ends at the next ``hold_end``, ``hold`` or ``hold_start`` marker, or at the end of
  the log;
- inside that interval the longest still run (step 2, from t_m on) is the hold; it must still
  last ``hold_min_duration_s`` and is then trimmed (step 3). A marker without such a still run
  is skipped with a warning; the markers never override the attitude data.

Labels are compared case-insensitively; other labels (``quiet_start``, ...) are ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from pipeline.physics.attitude import roll_pitch

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

#: Length w of the averaging window of the gravity-direction rate [s].
RATE_WINDOW_S = 1.0
#: Two holds whose gravity directions differ by less than this are the same orientation [rad].
DISTINCT_ANGLE_RAD = math.radians(2.0)
#: Event labels that open a hold and that close one.
START_LABELS = frozenset({"hold", "hold_start"})
END_LABELS = frozenset({"hold_end"})

_NS = 1_000_000_000


@dataclass(frozen=True)
class Hold:
    """One static hold.

    Attributes:
        t_start_ns: first time used for calibration (still-run start + settle trim) [ns].
        t_end_ns: last time used [ns].
        still_start_ns: start of the still run before the settle trim [ns].
        g_b: normalised mean gravity direction in the body frame over the kept samples.
        roll_rad: roll phi of ``g_b`` [rad].
        pitch_rad: pitch theta of ``g_b`` [rad].
        n_samples: samples of the detection time base inside [t_start_ns, t_end_ns].
        source: ``"events"`` (selected by a marker) or ``"detected"`` (from the data alone).
    """

    t_start_ns: int
    t_end_ns: int
    still_start_ns: int
    g_b: tuple[float, float, float]
    roll_rad: float
    pitch_rad: float
    n_samples: int
    source: str

    @property
    def duration_s(self) -> float:
        """Length of the kept part of the hold [s]."""
        return (self.t_end_ns - self.t_start_ns) / _NS


@dataclass(frozen=True)
class HoldSearch:
    """Result of :func:`find_holds`.

    Attributes:
        holds: the holds in time order.
        source: ``"events"`` when hold markers were used, else ``"detected"``.
        rate_rad_s: gravity-direction rate per sample of the time base [rad/s] (NaN where
            the pose is invalid).
        warnings: plain-word notes (skipped markers, ...).
    """

    holds: tuple[Hold, ...]
    source: str
    rate_rad_s: FloatArray
    warnings: tuple[str, ...] = field(default=())


def gravity_rate(
    t_ns: npt.ArrayLike,
    g_b: npt.ArrayLike,
    valid: npt.ArrayLike | None = None,
    window_s: float = RATE_WINDOW_S,
) -> FloatArray:
    """Gravity-direction rate [rad/s] per sample from windowed means of g_b (step 1 above).

    Args:
        t_ns: sample times, sorted, shape (T,) [ns].
        g_b: gravity direction in the body frame, shape (T, 3).
        valid: pose validity, shape (T,); None means every finite sample is valid.
        window_s: full averaging window w [s].

    Returns:
        Rate of shape (T,) [rad/s]; NaN where either half window has an invalid sample or
        where the series is too short.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    g = np.asarray(g_b, dtype=np.float64)
    n = t.size
    if n < 3:
        return np.full(n, np.nan)
    ok: BoolArray = np.asarray(np.isfinite(g).all(axis=1), dtype=bool)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    dt = float(np.median(np.diff(t)))
    h = max(1, int(round(window_s * _NS / 2 / max(dt, 1.0))))
    gz = np.where(ok[:, None], g, 0.0)
    cs = np.vstack([np.zeros((1, 3)), np.cumsum(gz, axis=0)])
    cn = np.concatenate([[0], np.cumsum(ok.astype(np.int64))])
    i = np.arange(n)
    lo = np.clip(i - h, 0, n - 1)
    hi = np.clip(i + h, 0, n - 1)
    n_past = i - lo + 1
    n_future = hi - i + 1
    past = (cs[i + 1] - cs[lo]) / n_past[:, None]
    future = (cs[hi + 1] - cs[i]) / n_future[:, None]
    full = (cn[i + 1] - cn[lo] == n_past) & (cn[hi + 1] - cn[i] == n_future)
    full &= (n_past > 1) & (n_future > 1)
    span_s = (t[hi] - t[lo]).astype(np.float64) / _NS / 2.0
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.linalg.norm(future - past, axis=1) / span_s
    out: FloatArray = np.where(full & (span_s > 0), rate, np.nan)
    return out


def still_runs(
    t_ns: npt.ArrayLike, still: npt.ArrayLike, max_gap_s: float
) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) of consecutive still samples, split at time gaps > ``max_gap_s``."""
    t = np.asarray(t_ns, dtype=np.int64)
    s = np.asarray(still, dtype=bool)
    if t.size == 0:
        return []
    brk = np.zeros(t.size, dtype=bool)
    brk[1:] = np.diff(t) > max_gap_s * _NS
    # a run starts where still begins or where a gap breaks it
    starts = s & (np.concatenate([[True], ~s[:-1]]) | brk)
    ends_next = np.concatenate([starts[1:] | ~s[1:], [True]]) & s
    i0 = np.flatnonzero(starts)
    i1 = np.flatnonzero(ends_next) + 1
    return [(int(a), int(b)) for a, b in zip(i0, i1, strict=True)]


def _make_hold(
    t: npt.NDArray[np.int64],
    g: FloatArray,
    ok: BoolArray,
    still_start: int,
    i_end: int,
    settle_ns: int,
    source: str,
    guard_ns: tuple[int, int] = (0, 0),
) -> Hold | None:
    """Trim a still range [still_start, i_end) and average its attitude; None if nothing is left.

    ``guard_ns`` (start, end) shrinks the range first (the edge guard of step 2); the settle
    trim then counts from the guarded start.
    """
    s0 = int(t[still_start]) + guard_ns[0]
    t0 = s0 + settle_ns
    t1 = int(t[i_end - 1]) - guard_ns[1]
    sel = (t >= t0) & (t <= t1) & ok
    if t1 <= t0 or not sel.any():
        return None
    m = g[sel].mean(axis=0)
    m = m / np.linalg.norm(m)
    roll, pitch = roll_pitch(m)
    return Hold(
        t_start_ns=t0,
        t_end_ns=t1,
        still_start_ns=s0,
        g_b=(float(m[0]), float(m[1]), float(m[2])),
        roll_rad=float(roll),
        pitch_rad=float(pitch),
        n_samples=int(sel.sum()),
        source=source,
    )


def find_holds(
    t_ns: npt.ArrayLike,
    g_b: npt.ArrayLike,
    valid: npt.ArrayLike | None,
    *,
    rate_threshold_rad_s: float,
    min_duration_s: float,
    settle_s: float,
    max_gap_s: float,
    markers: list[tuple[int, str]] | None = None,
    window_s: float = RATE_WINDOW_S,
) -> HoldSearch:
    """Find the calibration holds of a log (module docstring, steps 1-4 and event markers).

    Args:
        t_ns: detection time base, sorted, shape (T,) [ns].
        g_b: gravity direction in the body frame at those times, shape (T, 3).
        valid: pose validity, shape (T,) (None: every finite sample).
        rate_threshold_rad_s: largest gravity-direction rate of a still vehicle [rad/s].
        min_duration_s: shortest still run that is a hold [s].
        settle_s: time dropped from the start of each hold [s].
        max_gap_s: a time gap longer than this ends a still run [s].
        markers: ``(t_ns, label)`` of the log's events (any labels), or None.
        window_s: averaging window of the rate [s].
    """
    t = np.asarray(t_ns, dtype=np.int64)
    g = np.asarray(g_b, dtype=np.float64)
    ok: BoolArray = np.asarray(np.isfinite(g).all(axis=1), dtype=bool)
    if valid is not None:
        ok &= np.asarray(valid, dtype=bool)
    rate = gravity_rate(t, g, ok, window_s)
    still = ok & np.isfinite(rate) & (rate < rate_threshold_rad_s)
    runs = still_runs(t, still, max_gap_s)
    settle_ns = int(round(settle_s * _NS))
    guard = int(round(window_s * _NS / 2))
    min_ns = int(round(min_duration_s * _NS))
    marks = hold_markers(markers or [])
    holds: list[Hold] = []
    warnings: list[str] = []
    if not any(label in START_LABELS for _, label in marks):
        for a, b in runs:
            if int(t[b - 1] - t[a]) >= min_ns:
                h = _make_hold(t, g, ok, a, b, settle_ns, "detected", (guard, guard))
                if h is not None:
                    holds.append(h)
        return HoldSearch(tuple(holds), "detected", rate, tuple(warnings))

    t_last = int(t[-1]) if t.size else 0
    for j, (tm, label) in enumerate(marks):
        if label not in START_LABELS:
            continue
        bound = marks[j + 1][0] if j + 1 < len(marks) else t_last
        best: tuple[int, int] | None = None
        best_guard = (0, 0)
        best_len = -1
        for a, b in runs:
            # clip the run to [tm, bound]
            ia = max(a, int(np.searchsorted(t, tm, side="left")))
            ib = min(b, int(np.searchsorted(t, bound, side="right")))
            if ib - ia < 2:
                continue
            length = int(t[ib - 1] - t[ia])
            if length > best_len:
                best, best_len = (ia, ib), length
                # guard only the edges set by the rate, not those set by markers
                best_guard = (guard if ia == a else 0, guard if ib == b else 0)
        when = f"t = {(tm - int(t[0])) / _NS:.1f} s" if t.size else f"t_ns = {tm}"
        if best is None or best_len < min_ns:
            warnings.append(
                f"'{label}' marker at {when}: no still period of at least {min_duration_s:g} s "
                "follows it; marker skipped"
            )
            continue
        h = _make_hold(t, g, ok, best[0], best[1], settle_ns, "events", best_guard)
        if h is None:
            warnings.append(f"'{label}' marker at {when}: nothing left after the settle trim")
            continue
        holds.append(h)
    return HoldSearch(tuple(holds), "events", rate, tuple(warnings))


def hold_markers(events: list[tuple[int, str]]) -> list[tuple[int, str]]:
    """The hold markers among ``(t_ns, label)`` events, labels lower-cased, sorted by time."""
    keep = START_LABELS | END_LABELS
    out = [(int(tn), str(lb).strip().lower()) for tn, lb in events]
    return sorted((x for x in out if x[1] in keep), key=lambda x: x[0])


def distinct_orientations(
    holds: tuple[Hold, ...] | list[Hold], angle_rad: float = DISTINCT_ANGLE_RAD
) -> int:
    """Number of distinct orientations: greedy clusters of hold g_b within ``angle_rad``."""
    centres: list[FloatArray] = []
    for h in holds:
        v = np.asarray(h.g_b, dtype=np.float64)
        if all(float(np.arccos(np.clip(v @ c, -1.0, 1.0))) >= angle_rad for c in centres):
            centres.append(v)
    return len(centres)
