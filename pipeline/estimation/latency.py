"""Temporal calibration: the pressure-to-mocap clock offset from the static pressure.

docs/calibration.md "Clock offset and hysteresis".

The static pressure difference of every module is a known function of the attitude (S(1),
:func:`pipeline.physics.hydrostatics.static_dp`), so whenever the hull rotates the pressure
readings carry the timing of the motion. For a candidate lag tau the attitude is taken at the
mocap time t - tau of each pressure sample stamped t (g_b interpolated linearly between poses
and renormalised), and every module's counts are regressed on its static dP (a module's known
hysteresis first inverted from the counts, (H4) of :mod:`pipeline.physics.hysteresis`, so
that the counts are linear in the applied pressure):

    counts_k(t) = o_k + s_k dP_s,k(g_b(t - tau)) + e_k(t)                               (L1)
    RSS(tau)    = sum_k sum_t e_k(t)^2,          tau_hat = argmin RSS(tau)              (L2)

tau_hat is the calibration JSON's ``clock_offset_s``: the pressure electronics' timestamp minus
the mocap timestamp of the same instant [s]. It is found on a grid of ``step_s`` over
[-max_lag_s, max_lag_s], refined by the vertex of the parabola through the grid minimum and its
neighbours; a calibration's search grid moves to a minimum on its edge, which is a bound,
not an estimate (L7, :class:`ProfileSearch`). Its standard error (``clock_offset_se_s``)
is a delete-one-block jackknife over ``n_blocks`` contiguous stretches of the log, or, for
a calibration, one block per rotation (split at the hold midpoints: a block edge inside a
rotation leaves half a rotation's residual in, whose removal swings the estimate by +-5
ms), since the residuals of one rotation are strongly correlated (stirred flow,
hysteresis) and per-sample errors would be far too small: each block's share of RSS(tau)
is removed in turn (o_k, s_k kept from the full fit, a second-order effect), the minimum
located again, and

    se^2 = (B - 1) / B sum_b (tau_(b) - mean tau_(.))^2.                                 (L3)

For a calibration the loop widths are refitted in every refit as well (L3',
:func:`joint_jackknife_se`): a width error reads as lag, so the widths-held (L3) would leave
the widths' uncertainty out of the offset's; and an absolute ring's stirred ring mean (L6,
:mod:`pipeline.estimation.stirred_flow`), whose modules' lines are fitted on every rotation, is
made again without the rotation left out (L3'').

The residual RMS against lag (``clock_offset_curve``) is stored for the calibration report.
All lags' fits and their block residuals come from moment sums
(:func:`pipeline.physics.lagged_regression.block_rss`): dP_s is linear in g_b and the height.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from pipeline.config import Ring, Vehicle
from pipeline.errors import StageError
from pipeline.estimation.hysteresis_fit import (
    WIDTH_GRID_PA,
    HoldSeries,
    WidthFit,
    compensated_counts,
    hold_means_allow,
    reading_noise,
    ring_hold_widths,
    sample_widths,
    width_bound,
)
from pipeline.estimation.stirred_flow import MIN_MODULES, smooth_samples, stirred_mean_pa
from pipeline.io.contracts import Columns, read_ingest_table
from pipeline.physics import attitude
from pipeline.physics import hysteresis as hy
from pipeline.physics.fourier import design_matrix
from pipeline.physics.hold_fit import small_sample_factor
from pipeline.physics.hydrostatics import height_m, ring_static_reading
from pipeline.physics.lagged_regression import FeatureMoments, block_rss
from pipeline.physics.sensor import ring_rails
from pipeline.physics.width_prior import hidden_width

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: search range [s] and grid step [s] of the lag
MAX_LAG_S = 0.25
STEP_S = 0.002
#: contiguous blocks of the jackknife (L3) where no rotations split the log (a trial's
#: search; a calibration's blocks are its rotations, and so are its widths')
N_BLOCKS = 12
#: Fourier modes projected out in the sample width fit (W3): mode 1, the static pressure's,
#: a lag's and the stirred flow's inertial pressure's (projecting mode 2 as well, measured on
#: the realistic example campaign, does not make the widths better)
SAMPLE_MODES = 1
#: a trial's search (a check for gross faults, below): -+ this range [s] around the offset in
#: use, in this grid step [s], on block means of this many samples (50 Hz at 200 Hz): wide
#: enough that a clock 60 ms early, which the flow's late bias (L5) makes read up to 95 ms
#: late, is an estimate and not a bound at the grid's edge (0.2 s a trial of the example
#: campaign)
TRIAL_RANGE_S = 0.12
TRIAL_STEP_S = 0.004
TRIAL_DECIMATE = 4
#: a trial's estimate disagrees with its calibration's beyond this many combined SEs ...
DISAGREE_SIGMAS = 3.0
#: ... and beyond this many seconds later than it: a trial's estimate is biased (late, for the
#: example vehicle) by the dynamic pressure of the flow that drives its motion, which no
#: attitude regressor separates from a lag ((L5) of :func:`disagrees`; measured on the fast
#: trials of the example campaigns, each ring alone: +6 to +35 ms, the clean absolute campaign
#: seed 0 and the short realistic differential one seed 3; docs/dynamic-forces.md "Trial
#: clock check"),
#: so the check is for gross faults (a clock resync, a wrong offset), not for milliseconds
DISAGREE_MIN_S = 0.04
#: ... or beyond this many seconds earlier than it: the flow's bias has the vehicle's sign
#: (L5), late for the example vehicle, so a clock whose offset in use is too late (a
#: calibration 60 ms late reads 25-54 ms early in those trials) is caught on this side with
#: this smaller margin
DISAGREE_EARLY_S = 0.02


@dataclass(frozen=True)
class RingCounts:
    """One ring's pressure samples: stamps (T,) [ns] and counts (T, K), linear in the applied
    pressure (a known module hysteresis already inverted, (H4)).

    ``mean_free``: the modules (K,) whose ring mean was taken out of the counts, sample by
    sample (:func:`trial_ring_counts`, (L4)); the static reading is then regressed with its
    own mean over them taken out as well, and the other modules are not read. None: the
    counts as they are."""

    ring: Ring
    t_ns: IntArray
    counts: FloatArray
    mean_free: npt.NDArray[np.bool_] | None = None


@dataclass(frozen=True)
class LatencyEstimate:
    """Result of :func:`estimate_offset`.

    Attributes:
        offset_s: tau_hat (L2) [s]; NaN when the log holds no usable motion.
        se_s: jackknife standard error (L3) [s].
        lag_s: the lag grid [s].
        residual_rms_counts: sqrt(RSS / n) on the grid [counts].
        static_rate_pa_s: rms rate of change of the static dP over the used samples [Pa/s].
        n_samples: samples x modules used.
        n_blocks: jackknife blocks with samples.
        at_edge: the residual's minimum lies on the first or last lag of the grid: the
            offset is a bound, not an estimate (its SE says nothing).
    """

    offset_s: float
    se_s: float
    lag_s: FloatArray
    residual_rms_counts: FloatArray
    static_rate_pa_s: float
    n_samples: int
    n_blocks: int
    at_edge: bool = False

    def curve(self) -> dict[str, Any]:
        """The residual-against-lag curve as JSON lists."""
        return {
            "lag_s": [round(float(x), 6) for x in self.lag_s],
            "residual_rms_counts": [
                float(x) if math.isfinite(x) else None for x in self.residual_rms_counts
            ],
        }


def pose_gravity(ingest_dir: Path, vehicle: Vehicle) -> tuple[IntArray, FloatArray]:
    """Mocap stamps [ns] and body-frame gravity directions (n, 3) of ``pose.parquet``.

    Without a pose stream file, the first ring's rows of ``aligned.parquet`` (the pose already
    interpolated onto the pressure stamps) serve as the source.
    """
    t, g, _ = pose_track(ingest_dir, vehicle)
    return t, g


def pose_track(ingest_dir: Path, vehicle: Vehicle) -> tuple[IntArray, FloatArray, FloatArray]:
    """:func:`pose_gravity` and the heights p . up [m] of the same poses, shape (n,): the depth
    an absolute ring's static head needs (pipeline/physics/hydrostatics.py, (H1))."""
    path = ingest_dir / "pose.parquet"
    if not path.is_file() and (ingest_dir / "aligned.parquet").is_file():
        al = pd.read_parquet(ingest_dir / "aligned.parquet")
        al = al[(al["ring"] == vehicle.rings[0].name) & al["pose_valid"].astype(bool)]
        g = al[["gx", "gy", "gz"]].to_numpy(np.float64)
        h = _heights(al, vehicle, len(al))
        keep = np.isfinite(g).all(axis=1)
        return al["t_ns"].to_numpy(np.int64)[keep], g[keep], h[keep]
    if not path.is_file():
        raise StageError(f"{path}: missing (run ingest first)")
    quat = ("qx", "qy", "qz", "qw")
    # numpy columns (pandas' first read_parquet in a process costs 20-30 ms more)
    df = read_ingest_table(
        ingest_dir, "pose", need=("t_ns", *quat), columns=("t_ns", *quat, *_POSITION), copy=False
    )
    return pose_from_columns(df, vehicle)


def pose_from_columns(df: Any, vehicle: Vehicle) -> tuple[IntArray, FloatArray, FloatArray]:
    """:func:`pose_track` of the pose stream's columns as read (``t_ns``, ``qx`` .. ``qw``
    and, where it has them, the positions): the valid poses in time order, one per stamp."""
    quat = ("qx", "qy", "qz", "qw")
    t = np.asarray(df["t_ns"], dtype=np.int64)
    q = np.column_stack([np.asarray(df[c], dtype=np.float64) for c in quat])
    h = _heights(df, vehicle, t.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.linalg.norm(q, axis=1)
        ok = np.isfinite(n) & (np.abs(n - 1.0) < 0.1)
    order = np.argsort(t[ok], kind="stable")
    t, q, h = t[ok][order], q[ok][order] / n[ok][order, None], h[ok][order]
    keep = np.concatenate([[True], np.diff(t) > 0]) if t.size else np.zeros(0, bool)
    q_b = attitude.body_quaternions(q[keep], vehicle.body_in_rigid_body)
    return t[keep], attitude.gravity_body(q_b, vehicle.world_up), h[keep]


#: the position columns of the pose stream [m]
_POSITION = ("x_m", "y_m", "z_m")


def _heights(df: pd.DataFrame | Columns, vehicle: Vehicle, n: int) -> FloatArray:
    """p . up of a table's ``x_m``, ``y_m``, ``z_m`` (zeros when it has no positions)."""
    if not all(c in df for c in _POSITION):
        return np.zeros(n)
    xyz = np.column_stack([np.asarray(df[c], dtype=np.float64) for c in _POSITION])
    return height_m(xyz, vehicle.world_up)


def gravity_at(
    t_pose: IntArray, g_pose: FloatArray, t_query: FloatArray, max_gap_ns: float
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """g_b at query times [ns] (linear between poses, renormalised; the end poses outside
    them) and validity (inside the pose stream, the bracketing poses at most ``max_gap_ns``
    apart). Shape (N, 3) and (N,)."""
    if t_pose.size < 2:
        out = np.broadcast_to(g_pose[:1], (t_query.size, 3)).copy()
        return out, np.zeros(t_query.size, dtype=bool)
    return _segment_gravity(_pose_segments(t_pose, g_pose, max_gap_ns), t_query)


@dataclass(frozen=True)
class _PoseSegments:
    """The intervals between consecutive poses of a stream of n >= 2, as
    :func:`gravity_at` reads them (made once for the many lags of a search).

    Attributes:
        t_pose: the pose stamps (n,) [ns].
        start: each interval's first stamp (n - 1,) [ns].
        length: its length, at least 1 (n - 1,) [ns].
        short: its length is at most the largest gap allowed (n - 1,).
        g0: g_b at its start (3, n - 1).
        dg: g_b at its end minus at its start (3, n - 1).
    """

    t_pose: IntArray
    start: FloatArray
    length: FloatArray
    short: npt.NDArray[np.bool_]
    g0: FloatArray
    dg: FloatArray


def _pose_segments(t_pose: IntArray, g_pose: FloatArray, max_gap_ns: float) -> _PoseSegments:
    """:class:`_PoseSegments` of a pose stream (n >= 2) [ns] and its g_b (n, 3)."""
    components = np.ascontiguousarray(g_pose.T)
    d = np.diff(t_pose)
    return _PoseSegments(
        t_pose,
        t_pose[:-1].astype(np.float64),
        np.maximum(d, 1).astype(np.float64),
        d <= max_gap_ns,
        np.ascontiguousarray(components[:, :-1]),
        components[:, 1:] - components[:, :-1],
    )


def _segment_gravity(
    seg: _PoseSegments, t_query: FloatArray
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """:func:`gravity_at` on the pose stream's :class:`_PoseSegments`."""
    n = seg.t_pose.size
    i = np.searchsorted(seg.t_pose, t_query, side="right")
    inside = (i >= 1) & (i <= n - 1)
    j = np.clip(i, 1, n - 1)
    j -= 1  # the interval of each query (the first or last one outside the stream)
    w = t_query - seg.start.take(j)
    w /= seg.length.take(j)
    np.clip(w, 0.0, 1.0, out=w)
    out = seg.g0.take(j, axis=1)
    step = seg.dg.take(j, axis=1)
    step *= w
    out += step
    out /= np.sqrt(np.einsum("ji,ji->i", out, out))
    inside &= seg.short.take(j)
    return out.T, inside


def height_at(
    t_pose: IntArray, h_pose: FloatArray | None, t_query: FloatArray
) -> FloatArray | None:
    """Heights [m] at query times [ns], linear between poses (None: no heights)."""
    if h_pose is None:
        return None
    return np.asarray(np.interp(t_query, t_pose, h_pose), dtype=np.float64)


def _ring_dp(
    ring: Ring, vehicle: Vehicle, g: FloatArray, h: FloatArray | None = None
) -> FloatArray:
    """Static reading from the attitude, and for absolute modules the depth (h: heights [m];
    None counts as 0, the attitude part of (H1) only)."""
    return ring_static_reading(g, np.zeros(g.shape[0]) if h is None else h, ring, vehicle)


def static_weights(ring: Ring, vehicle: Vehicle) -> FloatArray:
    """a_kf (K, 4): the ring's static reading as a linear map of the features (g_x, g_y, g_z,
    height [m]), x_k = sum_f a_kf f_f [Pa] (S(1) and (H1) are linear in g_b and the height)."""
    a = np.zeros((ring.n_modules, 4))
    a[:, :3] = _ring_dp(ring, vehicle, np.eye(3), np.zeros(3)).T
    if ring.absolute:
        a[:, 3] = _ring_dp(ring, vehicle, np.zeros((1, 3)), np.ones(1))[0]
    return a


#: lag x sample pairs of a ring whose attitude is interpolated together (small enough for the
#: temporaries to stay in cache: 4-8 lags of a calibration log)
LAG_BATCH_PAIRS = 100_000
#: the most lag x sample pairs of a ring :func:`lagged_attitude` keeps (about 25 bytes each)
LAG_CACHE_PAIRS = 2_000_000


def _lag_batch(n_samples: int) -> int:
    """Lags per batch for a ring of ``n_samples`` stamps (:data:`LAG_BATCH_PAIRS`)."""
    return max(1, LAG_BATCH_PAIRS // max(n_samples, 1))


def _weights(
    ring: Ring, vehicle: Vehicle, heights: bool, mean_free: npt.NDArray[np.bool_] | None = None
) -> tuple[FloatArray, IntArray]:
    """The ring's :func:`static_weights` on the features it reads, and their columns in
    (g_x, g_y, g_z, height) (no heights: (H1)'s attitude part only). ``mean_free``: the
    modules over which the weights' ring mean is taken out (the others' weights 0), as
    :attr:`RingCounts.mean_free` says of the counts; a feature every module reads alike (an
    absolute ring's height and g_x, (H1)) then drops out."""
    a = static_weights(ring, vehicle)
    if not heights:
        a[:, 3] = 0.0
    floor = 0.0
    if mean_free is not None:
        a[mean_free] -= a[mean_free].mean(axis=0)
        a[~mean_free] = 0.0
        floor = 1e-9 * float(np.abs(a).max())  # what the mean's rounding leaves
    cols = np.flatnonzero(np.abs(a).max(axis=0) > floor)
    return a[:, cols], cols


def _lagged_features(
    r: RingCounts,
    cols: IntArray,
    lags_s: FloatArray,
    t_pose: IntArray,
    g_pose: FloatArray,
    h_pose: FloatArray | None,
    max_gap_ns: float,
    seg: _PoseSegments | None = None,
    out: tuple[FloatArray, npt.NDArray[np.bool_]] | None = None,
) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """The features ``cols`` of (g_x, g_y, g_z, height) at the stamps t - tau of every lag,
    shape (L, T, F), and where the pose stream gives them, (L, T). ``seg``: the pose stream's
    :func:`_pose_segments`, made once for many calls; ``out``: the two arrays to write them
    into (None: made here, by :func:`_feature_array`)."""
    n_l, n_t = lags_s.size, r.t_ns.size
    if out is None:
        out = _feature_array(n_l, n_t, cols.size), np.empty((n_l, n_t), dtype=bool)
    f, ok = out
    tq = (r.t_ns[None, :] - (lags_s * 1e9)[:, None]).reshape(-1)
    if seg is None:
        g, valid = gravity_at(t_pose, g_pose, tq, max_gap_ns)
    else:
        g, valid = _segment_gravity(seg, tq)
    h = height_at(t_pose, h_pose, tq) if 3 in cols else None
    for i, c in enumerate(cols):
        src = g[:, c] if c < 3 or h is None else h
        f[:, :, i] = src.reshape(n_l, n_t)
    ok[...] = valid.reshape(n_l, n_t)
    return f, ok


def _feature_array(n_l: int, n_t: int, n_f: int) -> FloatArray:
    """An empty (L, T, F) array laid out feature by feature (each feature's (L, T) contiguous:
    :func:`pipeline.physics.lagged_regression.block_rss` reads them so, and sums them in
    this order)."""
    return np.moveaxis(np.empty((n_f, n_l, n_t)), 0, -1)


@dataclass(frozen=True)
class LaggedAttitude:
    """The attitude features of rings' stamps at every lag of a grid, made once for several
    searches on the same stamps and lags (:func:`estimate_offset`'s ``lagged``).

    Attributes:
        lags_s: the lag grid [s].
        features: per ring, (L, T, F) as :func:`estimate_offset` reads them.
        valid: per ring, (L, T): the pose stream gives the attitude there.
        moments: per ring index, the usable samples (T, K), the jackknife blocks (T,) and
            their count of the last search, with its feature moments
            (:func:`pipeline.physics.lagged_regression.block_rss`), which a search
            with the same ones reuses (the counts change from search to search, the
            samples they leave out and the blocks rarely).
    """

    lags_s: FloatArray
    features: tuple[FloatArray, ...]
    valid: tuple[npt.NDArray[np.bool_], ...]
    moments: dict[int, tuple[npt.NDArray[np.bool_], IntArray, int, FeatureMoments]] = field(
        default_factory=dict, compare=False, repr=False
    )


def lagged_attitude(
    rings: Sequence[RingCounts],
    t_pose: IntArray,
    g_pose: FloatArray,
    vehicle: Vehicle,
    max_gap_s: float,
    lags_s: FloatArray,
    h_pose: FloatArray | None = None,
) -> LaggedAttitude | None:
    """The features of every ring at every lag, or None when they would exceed
    :data:`LAG_CACHE_PAIRS` lag x sample pairs per ring (a long log: each search makes them a
    batch at a time)."""
    if t_pose.size < 2 or any(lags_s.size * r.t_ns.size > LAG_CACHE_PAIRS for r in rings):
        return None
    features, valid = [], []
    seg = _pose_segments(t_pose, g_pose, max_gap_s * 1e9)
    for r in rings:
        cols = _weights(r.ring, vehicle, h_pose is not None, r.mean_free)[1]
        batch = _lag_batch(r.t_ns.size)
        f = _feature_array(lags_s.size, r.t_ns.size, cols.size)
        ok = np.empty((lags_s.size, r.t_ns.size), dtype=bool)
        for j in range(0, lags_s.size, batch):
            sl = slice(j, j + batch)
            _lagged_features(
                r, cols, lags_s[sl], t_pose, g_pose, h_pose, max_gap_s * 1e9, seg, (f[sl], ok[sl])
            )
        features.append(f)
        valid.append(ok)
    return LaggedAttitude(lags_s, tuple(features), tuple(valid))


#: the lagged features of a ring, (L, T, F), and where they are valid, (L, T)
_Lagged = tuple[FloatArray, npt.NDArray[np.bool_]]


class FeatureShare:
    """The lagged features (:func:`_lagged_features`) of rings' stamps, kept across several
    :func:`estimate_offset` searches on one pose stream, ``max_gap`` and ``h_pose`` (the
    trial's clock check searches its rings together, then each ring alone: each ring's
    features at each batch of lags are made once).

    Features are found again only for the same :class:`RingCounts` object and the same batch
    of lags (a search whose lag batches differ makes its own: the same numbers either way).
    At most :data:`LAG_CACHE_PAIRS` lag x sample pairs per ring are kept, so a long trial's
    memory does not grow (beyond, it makes its features batch by batch as before).
    """

    def __init__(self) -> None:
        self._kept: dict[tuple[int, float, int], tuple[RingCounts, FloatArray, _Lagged]] = {}
        self._pairs: dict[int, int] = {}

    def get(
        self, ring: RingCounts, taus: FloatArray
    ) -> tuple[FloatArray, npt.NDArray[np.bool_]] | None:
        """The features kept for ``ring`` at exactly the lags ``taus``, or None."""
        got = self._kept.get((id(ring), float(taus[0]), taus.size))
        if got is None or got[0] is not ring or not np.array_equal(got[1], taus):
            return None
        return got[2]

    def put(
        self,
        ring: RingCounts,
        taus: FloatArray,
        features: tuple[FloatArray, npt.NDArray[np.bool_]],
    ) -> None:
        """Keep ``ring``'s features at the lags ``taus`` (unless past the ring's budget)."""
        pairs = self._pairs.get(id(ring), 0) + taus.size * ring.t_ns.size
        if pairs > LAG_CACHE_PAIRS:
            return
        self._pairs[id(ring)] = pairs
        self._kept[(id(ring), float(taus[0]), taus.size)] = (ring, taus.copy(), features)


def _cached_block_rss(
    lagged: LaggedAttitude,
    ring: int,
    weights: FloatArray,
    y: FloatArray,
    usable: npt.NDArray[np.bool_],
    blocks: IntArray,
    n_blocks: int,
) -> tuple[FloatArray, FloatArray]:
    """:func:`pipeline.physics.lagged_regression.block_rss` of ring index ``ring`` on the
    ``lagged`` features, with the feature moments of its last search where the usable samples
    and the blocks are the same (:attr:`LaggedAttitude.moments`)."""
    last = lagged.moments.get(ring)
    same = (
        last is not None
        and last[2] == n_blocks
        and np.array_equal(last[0], usable)
        and np.array_equal(last[1], blocks)
    )
    rss, n_used, mom = block_rss(
        lagged.features[ring],
        lagged.valid[ring],
        weights,
        y,
        usable,
        blocks,
        n_blocks,
        last[3] if same and last is not None else None,
    )
    lagged.moments[ring] = (usable, blocks, n_blocks, mom)
    return rss, n_used


def _vertex(lags: FloatArray, rss: FloatArray) -> float:
    """Grid minimum refined by the parabola through it and its neighbours."""
    if not np.isfinite(rss).any():
        return float("nan")
    i = int(np.nanargmin(rss))
    if 0 < i < lags.size - 1 and np.isfinite(rss[i - 1 : i + 2]).all():
        y0, y1, y2 = rss[i - 1], rss[i], rss[i + 1]
        den = y0 - 2 * y1 + y2
        if den > 0:
            return float(lags[i] + 0.5 * (y0 - y2) / den * (lags[1] - lags[0]))
    return float(lags[i])


def static_rate_pa_s(
    stamps: Sequence[tuple[Ring, IntArray]],
    t_pose: IntArray,
    g_pose: FloatArray,
    vehicle: Vehicle,
    max_gap_s: float,
    h_pose: FloatArray | None = None,
) -> float:
    """rms rate of change of the static dP [Pa/s] over the rings' sample stamps [ns] (between
    consecutive samples with the attitude known at both), over the log and the modules: how
    much the log's motion tells of the clock offset (0: no samples)."""
    if t_pose.size < 2:
        return 0.0
    rates = []
    for ring, t_ns in stamps:
        t = t_ns.astype(np.float64)
        g0, ok0 = gravity_at(t_pose, g_pose, t, max_gap_s * 1e9)
        dp0 = _ring_dp(ring, vehicle, g0, height_at(t_pose, h_pose, t))
        dt = np.diff(t_ns) * 1e-9
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = np.diff(dp0, axis=0) / np.where(dt > 0, dt, np.nan)[:, None]
        m = ok0[1:] & ok0[:-1]
        rates.append(rate[m].reshape(-1))
    rate_all = np.concatenate(rates) if rates else np.zeros(0)
    return float(np.sqrt(np.nanmean(rate_all**2))) if rate_all.size else 0.0


def estimate_offset(
    rings: Sequence[RingCounts],
    t_pose: IntArray,
    g_pose: FloatArray,
    vehicle: Vehicle,
    max_gap_s: float,
    lags_s: FloatArray | None = None,
    n_blocks: int = N_BLOCKS,
    h_pose: FloatArray | None = None,
    edges_ns: FloatArray | None = None,
    lagged: LaggedAttitude | None = None,
    static_rate: float | None = None,
    shared: FeatureShare | None = None,
) -> LatencyEstimate:
    """tau_hat (L2) and its jackknife SE (L3) from the rings' counts and the pose stream
    (``h_pose``: the poses' heights [m], for absolute rings).

    ``edges_ns``: the jackknife's block edges [ns] (a calibration's hold midpoints, so every
    block holds one whole rotation); None: ``n_blocks`` equal stretches of the log.
    ``lagged``: the attitude at these rings' stamps and ``lags_s`` made once by
    :func:`lagged_attitude` for several searches (None: made here, a batch of lags at a time).
    ``static_rate``: :func:`static_rate_pa_s` of these rings' stamps and this pose stream
    when an earlier search on them made it [Pa/s] (None: made here). ``shared``: the lagged
    features of searches on the same pose stream and lags (:class:`FeatureShare`; only without
    ``lagged``), so that a search of a ring alone after the rings together reuses its ring's
    features (the same numbers, bit for bit).
    """
    lags = (
        np.arange(-MAX_LAG_S, MAX_LAG_S + STEP_S / 2, STEP_S) if lags_s is None else lags_s
    ).astype(np.float64)
    if lagged is not None and (
        not np.array_equal(lagged.lags_s, lags)
        or [f.shape[1] for f in lagged.features] != [r.t_ns.size for r in rings]
    ):
        raise ValueError("lagged attitude made for other stamps or another lag grid")
    if t_pose.size < 2 or not rings:
        nan = np.full(lags.size, np.nan)
        return LatencyEstimate(math.nan, math.nan, lags, nan, 0.0, 0, 0)
    t_all = np.concatenate([r.t_ns for r in rings])
    t0, t1 = int(t_all.min()), int(t_all.max())
    if edges_ns is None:
        edges = np.linspace(t0, t1 + 1, n_blocks + 1)
    else:
        edges = np.concatenate([[t0], np.asarray(edges_ns, dtype=np.float64), [t1 + 1]])
        n_blocks = edges.size - 1
    max_gap_ns = max_gap_s * 1e9
    rss = np.zeros((lags.size, n_blocks))
    n_used = np.zeros(lags.size)
    prepared = []
    for r in rings:
        y = np.asarray(r.counts, dtype=np.float64)
        # counts with their ring mean out are pascals, no longer codes (rails NaN before, (L4))
        rail = ring_rails(y, r.ring) if r.mean_free is None else np.zeros(y.shape, dtype=bool)
        good = np.isfinite(y) & ~rail
        blocks = np.clip(np.searchsorted(edges, r.t_ns, side="right") - 1, 0, n_blocks - 1)
        a, cols = _weights(r.ring, vehicle, h_pose is not None, r.mean_free)
        prepared.append((r, y, good, blocks.astype(np.int64), a, cols))
    n_t_max = max(r.t_ns.size for r in rings)
    batch = lags.size if lagged is not None else _lag_batch(n_t_max)
    seg = _pose_segments(t_pose, g_pose, max_gap_ns) if lagged is None else None
    for j0 in range(0, lags.size, batch):
        taus = lags[j0 : j0 + batch]
        for i, (r, y, good, blocks, weights, cols) in enumerate(prepared):
            if lagged is not None:
                rss_l, n_l_used = _cached_block_rss(lagged, i, weights, y, good, blocks, n_blocks)
            else:
                got = shared.get(r, taus) if shared is not None else None
                if got is None:
                    got = _lagged_features(r, cols, taus, t_pose, g_pose, h_pose, max_gap_ns, seg)
                    if shared is not None:
                        shared.put(r, taus, got)
                f, ok = got
                rss_l, n_l_used, _ = block_rss(f, ok, weights, y, good, blocks, n_blocks)
            rss[j0 : j0 + taus.size] += rss_l
            n_used[j0 : j0 + taus.size] += n_l_used
    total = rss.sum(axis=1)
    # the same samples at every lag, except near the pose stream's ends: compare per sample
    with np.errstate(invalid="ignore", divide="ignore"):
        per = total / n_used
    offset = _vertex(lags, per)
    present = np.flatnonzero(rss.sum(axis=0) > 0)
    jack = []
    for b in present:
        with np.errstate(invalid="ignore", divide="ignore"):
            jack.append(_vertex(lags, (total - rss[:, b]) / n_used))
    jk = np.asarray(jack)
    nb = jk.size
    se = float(np.sqrt((nb - 1) / nb * np.sum((jk - jk.mean()) ** 2))) if nb > 1 else math.nan
    # (L3) with the t factor of nb - 1 dof (few blocks: a calibration's seven holds give six),
    # and never below the grid's own resolution, step / sqrt(12) (a minimum on a grid point)
    if nb > 1:
        se *= small_sample_factor(nb, 1)
        if se == 0.0 and lags.size > 1:  # every block's minimum on one grid point
            se = float(lags[1] - lags[0]) / math.sqrt(12.0)
    at_edge = bool(np.isfinite(per).any() and int(np.nanargmin(per)) in (0, lags.size - 1))
    rate_rms = static_rate
    if rate_rms is None:
        stamps = [(r.ring, r.t_ns) for r in rings]
        rate_rms = static_rate_pa_s(stamps, t_pose, g_pose, vehicle, max_gap_s, h_pose)
    return LatencyEstimate(
        offset_s=offset,
        se_s=se,
        lag_s=lags,
        residual_rms_counts=np.sqrt(per),
        static_rate_pa_s=rate_rms,
        n_samples=int(n_used.max()) if n_used.size else 0,
        n_blocks=nb,
        at_edge=at_edge,
    )


def disagrees(trial: LatencyEstimate, cal_offset_s: float, cal_se_s: float) -> bool:
    """Whether a trial's estimate disagrees with its calibration's (module constants): more
    than :data:`DISAGREE_SIGMAS` combined SEs and :data:`DISAGREE_MIN_S` later, or as many
    SEs and :data:`DISAGREE_EARLY_S` earlier; never for an estimate at the edge of its grid
    (a bound, not an estimate).

    The margins are unequal because the flow's bias has a sign, the vehicle's. A trial's
    attitude is the flow's damped response (a roll phi'' + 2 zeta w phi' + w^2 phi = g_r a,
    driven by the flow acceleration a), and the modules read the flow's pressure C a in the
    static pressure's pattern (mode 1; C and the roll gain g_r in that pattern's sign). At one
    drive frequency w', a / phi = (w^2 - w'^2 + 2 i zeta w w') / g_r: the reading's part in
    phase with phi goes into the fitted slope s (B + C (w^2 - w'^2) / g_r, B the static
    pressure per radian) and its part in quadrature is what a lag adds, -s w' tau phi:

        tau_b = -2 zeta w C / (g_r s)                                                    (L5)

    whatever w' (to first order in w' tau; a broadband drive: the same sign, within 50 %,
    tests/estimation/test_latency_trial.py against a brute-force search). Its sign is that of
    -C / g_r, fixed by where the flow's force rolls the hull, not by the trial: the example
    vehicle's (a passively stable hull rolled by the pressure-gradient force at its centre of
    buoyancy) is late, |tau_b| = 2 zeta w (1 + C_a) / (g g_r) = 29 ms (zeta = 0.12 at
    0.55 Hz, C / B = (1 + C_a) / g); measured +6 to +35 ms in every fast trial of the example
    campaigns (:data:`DISAGREE_MIN_S`). A vehicle that reads early would need the margins
    the other way round.
    """
    if trial.at_edge or not (math.isfinite(trial.offset_s) and math.isfinite(cal_offset_s)):
        return False
    d = trial.offset_s - cal_offset_s
    se = math.hypot(trial.se_s if math.isfinite(trial.se_s) else 0.0, cal_se_s or 0.0)
    margin = DISAGREE_MIN_S if d > 0 else DISAGREE_EARLY_S
    return abs(d) > max(DISAGREE_SIGMAS * se, margin)


# --------------------------------------------------------------------------------------------
# A trial's check: the rings' counts as the search reads them
# --------------------------------------------------------------------------------------------

#: a trial is searched only where its attitude turns at least this fast, rms |d g_b / dt| over
#: the pressure stamps [1/s, about rad/s]: the rate of the attitude, not of a static pressure
#: whose size depends on the ring's kind and radius. Measured on the example campaigns (seed
#: 0 clean absolute, seed 3 realistic differential): the low-frequency trials 0.16-0.28, the
#: high-frequency ones 0.63-1.16. Slow trials read their flow most as lag (absolute rings
#: -22 to +46 ms against the clock, docs/dynamic-forces.md "Trial clock check")
TRIAL_MIN_ATTITUDE_RATE = 0.4
#: the share of a trial's samples an absolute module must have for its ring's mean (L4): a
#: module with fewer (failed, silent) is left out of the ring for the check
TRIAL_MEAN_MIN_SHARE = 0.9


def attitude_rate(
    stamps_ns: Sequence[IntArray], t_pose: IntArray, g_pose: FloatArray, max_gap_s: float
) -> float:
    """rms |d g_b / dt| [1/s] between consecutive pressure stamps [ns] with the attitude known
    at both, over every ring's stamps (0: no such pair): how fast the trial's attitude turns."""
    if t_pose.size < 2:
        return 0.0
    rates = []
    for t_ns in stamps_ns:
        t = np.asarray(t_ns, dtype=np.float64)
        g, ok = gravity_at(t_pose, g_pose, t, max_gap_s * 1e9)
        dt = np.diff(t) * 1e-9
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.linalg.norm(np.diff(g, axis=0), axis=1) / np.where(dt > 0, dt, np.nan)
        m = ok[1:] & ok[:-1] & np.isfinite(r)
        rates.append(r[m])
    r_all = np.concatenate(rates) if rates else np.zeros(0)
    return float(np.sqrt(np.mean(r_all**2))) if r_all.size else 0.0


def trial_ring_counts(
    ring: Ring, t_ns: IntArray, counts: FloatArray, slope_counts_per_pa: FloatArray
) -> RingCounts | None:
    """A trial's ring as its clock check searches it: block means of
    :data:`TRIAL_DECIMATE` samples, and for an absolute ring its ring mean taken out (L4):

        y_k(t) = c_k(t) / s_k - mean_j c_j(t) / s_j,   j over the modules kept       (L4)

    (s_k the calibration's slope [counts/Pa]). An absolute module reads the field's a_0, the
    incident wave's own pressure (pipeline/sim/absolute.py (A2): 230-290 Pa rms in the
    example campaign), which every module of the ring sees alike; the static reading's
    ring-mean part (the head of the ring's depth, rho g (x_r g_x - p . up), (H1)) is as
    alike and moves with the pitch and heave that the same wave drives, so no regression
    tells a lag of it from the wave (measured, clean absolute campaign seed 0: each ring
    alone -62 to -52 ms and +23 to +34 ms, the clock at 0). Its around-the-ring part is what
    a differential ring reads. A module with fewer than :data:`TRIAL_MEAN_MIN_SHARE` of the
    samples is left out (its absence would step the mean); a sample where a kept module has
    none is none for the ring, and a rail code none (the values are pascals after (L4)).
    None: fewer than three modules kept. A differential ring's counts are kept as they are
    (its modules read no a_0).
    """
    if not ring.absolute:
        t_d, c_d = decimate(t_ns, counts, TRIAL_DECIMATE)
        return RingCounts(ring, t_d.astype(np.int64), c_d)
    t_d, c_d = decimate(t_ns, np.where(ring_rails(counts, ring), np.nan, counts), TRIAL_DECIMATE)
    finite = np.isfinite(c_d)
    keep: npt.NDArray[np.bool_] = np.asarray(
        finite.mean(axis=0) >= TRIAL_MEAN_MIN_SHARE if c_d.shape[0] else finite.any(axis=0)
    )
    if int(keep.sum()) < 3:
        return None
    with np.errstate(invalid="ignore", divide="ignore"):
        p = c_d / np.where(slope_counts_per_pa != 0, slope_counts_per_pa, np.nan)
    p[:, ~keep] = np.nan
    p[~finite[:, keep].all(axis=1)] = np.nan
    p[:, keep] -= p[:, keep].mean(axis=1, keepdims=True)
    return RingCounts(ring, t_d.astype(np.int64), p, keep)


# --------------------------------------------------------------------------------------------
# A calibration log: the offset and the module hysteresis together
# --------------------------------------------------------------------------------------------

#: coarse search (linear sensors): the whole range in 10 ms steps
COARSE_STEP_S = 0.01
#: search on the compensated counts: the coarse estimate -+ 80 ms (the play's lag delays the
#: readings, so it biases the linear search late) in 2 ms steps
PROFILE_RANGE_S = (-0.08, 0.08)
PROFILE_STEP_S = 0.002
#: points of the local parabola fitted around the profile minimum
PROFILE_FIT_POINTS = 5
#: samples averaged per block for the searches (200 Hz -> 100 Hz; the play operator's loop
#: is the cost). Coarser blocks move the offset by up to 2 ms (measured on the realistic
#: example campaign, seed 0, true widths: 8 samples -2.6 / -1.7 ms, 2 samples -0.5 / +1.2 ms):
#: the play compensated on 40 ms block means and a 0.36 s smoothing does not follow the
#: turning points of the samples
DECIMATE = 2
#: samples of the Savitzky-Golay smoothing of the play compensation's correction
#: (:func:`pipeline.physics.hysteresis.compensate`): 0.09 s of the 100 Hz block means, about
#: the 0.1 s of the 200 Hz samples (``SMOOTH_FULL``) that ``dynamic`` uses; the noise would
#: otherwise eat into the dead band and bias the width high
SMOOTH_DECIMATED = 9
SMOOTH_FULL = 21


@dataclass(frozen=True)
class TimingResult:
    """Clock offset and module hysteresis of one calibration log.

    Attributes:
        offset_s: tau_hat (L2), with the identified hysteresis in (L1) [s].
        se_s: its delete-one-block jackknife SE (L3) [s].
        profile_lag_s: lags of the profile search [s].
        profile_rms_counts: residual RMS there, hysteresis widths fitted at each lag [counts].
        coarse: the first, linear-sensor search over the whole lag range.
        widths: per ring name, the loop-width fit at tau_hat
            (:mod:`pipeline.estimation.hysteresis_fit`).
        compensated_counts: per ring name, the counts with the identified play inverted (H4),
            at every sample (T, K) [counts] (rail codes and gaps NaN).
        compensation_base: per ring name, the counts that compensation ran on (T, K)
            [counts]: rail codes NaN, an absolute ring's stirred ring mean out (L6).
    """

    offset_s: float
    se_s: float
    profile_lag_s: FloatArray
    profile_rms_counts: FloatArray
    coarse: LatencyEstimate
    widths: dict[str, Any]
    compensated_counts: dict[str, FloatArray]
    compensation_base: dict[str, FloatArray]


#: how many times the profile grid may move to a minimum on its edge (L7): each move goes
#: one half-range on, so three reach 240 ms from the coarse estimate, the whole search range
PROFILE_MOVES = 3


class ProfileSearch:
    """Step 3's lag search on the profile grid, coarse estimate -+ :data:`PROFILE_RANGE_S`
    in :data:`PROFILE_STEP_S` steps, one rotation per jackknife block (``edges_ns``, the
    hold midpoints), its grid moved where the minimum lies on its edge (L7).

    The coarse search reads the counts as linear, and the play's lag, a reading w / 2 behind
    the applied pressure while the play is engaged ((H3) of :mod:`pipeline.physics.hysteresis`,
    w = 2 b r), makes it late: tens of ms
    for the example campaign's 23-50 Pa loops, 87 ms for the 60-190 Pa loops of ensemble
    member 17 (sensor span 19.8 kPa, the prior's 1 % of span), which put the truth (24.3 ms)
    outside the -+80 ms grid: the minimum sat on the grid's first lag (31.7 ms), every
    deleted rotation's too, and the jackknife (L3) was 0, floored at the grid's
    step / sqrt(12) = 0.58 ms (z = 12.7). A minimum on an edge is a bound, not an
    estimate, so the grid moves to centre on it (the edge lag is a grid point: the same
    lattice) and the search runs again, at most :data:`PROFILE_MOVES` times, the centre within
    -+:data:`MAX_LAG_S` (the coarse search's range). The moved grid stays for every later
    search (the widths' steps and the jackknife's refits); a refit on the edge moves it too,
    so that no tau_(b) of (L3') is cut short at an edge.

    Called as ``search(rings)`` on a list of :class:`RingCounts` of the stamps it was made
    for; :attr:`grid` is the grid in use [s].
    """

    def __init__(
        self,
        base: Sequence[RingCounts],
        t_pose: IntArray,
        g_pose: FloatArray,
        vehicle: Vehicle,
        max_gap_s: float,
        h_pose: FloatArray | None,
        edges_ns: FloatArray,
        static_rate: float,
        centre_s: float,
    ) -> None:
        self._base = list(base)
        self._pose = (t_pose, g_pose, h_pose)
        self._vehicle = vehicle
        self._max_gap_s = max_gap_s
        self._edges = edges_ns
        self._rate = static_rate
        self.moves = 0
        self._move_to(centre_s)

    def _move_to(self, centre_s: float) -> None:
        self.centre_s = centre_s
        self.grid = centre_s + np.arange(
            PROFILE_RANGE_S[0], PROFILE_RANGE_S[1] + 1e-9, PROFILE_STEP_S
        )
        t_pose, g_pose, h_pose = self._pose
        self._lagged = lagged_attitude(
            self._base, t_pose, g_pose, self._vehicle, self._max_gap_s, self.grid, h_pose
        )

    def _once(self, rings: Sequence[RingCounts]) -> LatencyEstimate:
        t_pose, g_pose, h_pose = self._pose
        return estimate_offset(
            rings,
            t_pose,
            g_pose,
            self._vehicle,
            self._max_gap_s,
            self.grid,
            h_pose=h_pose,
            edges_ns=self._edges,
            lagged=self._lagged,
            static_rate=self._rate,  # the same stamps and poses
        )

    def __call__(self, rings: Sequence[RingCounts]) -> LatencyEstimate:
        est = self._once(rings)
        while est.at_edge and self.moves < PROFILE_MOVES:
            # the edge lag is a grid point, so the new grid is on the old one's lattice
            centre = float(np.clip(est.offset_s, -MAX_LAG_S, MAX_LAG_S))
            if abs(centre - self.centre_s) < 0.5 * PROFILE_STEP_S:
                break  # the grid is at the end of the coarse search's range
            self.moves += 1
            self._move_to(centre)
            est = self._once(rings)
        return est

    def bounded_se(self, est: LatencyEstimate, se_s: float) -> float:
        """The SE to state for the search's final estimate ``est`` whose jackknife gave
        ``se_s`` [s]: on an edge still (moved as far as allowed), the offset is a bound, its
        every refit on that edge too and the jackknife 0 (the step / sqrt(12) floor), so it
        is at least the grid's half-range (L7); else ``se_s``."""
        if not est.at_edge:
            return se_s
        half = 0.5 * (PROFILE_RANGE_S[1] - PROFILE_RANGE_S[0])
        return max(se_s, half)


def decimated_stamps(t_ns: IntArray, factor: int) -> FloatArray:
    """The stamps [ns] of :func:`decimate`'s block means."""
    n = (t_ns.size // factor) * factor
    return np.asarray(t_ns[:n].astype(np.float64).reshape(-1, factor).mean(axis=1))


def decimate(t_ns: IntArray, counts: FloatArray, factor: int) -> tuple[FloatArray, FloatArray]:
    """Block means of ``factor`` samples: times [ns] and counts (NaN if any sample is NaN)."""
    n = (t_ns.size // factor) * factor
    c = counts[:n].reshape(-1, factor, counts.shape[1]).mean(axis=1)
    return decimated_stamps(t_ns, factor), c


def _settling(t_ns: FloatArray, holds_ns: Sequence[tuple[int, int]], settle_s: float) -> Any:
    """Samples (T,) within ``settle_s`` after a hold's start (the fluid settling)."""
    out = np.zeros(t_ns.size, dtype=bool)
    for a, _b in holds_ns:
        out |= (t_ns >= a) & (t_ns < a + settle_s * 1e9)
    return out


def _hold_index(t_ns: FloatArray, holds_ns: Sequence[tuple[int, int]]) -> IntArray:
    """The hold of every sample stamped ``t_ns`` [ns] (T,) (-1 outside holds; a later hold
    where two overlap)."""
    idx = np.full(t_ns.size, -1, dtype=np.int64)
    for h, (a, b) in enumerate(holds_ns):
        idx[(t_ns >= a) & (t_ns <= b)] = h
    return idx


def _ring_static(
    ring: Ring,
    vehicle: Vehicle,
    t_query: FloatArray,
    t_pose: IntArray,
    g_pose: FloatArray,
    h_pose: FloatArray | None,
    max_gap_ns: float,
    hold_index: IntArray,
    n_holds: int,
) -> tuple[FloatArray, FloatArray]:
    """The ring's static dP (T, K) [Pa] at the mocap times ``t_query`` [ns] (NaN where the
    pose stream gives no attitude) and its mean over each of the ``n_holds`` holds' samples
    (H, K) [Pa] (NaN: none; ``hold_index`` (T,) as :func:`_hold_index`)."""
    g, ok = gravity_at(t_pose, g_pose, t_query, max_gap_ns)
    hgt = height_at(t_pose, h_pose, t_query)
    x = np.where(ok[:, None], _ring_dp(ring, vehicle, g, hgt), np.nan)
    xh = np.full((n_holds, ring.n_modules), np.nan)
    for h in range(n_holds):
        sel = (hold_index == h) & ok
        if sel.any():
            xh[h] = x[sel].mean(axis=0)
    return x, xh


def without_stirred_mean(
    ring: Ring,
    vehicle: Vehicle,
    t_ns: FloatArray,
    counts: FloatArray,
    t_pose: IntArray,
    g_pose: FloatArray,
    h_pose: FloatArray | None,
    max_gap_s: float,
    fit_samples: npt.NDArray[np.bool_] | None = None,
) -> FloatArray:
    """A calibration ring's counts (T, K) with the ring mean of the rotations' stirred flow
    taken out, c_k - s_k a_0,flow ((L6) of :mod:`pipeline.estimation.stirred_flow`), for an
    absolute ring of at least :data:`pipeline.estimation.stirred_flow.MIN_MODULES` modules;
    any other ring's counts as they are.

    a_0,flow comes from the mode 2 of the residual e_k = (c_k - o_k - s_k x_k) / s_k after
    each module's linear fit on its static reading x_k at the stamps ``t_ns`` [ns] (no lag:
    the static reading and a lag's error have modes 0 and 1 only, (H1)), over the modules
    with at least :data:`TRIAL_MEAN_MIN_SHARE` of the samples (a ring with fewer such
    modules is left as it is: a failed module does not take the whole ring out of the
    search). A sample whose a_0,flow is unknown (no attitude, a gap leaving too few
    modules) is NaN. ``fit_samples`` (T,): the samples the modules' linear fits use (None:
    all; the offset's jackknife, (L3''), leaves a rotation out of them)."""
    if not ring.absolute or ring.n_modules < MIN_MODULES:
        return counts
    g, ok = gravity_at(t_pose, g_pose, t_ns, max_gap_s * 1e9)
    x = np.where(ok[:, None], _ring_dp(ring, vehicle, g, height_at(t_pose, h_pose, t_ns)), np.nan)
    have = np.isfinite(counts).mean(axis=0) >= TRIAL_MEAN_MIN_SHARE if counts.size else []
    if int(np.sum(have)) < MIN_MODULES:
        return counts
    slope = np.full(ring.n_modules, np.nan)
    resid = np.full(counts.shape, np.nan)
    for k in np.flatnonzero(have):
        u = np.isfinite(x[:, k]) & np.isfinite(counts[:, k])
        if fit_samples is not None:
            u &= fit_samples
        if u.sum() > 3:
            s_k, o_k = np.polyfit(x[u, k], counts[u, k], 1)
            slope[k] = s_k
            resid[:, k] = (counts[:, k] - o_k - s_k * x[:, k]) / s_k
    a0 = stirred_mean_pa(ring, vehicle, resid, smooth_samples(t_ns))
    if a0 is None:
        return counts
    return np.asarray(counts - slope[None, :] * a0[:, None], dtype=np.float64)


def calibrate_timing(
    ingest_dir: Path,
    ring_frames: dict[str, pd.DataFrame],
    vehicle: Vehicle,
    max_gap_s: float,
    holds_ns: Sequence[tuple[int, int]],
    settle_s: float = 2.0,
) -> TimingResult:
    """Offset (L2) and loop widths (W1, W3) of a calibration log (docs/calibration.md).

    0. An absolute ring's counts lose the ring mean of the rotations' stirred flow
       (:func:`without_stirred_mean`, (L6) of :mod:`pipeline.estimation.stirred_flow`), for
       every step below and for the compensated counts the holds' fit reads.
    1. A coarse search with linear sensors over the whole lag range (:data:`COARSE_STEP_S`);
       the play's lag delays the readings, so this estimate is late by up to tens of ms.
    2. The widths from the hold means of the compensated counts (:func:`hold_widths`) at that
       lag: they hardly depend on it.
    3. The lag again on the compensated counts (now linear in the applied pressure), on
       :data:`PROFILE_RANGE_S` around step 1 in :data:`PROFILE_STEP_S` steps (the grid moved
       to a minimum on its edge, (L7) of :class:`ProfileSearch`), refined by the parabola
       through the minimum; SE by (L3) with one rotation per block (blocks split at the hold
       midpoints).
    4. Steps 2 and 3 once more at the new lag.
    5. The widths again from every sample with the mode-1 field projected out
       (:func:`pipeline.estimation.hysteresis_fit.sample_widths`, W3, started from step 4's),
       each kept only where the hold means allow it
       (:func:`pipeline.estimation.hysteresis_fit.hold_means_allow`, W4), and step 3 on the
       counts compensated with them; twice. A width the hold means miss
       reads as a lag (the uncompensated play of the example campaign's modules alone moves
       the offset by about 50 ms), so this step is what makes the offset unbiased.
    6. The SE: the jackknife with the widths refitted without each rotation (L3',
       :func:`joint_jackknife_se`) and step 0's ring mean made again without it (L3'').

    The searches run on :data:`DECIMATE`-sample block means (``holds_ns``: the calibration's
    holds [ns]); the first ``settle_s`` [s] of each hold (the fluid settling,
    ``processing.hold_settle_s``) are left out of the residuals of step 5.
    """
    t_pose, g_pose, heights = pose_track(ingest_dir, vehicle)
    h_pose = heights if any(r.absolute for r in vehicle.rings) else None
    dec: list[tuple[Ring, FloatArray, FloatArray]] = []
    full: list[tuple[Ring, IntArray, FloatArray]] = []
    before_l6: list[FloatArray | None] = []  # an (L6) ring's counts before it, for (L3'')
    for ring in vehicle.rings:
        df = ring_frames[ring.name]
        cols = [f"m{k + 1}_counts" for k in range(ring.n_modules)]
        t_ns = df["t_ns"].to_numpy(np.int64)
        counts = df[cols].to_numpy(np.float64)
        bad = ring_rails(counts, ring)
        counts = np.where(bad, np.nan, counts)
        # (L6): the stirred flow's ring mean out of an absolute ring's counts, for the search
        # and the fit of the holds alike
        l6 = without_stirred_mean(
            ring, vehicle, t_ns.astype(np.float64), counts, t_pose, g_pose, h_pose, max_gap_s
        )
        before_l6.append(None if l6 is counts else counts)
        counts = l6
        full.append((ring, t_ns, counts))
        td, cd = decimate(t_ns, counts, DECIMATE)
        dec.append((ring, td, cd))
    base = [RingCounts(r, t.astype(np.int64), c) for r, t, c in dec]
    lags = np.arange(-MAX_LAG_S, MAX_LAG_S + COARSE_STEP_S / 2, COARSE_STEP_S)
    coarse = estimate_offset(base, t_pose, g_pose, vehicle, max_gap_s, lags, h_pose=h_pose)
    tau = coarse.offset_s if math.isfinite(coarse.offset_s) else 0.0
    max_gap_ns = max_gap_s * 1e9
    widths: dict[str, tuple[FloatArray, FloatArray]] = {}
    slopes: dict[str, FloatArray] = {}

    # the hold of every decimated sample (-1 outside holds)
    hold_idx = [_hold_index(t, holds_ns) for _, t, _ in dec]
    # the counts as every compensation below smooths them (they do not change)
    smooth = [hy.smoothed(c, SMOOTH_DECIMATED) for _, _, c in dec]
    n_holds = len(holds_ns)
    statics: dict[float, list[tuple[FloatArray, FloatArray]]] = {}

    def static_at(tau_s: float) -> list[tuple[FloatArray, FloatArray]]:
        """Per ring, the static dP (T, K) at lag ``tau_s`` (NaN where the pose stream has
        none) and its mean per hold (H, K) [Pa] (made once per lag)."""
        if tau_s not in statics:
            statics.clear()
            statics[tau_s] = [
                _ring_static(
                    ring, vehicle, t - tau_s * 1e9, t_pose, g_pose, h_pose, max_gap_ns, idx, n_holds
                )
                for (ring, t, _), idx in zip(dec, hold_idx, strict=True)
            ]
        return statics[tau_s]

    def identify(tau_s: float) -> list[RingCounts]:
        series = []
        for (ring, _t, c), idx, (x, xh), cs in zip(
            dec, hold_idx, static_at(tau_s), smooth, strict=True
        ):
            s0 = np.ones(ring.n_modules)
            for k in range(ring.n_modules):
                u = np.isfinite(x[:, k]) & np.isfinite(c[:, k])
                if u.sum() > 3:
                    s0[k] = np.polyfit(x[u, k], c[u, k], 1)[0]
            series.append(HoldSeries(xh, c, idx, s0, cs))
        out = []
        # the two rings' plays at every candidate width as one
        fitted = ring_hold_widths(series, WIDTH_GRID_PA, SMOOTH_DECIMATED)
        for (ring, t, c), sr, (w, w_se), cs in zip(dec, series, fitted, smooth, strict=True):
            widths[ring.name] = (w, w_se)
            slopes[ring.name] = sr.slope
            cw = compensated_counts(
                c, np.nan_to_num(w), sr.slope, hy.PLAY_WEIGHT, SMOOTH_DECIMATED, cs
            )
            out.append(RingCounts(ring, t.astype(np.int64), cw))
        return out

    # jackknife blocks (L3) split at the hold midpoints: one whole rotation each
    mids = np.asarray([0.5 * (a + b) for a, b in holds_ns[1:-1]], dtype=np.float64)
    est = coarse
    # step 3's search (the profile grid, one rotation per jackknife block), its grid moved
    # to a minimum on its edge (L7); every search below is on the same stamps: their
    # attitude at the grid's lags is made once per grid
    search = ProfileSearch(
        base, t_pose, g_pose, vehicle, max_gap_s, h_pose, mids, coarse.static_rate_pa_s, tau
    )

    for _ in range(2):
        est = search(identify(tau))
        if math.isfinite(est.offset_s):
            tau = est.offset_s
    identify(tau)
    # 5. the widths from every sample with the mode-1 field projected out (W3), then the
    #    lag once more on the counts compensated with them; twice
    raw_widths: dict[str, FloatArray] = {}
    deleted: dict[str, FloatArray | None] = {}
    # the rotation (jackknife block) of every decimated sample, as estimate_offset splits them
    rotation = [np.searchsorted(mids, t, side="right").astype(np.int64) for _, t, _ in dec]
    for last in (False, True):
        comp_dec = []
        for (ring, t, c), idx, (x, xh), cs, rot in zip(
            dec, hold_idx, static_at(tau), smooth, rotation, strict=True
        ):
            mode1 = design_matrix(ring.gamma, ring.port_separation_rad, SAMPLE_MODES, ring.absolute)
            used = ~_settling(t, holds_ns, settle_s)
            # (W3'): a rotation and the hold after it are two stretches of their own weight
            seg = 2 * rot + (idx >= 0)
            sw = sample_widths(
                t,
                c,
                x,
                mode1,
                widths[ring.name][0],
                slopes[ring.name],
                N_BLOCKS,
                SMOOTH_DECIMATED,
                used,
                cs,
                blocks=rot,
                segments=seg,
                noise_term=last,  # the first pass's SE is replaced by the second's (W8)
            )
            if last:  # (L3'): the widths without each rotation, for the offset's SE
                deleted[ring.name] = np.stack(
                    [
                        sample_widths(
                            t,
                            c,
                            x,
                            mode1,
                            sw.raw_width_pa,
                            slopes[ring.name],
                            N_BLOCKS,
                            SMOOTH_DECIMATED,
                            used & (rot != b),
                            cs,
                            segments=seg,
                            jackknife=False,  # (L3') reads the raw widths alone
                        ).raw_width_pa
                        for b in range(mids.size + 1)
                    ]
                )
            allow = hold_means_allow(
                xh, c, idx, slopes[ring.name], sw.width_pa, SMOOTH_DECIMATED, cs
            )
            widths[ring.name] = (np.where(allow, sw.width_pa, 0.0), sw.width_se_pa)
            raw_widths[ring.name] = sw.raw_width_pa
            cw = compensated_counts(
                c, widths[ring.name][0], slopes[ring.name], hy.PLAY_WEIGHT, SMOOTH_DECIMATED, cs
            )
            comp_dec.append(RingCounts(ring, t.astype(np.int64), cw))
        est = search(comp_dec)
        if math.isfinite(est.offset_s):
            tau = est.offset_s

    def without_rotation(i: int) -> Any:
        """(L3''): ring i's decimated counts with (L6) redone on the modules' fits
        without rotation b (None: not an (L6) ring)."""
        pre = before_l6[i]
        if pre is None:
            return None
        ring, t_full, _ = full[i]
        t_f = t_full.astype(np.float64)
        rot_full = np.searchsorted(mids, t_f, side="right")

        def redo(b: int) -> FloatArray:
            c = without_stirred_mean(
                ring, vehicle, t_f, pre, t_pose, g_pose, h_pose, max_gap_s, rot_full != b
            )
            return decimate(t_full, c, DECIMATE)[1]

        return redo

    # (L3'): the jackknife again, the widths refitted without each rotation as well, and
    # (L3'') an absolute ring's stirred ring mean (L6) made again without it
    se = joint_jackknife_se(
        [
            (
                RingCounts(ring, t.astype(np.int64), c),
                cs,
                rot,
                widths[ring.name][0],
                deleted[ring.name],
                slopes[ring.name],
            )
            for (ring, t, c), cs, rot in zip(dec, smooth, rotation, strict=True)
        ],
        search,
        est.se_s,
        [without_rotation(i) for i in range(len(dec))],
    )
    se = search.bounded_se(est, se)
    fits: dict[str, Any] = {}
    comp: dict[str, FloatArray] = {}
    # the noise of the block means the sample fit saw, for the width it hides (U5''')
    fit_noise = {ring.name: reading_noise(c, SMOOTH_DECIMATED)[0] for ring, _t, c in dec}
    for ring, _t_ns, counts in full:
        w, w_se = widths[ring.name]
        raw = raw_widths.get(ring.name, np.full(w.shape, np.nan))
        # the bound's floor: the width the readings' noise hides from the sample fit
        # (W5, docs/calibration.md; U5''' of docs/dynamic-forces.md)
        floor = hidden_width(fit_noise[ring.name], slopes[ring.name])
        fits[ring.name] = WidthFit(
            w, w_se, slopes[ring.name], width_bound(w, w_se, raw, floor_pa=floor)
        )
        comp[ring.name] = compensated_counts(
            counts, np.nan_to_num(w), slopes[ring.name], hy.PLAY_WEIGHT, SMOOTH_FULL
        )
    return TimingResult(
        offset_s=est.offset_s,
        se_s=se,
        profile_lag_s=est.lag_s,
        profile_rms_counts=est.residual_rms_counts,
        coarse=coarse,
        widths=fits,
        compensated_counts=comp,
        compensation_base={ring.name: counts for ring, _t_ns, counts in full},
    )


def joint_jackknife_se(
    rings: Sequence[
        tuple[RingCounts, FloatArray | None, IntArray, FloatArray, FloatArray | None, FloatArray]
    ],
    search: Any,
    fixed_se_s: float,
    redone: Sequence[Any] | None = None,
) -> float:
    """The clock offset's delete-one-rotation jackknife SE with the loop widths refitted in
    every refit (L3'), so that a width the data leave uncertain widens the offset's SE as
    much as it moves the offset (a missed width reads as lag, about 1 ms per Pa), and an
    absolute ring's stirred ring mean (L6) made again without the rotation (L3'').

    ``rings``: per ring, its (decimated) counts, those counts smoothed as the compensation
    smooths them, the rotation (block) of every sample (T,), the kept widths (K,) [Pa], the
    sample fit's widths with each rotation left out (B, K) [Pa]
    (:attr:`pipeline.estimation.hysteresis_fit.SampleWidthFit.deleted_width_pa`; None: the
    widths held) and the slopes (K,) [counts/Pa]. ``search``: the lag search on a list of
    :class:`RingCounts` (the calibration's profile grid). For each rotation b the counts are
    compensated with the widths refitted without it (a width not identified stays 0: its
    uncertainty is its bound's term in the force's, docs/dynamic-forces.md U5), its samples
    left out, and the lag searched again: tau_(b); then (L3) with the t factor of B - 1 dof,
    never below the grid's resolution. ``fixed_se_s`` (the widths-held SE) is returned when
    fewer than two rotations give an estimate. ``redone``: per ring, None or a function of
    the rotation b giving the ring's (decimated) counts with (L6) made on the modules' fits
    without rotation b (:func:`without_stirred_mean`'s ``fit_samples``): the ring mean it
    takes out is fitted on every rotation, so holding it in a refit would leave rotation b's
    share of it in (L3'').
    """
    n_b = max((int(rot.max()) + 1 for _, _, rot, _, _, _ in rings if rot.size), default=0)
    redo = list(redone) if redone is not None else [None] * len(rings)
    taus = []
    for b in range(n_b):
        part = []
        for (rc, cs, rot, w, dele, slope), again in zip(rings, redo, strict=True):
            wb = w if dele is None else np.where(w > 0, dele[b], 0.0)
            counts, smooth = (rc.counts, cs) if again is None else (again(b), None)
            cw = compensated_counts(
                counts, np.nan_to_num(wb), slope, hy.PLAY_WEIGHT, SMOOTH_DECIMATED, smooth
            )
            cw[rot == b] = np.nan
            part.append(RingCounts(rc.ring, rc.t_ns, cw))
        est = search(part)
        if math.isfinite(est.offset_s):
            taus.append(est.offset_s)
    jk = np.asarray(taus)
    nb = jk.size
    if nb < 2:
        return fixed_se_s
    se = float(np.sqrt((nb - 1) / nb * np.sum((jk - jk.mean()) ** 2)))
    se *= small_sample_factor(nb, 1)
    return max(se, PROFILE_STEP_S / math.sqrt(12.0)) if se == 0.0 else se


def json_keys(result: TimingResult) -> dict[str, Any]:
    """The calibration JSON's top-level timing keys (docs/contracts.md "calibrate")."""

    def fin(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    return {
        "clock_offset_s": fin(result.offset_s),
        "clock_offset_se_s": fin(result.se_s),
        "clock_offset_curve": {
            "lag_s": [round(float(x), 6) for x in result.profile_lag_s],
            "residual_rms_counts": [fin(float(x)) for x in result.profile_rms_counts],
        },
        "clock_offset_coarse_curve": result.coarse.curve(),
        "clock_offset_static_rate_pa_s": result.coarse.static_rate_pa_s,
        "hysteresis_play_weight": hy.PLAY_WEIGHT,
    }


def sensor_keys(
    result: TimingResult, ring: str, module: int, slope: float | None = None
) -> dict[str, Any]:
    """Per-sensor hysteresis keys: ``hysteresis_width_pa``, ``hysteresis_width_se_pa``,
    ``hysteresis_width_status`` (``identified``, ``not identified``; None without a fit) and
    ``hysteresis_width_bound_pa`` (the upper bound of a width not identified, else None).

    The widths are identified as a dead band in counts, w |s_0| with s_0 the first linear
    fit's slope (uncompensated counts on the static dP: low by up to 5 % where the loop is
    a few % of the module's range, as the play's lag flattens it). ``slope`` [counts/Pa],
    the calibration's own slope fitted on the compensated counts, turns that dead band into
    pascals (W6): the width in Pa that the later stages multiply by that slope is then the
    dead band the calibration compensated (None: s_0 kept)."""
    fit = result.widths.get(ring)
    if fit is None:
        return {
            "hysteresis_width_pa": None,
            "hysteresis_width_se_pa": None,
            "hysteresis_width_status": None,
            "hysteresis_width_bound_pa": None,
        }
    w, se = float(fit.width_pa[module - 1]), float(fit.width_se_pa[module - 1])
    bound = float(fit.bound_pa[module - 1]) if fit.bound_pa is not None else math.nan
    s0 = abs(float(fit.slope[module - 1]))
    if slope is not None and math.isfinite(slope) and slope != 0 and math.isfinite(s0) and s0:
        f = s0 / abs(slope)  # (W6): the dead band in counts over the final slope
        w, se, bound = w * f, se * f, bound * f
    known = math.isfinite(w) and w > 0
    return {
        "hysteresis_width_pa": w if math.isfinite(w) else None,
        "hysteresis_width_se_pa": se if math.isfinite(se) else None,
        "hysteresis_width_status": "identified" if known else "not identified",
        "hysteresis_width_bound_pa": None if known or not math.isfinite(bound) else bound,
    }


def with_compensated_counts(data: Any, result: TimingResult, vehicle: Vehicle) -> Any:
    """A copy of a calibration's ``IngestData`` whose ring counts have the play inverted (H4).

    Rail codes stay as they are (the calibration judges failures from them); gaps stay NaN.
    """
    from dataclasses import replace

    rings = {}
    for ring in vehicle.rings:
        df = data.rings[ring.name].copy()
        cols = [f"m{k + 1}_counts" for k in range(ring.n_modules)]
        raw = df[cols].to_numpy(np.float64)
        comp = result.compensated_counts[ring.name]
        rail = ring_rails(raw, ring)
        df[cols] = np.where(rail | ~np.isfinite(comp), raw, comp)
        rings[ring.name] = df
    return replace(data, rings=rings)
