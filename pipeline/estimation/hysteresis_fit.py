"""Identifying each module's hysteresis loop width from a calibration log (docs/calibration.md).

A module's reading follows the play model (H1) of :mod:`pipeline.physics.hysteresis` with the
model's weight b (:data:`pipeline.physics.hysteresis.PLAY_WEIGHT`) and an unknown loop width
w_k. Inverting the model on the counts themselves (H4) for a candidate width,

    c_w(t) = c(t) / a - (b / a) P_{a r s}[c](t),     r = w / 2b,                        (W1)

gives o_k + s_k x_k(t) exactly at the true width, whatever drove the play (static pressure,
the flow stirred by the rotations). The hold means of c_w are regressed on the holds' static
dP (o_k, s_k free) and the residual sum of squares is minimised over a grid of w
(:data:`WIDTH_GRID_PA`), refined by the parabola through the grid minimum: the holds
approached from above and from below differ by w until the width is right. Hold means, not
samples: the stirred flow averages out over a hold. SE: delete-one-hold jackknife. A width
is kept when the hold means support it (F test against w = 0 at 5 %) or when its jackknife
lower bound, w - t_{H-1}(0.95) se, exceeds one grid step (W2): where a module's holds barely
show an under-compensated width (RSS(0) close to the minimum) but an over-compensated one
spoils them, the minimum is sharp from above only. Otherwise the width is set to zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.physics import hysteresis as hy
from pipeline.physics import quantiles

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: grid of loop widths searched [Pa]: 0 to 150 Pa (4 x the 0.5 %-of-span value) in 5 Pa steps
WIDTH_GRID_PA = np.arange(0.0, 150.0 + 1e-9, 5.0)


@dataclass(frozen=True)
class WidthFit:
    """Loop widths of one ring.

    Attributes:
        width_pa: loop width per module (K,) [Pa] (NaN: too few samples).
        width_se_pa: its jackknife SE (K,) [Pa].
        slope: the first linear fit's slope used for the dead band in counts (K,) [counts/Pa].
        bound_pa: upper bound of the widths not identified (width 0) (K,) [Pa]
            (:func:`width_bound`; NaN where identified; None: not computed).
    """

    width_pa: FloatArray
    width_se_pa: FloatArray
    slope: FloatArray
    bound_pa: FloatArray | None = None


#: one-sided level of the upper bound of a width not identified (W5)
BOUND_SIGMAS = 2.0


def width_bound(
    width_pa: FloatArray,
    se_pa: FloatArray,
    raw_pa: FloatArray,
    floor_pa: npt.ArrayLike | None = None,
) -> FloatArray:
    """Upper bound [Pa] of each width that was not identified (W5), NaN where it was.

    A width set to 0 (by the keep rule or the hold means, docs/calibration.md) is "not
    identified", never "no hysteresis": the play may be anything up to
    ``max(raw, floor) + BOUND_SIGMAS se`` (raw: the sample fit's estimate before the keep
    rule). ``floor_pa`` (scalar or (K,)): the width the fit that made ``raw`` cannot see; for
    the calibration's sample fit the width its readings' noise hides,
    :func:`pipeline.physics.width_prior.hidden_width` (0.12 sigma^2 counts: a Monte Carlo
    over this fit has raw +- se cover sub-count loops at or below 1.5 counts of noise,
    quantised or not; before, one ADC count); None: one step of the hold-mean width grid
    (5 Pa). The bound is the centre of the width's distribution plus BOUND_SIGMAS se, so
    the forces recover that centre, max(raw, floor), as ``B - BOUND_SIGMAS se`` and take
    the width as N(centre, se^2) truncated to w >= 0 (docs/dynamic-forces.md, U5''').
    """
    w = np.asarray(width_pa, dtype=np.float64)
    se = np.nan_to_num(np.asarray(se_pa, dtype=np.float64), nan=0.0)
    raw = np.nan_to_num(np.asarray(raw_pa, dtype=np.float64), nan=0.0)
    if floor_pa is None:
        floor: FloatArray | float = float(WIDTH_GRID_PA[1] - WIDTH_GRID_PA[0])
    else:
        floor = np.nan_to_num(np.asarray(floor_pa, dtype=np.float64), nan=0.0)
    bound = np.maximum(np.maximum(raw, 0.0), floor) + BOUND_SIGMAS * se
    return np.asarray(np.where(np.isfinite(w) & (w > 0), np.nan, bound), dtype=np.float64)


def local_vertex(grid: FloatArray, ss: FloatArray, n_points: int = 3) -> float:
    """Vertex of the parabola least-squares fitted to the ``n_points`` grid points nearest the
    minimum of ``ss`` (clipped to the grid; the grid minimum where the parabola opens down)."""
    ok = np.isfinite(ss)
    if ok.sum() < 3:
        return float("nan")
    i = int(np.nanargmin(ss))
    lo = max(0, min(i - n_points // 2, grid.size - n_points))
    sel = slice(lo, lo + n_points)
    c2, c1, _ = np.polyfit(grid[sel] - grid[i], ss[sel], 2)
    if c2 <= 0:
        return float(grid[i])
    return float(np.clip(grid[i] - c1 / (2 * c2), grid[0], grid[-1]))


#: significance of the F test that keeps an identified width (else the width is 0)
EVIDENCE_LEVEL = 0.05


def evident(rss_none: float, rss_best: float, n_holds: int) -> bool:
    """F test of the width against none: (RSS_0 - RSS_w) / (RSS_w / (H - 3)) > F(1, H - 3).

    Three parameters (o, s, w) from H hold means; at :data:`EVIDENCE_LEVEL`.
    """
    dof = n_holds - 3
    if dof < 1 or rss_best <= 0:
        return rss_none > rss_best
    f = (rss_none - rss_best) / (rss_best / dof)
    return bool(f > quantiles.f_ppf(1 - EVIDENCE_LEVEL, 1, dof))


def bounded_away(width: float, se: float, n_holds: int, step_pa: float) -> bool:
    """Whether the width's one-sided lower confidence bound, w - t_{H-1}(1 - level) se, exceeds
    one step of the width grid (the resolution of the search).

    The second kind of evidence (W2): where the holds come from one side of a module's
    pressure range, or the stirred flow has left the play centred at every hold, an
    under-compensated width changes the hold means little (RSS(0) is close to the minimum and
    the F test fails) while an over-compensated one spoils them at once: the minimum is sharp
    from above, and the delete-one-hold jackknife shows it.
    """
    if not (math.isfinite(width) and math.isfinite(se)) or n_holds < 2:
        return False
    t = quantiles.t_ppf(1 - EVIDENCE_LEVEL, n_holds - 1)
    return width - t * se > step_pa


def compensated_counts(
    counts: FloatArray,
    width_pa: npt.ArrayLike,
    slope: npt.ArrayLike,
    weight: float,
    smooth: int = 1,
    counts_smooth: FloatArray | None = None,
    by_column: bool = False,
) -> FloatArray:
    """The play model inverted on the counts (H4), (T, K) [counts].

    :func:`pipeline.physics.hysteresis.compensate` in counts: the loop width w [Pa] is
    w |s| in counts (``slope`` s [counts/Pa]; a first linear fit is close enough, a 1 % slope
    error moves the dead band by 1 %). For the true width this equals o + s x, x the applied
    pressure difference, whatever drove the play (static pressure, stirred flow). ``smooth``:
    samples of the Savitzky-Golay smoothing the correction is evaluated on; ``counts_smooth``:
    the counts so smoothed (:func:`pipeline.physics.hysteresis.smoothed`) when the caller
    has them (None: made here). ``by_column``: the play one column at a time
    (:func:`pipeline.physics.hysteresis.compensate_by_column`: the same numbers in a K-th of
    the temporaries; ``counts_smooth`` is then ignored).
    """
    w_counts = np.asarray(width_pa, dtype=np.float64) * np.abs(np.asarray(slope, dtype=np.float64))
    if by_column:
        return hy.compensate_by_column(counts, w_counts, weight, smooth)
    return hy.compensate(counts, w_counts, weight, smooth, counts_smooth)


@dataclass(frozen=True)
class HoldSeries:
    """One ring's inputs of the hold-mean fits (:func:`hold_widths`, :func:`hold_means_allow`).

    Attributes:
        x_hold_pa: the static dP of each hold (H, K) [Pa].
        counts: the readings along the whole log (T, K) [counts] (NaN: unusable).
        hold_index: the hold of each sample (T,) (-1 outside holds).
        slope: a first linear fit's slope (K,) [counts/Pa].
        counts_smooth: the counts smoothed as the fit smooths them (as
            :func:`compensated_counts`'s; None: made there).
    """

    x_hold_pa: FloatArray
    counts: FloatArray
    hold_index: IntArray
    slope: FloatArray
    counts_smooth: FloatArray | None = None


def hold_rows(hold_index: IntArray) -> IntArray:
    """The samples inside holds (``hold_index`` >= 0), hold by hold, each hold's in time order."""
    rows = np.flatnonzero(hold_index >= 0)
    return rows[np.argsort(hold_index[rows], kind="stable")]


def _hold_means(
    values: FloatArray, hold_of_row: IntArray, use: npt.NDArray[np.bool_]
) -> tuple[IntArray, FloatArray]:
    """The holds with a used row, ascending (H,), and the mean of each one's used rows (H, W).

    ``values`` (N, W) and ``hold_of_row`` (N,) are in :func:`hold_rows` order, so the used rows
    of every hold are one run (in time order: the mean is the one of
    ``values[use & (hold_of_row == h)]``, bit for bit).
    """
    v, hs = (values, hold_of_row) if use.all() else (values[use], hold_of_row[use])
    if not hs.size:
        return hs, np.zeros((0, values.shape[1]))
    starts = np.flatnonzero(np.concatenate([[True], hs[1:] != hs[:-1]]))
    ends = np.concatenate([starts[1:], [hs.size]])
    return hs[starts], np.stack([v[a:b].mean(axis=0) for a, b in zip(starts, ends, strict=True)])


def _line_rss(x: FloatArray, y: FloatArray) -> FloatArray:
    """RSS (W,) of the line fits y_w = o_w + s_w x of hold means ``y`` (H, W) on the holds'
    static dP ``x`` (H,) [Pa], each column with its own offset and slope."""
    xc = x - x.mean()
    yc = y - y.mean(axis=0)
    b = (xc @ yc) / max(float(xc @ xc), 1e-12)
    e = yc - xc[:, None] * b[None, :]
    out: FloatArray = (e * e).sum(axis=0)
    return out


def hold_widths(
    x_hold_pa: FloatArray,
    counts: FloatArray,
    hold_index: IntArray,
    slope: FloatArray,
    grid_pa: FloatArray,
    smooth: int = 1,
) -> tuple[FloatArray, FloatArray]:
    """Loop width per module from the hold means (W1): (K,) widths [Pa] and jackknife SEs [Pa].

    ``x_hold_pa`` (H, K) is the static dP of each hold, ``counts`` (T, K) the readings along the
    whole log, ``hold_index`` (T,) the hold of each sample (-1 outside holds). For each
    candidate width the counts are compensated (:func:`compensated_counts`, the whole history)
    and their hold means regressed on x_hold (o_k, s_k free): the holds approached from above
    and from below differ by w until the width is right. The flow stirred by the rotations
    averages out over a hold far better than sample by sample. SE: delete-one-hold jackknife.
    A width without evidence (neither :func:`evident` nor :func:`bounded_away`) is set to 0, so
    a sensor without hysteresis is not "compensated" (which would only amplify its noise
    inside the dead band).
    """
    series = HoldSeries(x_hold_pa, counts, hold_index, slope)
    return ring_hold_widths([series], grid_pa, smooth)[0]


def ring_hold_widths(
    series: list[HoldSeries], grid_pa: FloatArray, smooth: int = 1
) -> list[tuple[FloatArray, FloatArray]]:
    """:func:`hold_widths` of several rings: the plays of all rings and candidate widths run
    as one (:func:`pipeline.physics.hysteresis.compensate_widths_batch`), and the compensated
    counts are made at the holds' samples only, the ones their means need."""
    rows = [hold_rows(s.hold_index) for s in series]
    # per ring (N, K, W): compensated_counts at the hold samples at every candidate width
    comp = hy.compensate_widths_batch(
        [s.counts for s in series],
        [np.abs(np.asarray(s.slope, np.float64))[:, None] * grid_pa for s in series],
        hy.PLAY_WEIGHT,
        smooth,
        rows,
        [s.counts_smooth for s in series],
    )
    return [_widths(s, cw, r, grid_pa) for s, cw, r in zip(series, comp, rows, strict=True)]


def _widths(
    s: HoldSeries, cw_rows: FloatArray, rows: IntArray, grid_pa: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """:func:`hold_widths` of one ring from its compensated counts at ``rows`` (N, K, W)."""
    n_k = s.counts.shape[1]
    width = np.full(n_k, np.nan)
    se = np.full(n_k, np.nan)
    hold_of_row = s.hold_index[rows]
    usable = np.isfinite(s.counts[rows])
    every = None
    if usable.all():  # every module's hold means at once (the same sums, column by column)
        n_w = cw_rows.shape[2]
        h_all, m_all = _hold_means(cw_rows.reshape(rows.size, -1), hold_of_row, usable[:, 0])
        every = h_all, m_all.reshape(h_all.size, n_k, n_w)
    for k in range(n_k):
        if every is None:
            holds, cm = _hold_means(cw_rows[:, k, :], hold_of_row, usable[:, k])
        else:
            holds, cm = every[0], every[1][:, k, :]
        keep = np.isfinite(s.x_hold_pa[holds, k])
        holds, cm = holds[keep], cm[keep]  # cm: (H, W)
        if holds.size < 4:
            continue
        xh = s.x_hold_pa[holds, k]
        all_h = np.ones(holds.size, bool)
        r_all = _line_rss(xh, cm)
        width[k] = max(local_vertex(grid_pa, r_all, 3), 0.0)
        jk = []
        for h in range(holds.size):
            sel = all_h.copy()
            sel[h] = False
            jk.append(max(local_vertex(grid_pa, _line_rss(xh[sel], cm[sel]), 3), 0.0))
        jka = np.asarray(jk)
        se[k] = math.sqrt((jka.size - 1) / jka.size * float(np.sum((jka - jka.mean()) ** 2)))
        resolved = bounded_away(float(width[k]), se[k], holds.size, float(grid_pa[1] - grid_pa[0]))
        if not (resolved or evident(float(r_all[0]), float(r_all.min()), holds.size)):
            width[k] = 0.0  # no evidence of hysteresis: do not compensate noise
    return width, se


#: width step [Pa] of the finite-difference regressor dc_w/dw of the sample fit (W3)
SAMPLE_DW_PA = 5.0
#: Gauss-Newton passes of the sample fit at most (the compensation is recomputed after each;
#: the play saturates, so a step from far below recovers only part of the width) ...
SAMPLE_PASSES = 12
#: ... stopping when no width moves by more than this [Pa]
SAMPLE_TOL_PA = 0.2
#: a sample-fit width is kept when it exceeds this many of its jackknife SEs (its +-2 SE
#: interval excludes 0) and one ADC count (else 0, "not identified" with the bound of
#: :func:`width_bound`; the 3-SE rule before kept only the widths drawn high: post-selection)
SAMPLE_KEEP_SIGMAS = 2.0
#: the noise added to the readings for the noise term (W8): sqrt(NOISE_ADD_VARIANCE) times each
#: module's own noise, so the refit sees twice the noise's standard deviation
NOISE_ADD_VARIANCE = 3.0
#: seed of the generator of that added noise (the same inputs give the same numbers) ...
NOISE_SEED = 0
#: ... and the number of draws whose mean change of each width is the term
NOISE_DRAWS = 3


@dataclass(frozen=True)
class SampleWidthFit:
    """Loop widths of one ring from every sample, the mode-1 field projected out (W3).

    Attributes:
        width_pa: loop width per module (K,) [Pa] (0 where not resolved).
        width_se_pa: its SE (K,) [Pa]: the delete-one-block jackknife's (the lines refitted
            in it, and the noise term in quadrature, where the terms of W8 were computed).
        raw_width_pa: the estimate before the keep rule (K,) [Pa].
        noise_term_pa: the noise term of (W8) (K,) [Pa] (None: not computed).
        line_term_pa: the line term of (W8) (K,) [Pa] (None: not computed).
    """

    width_pa: FloatArray
    width_se_pa: FloatArray
    raw_width_pa: FloatArray
    noise_term_pa: FloatArray | None = None
    line_term_pa: FloatArray | None = None


def reading_noise(values: FloatArray, smooth: int) -> tuple[FloatArray, float]:
    """Each column's white-noise standard deviation (K,) in the units of ``values`` (T, K), and
    the centre weight h0 of the smoothing the compensation uses.

    The smoothing (:func:`pipeline.physics.hysteresis.smoothed`) is a linear projection with
    centre weight h0, so of white noise sigma it leaves sigma^2 (1 - h0) in the reading minus
    it: sigma^2 = mean((m - m_s)^2) / (1 - h0) (h0 from the smoother's response to an
    impulse; the slow pressure passes the quadratic fit and stays out). Without smoothing
    (h0 = 1) sigma comes from second differences, whose variance is 6 sigma^2.
    """
    m = np.asarray(values, dtype=np.float64)
    n = 4 * max(smooth, 1) + 1
    impulse = np.zeros((n, 1))
    impulse[n // 2] = 1.0
    h0 = float(hy.smoothed(impulse, smooth)[n // 2, 0])
    if h0 > 1.0 - 1e-9:
        return np.sqrt(_column_mean(np.diff(m, 2, axis=0) ** 2) / 6.0), h0
    r = m - hy.smoothed(m, smooth)
    out: FloatArray = np.sqrt(_column_mean(r * r) / max(1.0 - h0, 1e-12))
    return out, h0


def _column_mean(a: FloatArray) -> FloatArray:
    """Mean of each column's finite values (NaN for a column without one, e.g. a silent
    module's, without numpy's warning)."""
    fin = np.isfinite(a)
    n = fin.sum(axis=0)
    tot = np.where(fin, a, 0.0).sum(axis=0)
    out: FloatArray = np.where(n > 0, tot / np.maximum(n, 1), np.nan)
    return out


def _normal_equations(
    y: FloatArray, jac: FloatArray, tt: FloatArray, p_perp: FloatArray, wt: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Normal matrix (3K, 3K) and right side (3K,) of (W3) over the given samples, each
    sample weighted by ``wt`` (T,) (W3')."""
    k = y.shape[1]
    n = np.zeros((3 * k, 3 * k))
    wj = jac * wt[:, None]
    s0, s1, s2 = float(wt.sum()), float((wt * tt).sum()), float((wt * tt * tt).sum())
    sj, stj = wj.sum(axis=0), (tt[:, None] * wj).sum(axis=0)
    n[:k, :k], n[:k, k : 2 * k], n[k : 2 * k, k : 2 * k] = s0 * p_perp, s1 * p_perp, s2 * p_perp
    n[k : 2 * k, :k] = s1 * p_perp
    n[:k, 2 * k :] = -p_perp * sj[None, :]
    n[k : 2 * k, 2 * k :] = -p_perp * stj[None, :]
    n[2 * k :, :k] = n[:k, 2 * k :].T
    n[2 * k :, k : 2 * k] = n[k : 2 * k, 2 * k :].T
    n[2 * k :, 2 * k :] = p_perp * (wj.T @ jac)
    return n, _right_side(y, jac, tt, p_perp, wt)


def _right_side(
    y: FloatArray, jac: FloatArray, tt: FloatArray, p_perp: FloatArray, wt: FloatArray
) -> FloatArray:
    """The right side (3K,) of :func:`_normal_equations` alone (the line term's deleted
    solutions change only it, W8)."""
    py = (y @ p_perp) * wt[:, None]  # P_perp symmetric: rows P y(t), weighted
    out: FloatArray = np.concatenate(
        [py.sum(axis=0), (tt[:, None] * py).sum(axis=0), -(jac * py).sum(axis=0)]
    )
    return out


#: the weights of (W3') are bounded below by this fraction of the largest (a stretch whose
#: residual is hundreds of times the quietest one's still counts a little)
MIN_WEIGHT_FRACTION = 1e-6


def segment_weights(e2: FloatArray, segments: IntArray) -> FloatArray:
    """Weight of every sample (T,): the inverse of its segment's mean squared projected
    residual ``e2`` (T,) [Pa^2] (W3'), normalised to a largest weight of 1 and bounded below
    by :data:`MIN_WEIGHT_FRACTION`."""
    seg = np.asarray(segments, dtype=np.int64)
    n_seg = int(seg.max()) + 1 if seg.size else 0
    tot = np.bincount(seg, weights=e2, minlength=n_seg)
    cnt = np.bincount(seg, minlength=n_seg).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        var = tot / cnt
    w = np.where(np.isfinite(var) & (var > 0), 1.0 / np.where(var > 0, var, 1.0), 0.0)
    if not (w > 0).any():
        return np.ones(seg.size)
    w /= w.max()
    out: FloatArray = np.maximum(w, MIN_WEIGHT_FRACTION)[seg]
    return out


def sample_widths(
    t_ns: FloatArray,
    counts: FloatArray,
    x_pa: FloatArray,
    design_mode1: FloatArray,
    width0_pa: FloatArray,
    slope: FloatArray,
    n_blocks: int,
    smooth: int = 1,
    rows: npt.NDArray[np.bool_] | None = None,
    counts_smooth: FloatArray | None = None,
    blocks: IntArray | None = None,
    segments: IntArray | None = None,
    refit_line: bool = True,
    noise_term: bool | None = None,
    jackknife: bool = True,
) -> SampleWidthFit:
    """Loop widths from every sample of a calibration log, the ring's mode-1 field removed (W3).

    The hold means (W1) see a width only where the play ends a hold at one side of its loop;
    the flow stirred by the rotations, whose inertial pressure rho R (1 + C_a) dU/dt is a
    mode-1 field like the static one, moves the play back and forth and leaves it centred.
    Its pattern is known, though: with ``design_mode1`` A (K, 2) the module pattern of a_1,
    b_1 (:func:`pipeline.physics.fourier.design_matrix`), P = I - A A^+ removes any mode-1
    field, the stirred flow's, the static pressure's and a lag's alike, at every sample.
    Linearised about the current widths, the compensated counts (H4) in Pa,
    y_k = (c_w,k - o_k) / s_k - dP_s,k, obey

        P y(t) = P [d_o + d_d t - diag(J(t)) d_w] + e(t),   J_k = d y_k / d w_k       (W3)

    (d_o, d_d: per-module offset and linear drift, the tank's warming; J by a step of
    :data:`SAMPLE_DW_PA`); d_w is solved by least squares, the widths updated and the
    compensation recomputed, until no width moves by :data:`SAMPLE_TOL_PA` (at most
    :data:`SAMPLE_PASSES`). A width error leaves an offset that
    flips with the direction of the module's own pressure change, different in every
    module, so it survives P.

    Weights (W3'): the stirred flow's pressure beyond mode 1 (its separated-flow part, ~U^2)
    is not removed by P, and where the rotations stir strongly it dominates e(t) and pulls
    the linearised fit towards no width (an ensemble member with 0.9 m/s of stirred flow per
    rad/s: every width of one ring fitted 0, true 37-62 Pa). With ``segments`` (T,), the
    stretch of every sample (a rotation, a hold), each pass weights the samples by the
    inverse of their stretch's mean squared projected residual of the pass before
    (:func:`segment_weights`; the first pass unweighted): a stretch the stirred flow spoils
    counts little, a quiet one fully.

    SE: delete-one-block jackknife (rows of one rotation are correlated), over ``blocks``
    (T,) (one label per sample, e.g. one whole rotation and the hold after it; None:
    ``n_blocks`` contiguous stretches of equal time), with the Student-t factor of its
    blocks (:func:`pipeline.physics.hold_fit.small_sample_factor`, B - 1 dof); with the
    terms of (W8) on (``noise_term``) each deleted solution also refits every module's line
    (the slope and offset that make y) without the block (:func:`_deleted_line_change`,
    linearised: the change of y enters the right side), so the slope's own error, which the
    widths are very sensitive to (about 4 Pa per 0.1 % on an ensemble member), is in the
    jackknife; :attr:`SampleWidthFit.line_term_pa` is what that adds. Keep rule (W5, on
    the jackknife of the widths alone, without the terms of W8): a width whose +-2 SE
    interval does not exclude 0, or below one ADC count (1 / |slope| Pa, the reading's
    quantisation: a narrower loop changes no reading), is set to 0 (not identified: its
    bound, :func:`width_bound`, enters the uncertainty); the raw estimate is kept in
    :attr:`SampleWidthFit.raw_width_pa`.

    Noise term (W8): the readings' own noise opens the compensating play and biases the width
    (high, by up to several Pa where a module's noise is a few counts), the same way in every
    rotation, so the jackknife does not see it. The fit is run :data:`NOISE_DRAWS` times more,
    from its solution, on the readings with white noise of sqrt(:data:`NOISE_ADD_VARIANCE`)
    times each module's own noise added (:func:`reading_noise`; the first level of SIMEX),
    and the mean change of each width, which is the noise's effect again (the width moves
    linearly with the noise's total standard deviation, docs/calibration.md W8), enters the SE
    in quadrature (:attr:`SampleWidthFit.noise_term_pa`). It is a bias, made by the noise
    engaging the play, so the fit's linearisation (which holds the engagement and gives only
    the noise's variance, already in the jackknife) cannot replace these refits (W8).
    ``noise_term``: compute the terms of (W8) (None: where the SE is the blocks' jackknife,
    ``blocks`` given; the refits that need only the raw widths, e.g. (L3')'s, pass no
    blocks). ``jackknife`` False: the raw widths alone (the noise term's refits: no deleted
    solution is solved, the SE is NaN and so every ``width_pa`` 0; ``raw_width_pa`` is the
    same, bit for bit).

    Args:
        t_ns: sample stamps (T,) [ns]; counts: (T, K) [counts] (NaN: unusable);
        x_pa: static dP (T, K) at the current lag [Pa]; width0_pa: start widths (K,) [Pa];
        slope: a first linear fit's slope (K,) [counts/Pa]; smooth: see
        :func:`compensated_counts`; rows: the samples (T,) whose residuals enter (None:
        all; the compensation always runs along the whole history); counts_smooth: as for
        :func:`compensated_counts`.
    """

    k = counts.shape[1]
    a = np.asarray(design_mode1, dtype=np.float64)
    p_perp = np.eye(k) - a @ np.linalg.pinv(a)
    t = (t_ns - t_ns[0]) * 1e-9
    tt = t / max(float(t[-1]), 1e-9) - 0.5
    if blocks is None:
        edges = np.linspace(0.0, float(t[-1]) + 1e-9, n_blocks + 1)
        blk = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, n_blocks - 1)
    else:
        blk = np.asarray(blocks, dtype=np.int64)
        n_blocks = int(blk.max()) + 1 if blk.size else 0
    w = np.maximum(np.nan_to_num(np.asarray(width0_pa, dtype=np.float64)), 0.0)
    jk = np.full((n_blocks, k), np.nan)
    weight = np.ones(t.size)
    terms = noise_term if noise_term is not None else blocks is not None
    jk_plain = np.full((n_blocks, k), np.nan)
    for _ in range(SAMPLE_PASSES):
        # compensated_counts at w and at w + dw: one smoothing, one play of 2 K columns
        pair = np.stack([w, w + SAMPLE_DW_PA], axis=1) * np.abs(np.asarray(slope))[:, None]
        c_pair = hy.compensate_widths(counts, pair, hy.PLAY_WEIGHT, smooth, m_smooth=counts_smooth)
        c0, c1 = c_pair[:, :, 0], c_pair[:, :, 1]
        ok = np.isfinite(c0).all(axis=1) & np.isfinite(x_pa).all(axis=1)
        if rows is not None:
            ok &= rows
        if ok.sum() < 10 * k:
            break
        y = np.empty((int(ok.sum()), k))
        for m in range(k):
            if refit_line:
                s_m, o_m = np.polyfit(x_pa[ok, m], c0[ok, m], 1)
            else:
                s_m = float(slope[m])
                o_m = float(np.median(c0[ok, m] - s_m * x_pa[ok, m]))
            y[:, m] = (c0[ok, m] - o_m) / s_m - x_pa[ok, m]
        jac = (c1[ok] - c0[ok]) / SAMPLE_DW_PA / slope[None, :]
        blk_ok, tt_ok = blk[ok], tt[ok]
        in_block = [blk_ok == b for b in range(n_blocks)]
        # (W3'): solved once with the weights so far, the weights made from each stretch's
        # residual at that solution, and solved again with them (before the widths move:
        # a first unweighted step could take every width to 0, where J says little)
        theta = np.zeros(3 * k)
        for reweigh in (False, True) if segments is not None else (False,):
            if reweigh and segments is not None:
                fit = theta[:k][None, :] + tt_ok[:, None] * theta[k : 2 * k][None, :]
                e = (y - fit + jac * theta[2 * k :][None, :]) @ p_perp
                weight = np.ones(t.size)
                weight[ok] = segment_weights((e * e).sum(axis=1), np.asarray(segments)[ok])
            wt_ok = weight[ok]
            parts = [_normal_equations(y[s], jac[s], tt_ok[s], p_perp, wt_ok[s]) for s in in_block]
            n_all = sum(p[0] for p in parts)
            b_all = sum(p[1] for p in parts)
            theta = np.linalg.lstsq(n_all, b_all, rcond=None)[0]
        for b, (n_b, b_b) in enumerate(parts if jackknife else []):
            if blk_ok.size and not (blk_ok == b).any():
                continue
            jk[b] = jk_plain[b] = np.linalg.lstsq(n_all - n_b, b_all - b_b, rcond=None)[0][2 * k :]
            if terms and refit_line:  # (W8): the line is fitted without block b as well
                keep = blk_ok != b
                dy = _deleted_line_change(c0[ok], x_pa[ok], y, keep)
                rhs = (
                    b_all - b_b + _right_side(dy[keep], jac[keep], tt_ok[keep], p_perp, wt_ok[keep])
                )
                jk[b] = np.linalg.lstsq(n_all - n_b, rhs, rcond=None)[0][2 * k :]
        # y = ... - J d_w: d_w is what the width is short of
        w_new = np.maximum(w + theta[2 * k :], 0.0)
        done = bool(np.all(np.abs(w_new - w) < SAMPLE_TOL_PA))
        w = w_new
        if done:
            break
    se = _jackknife_se(w, jk)
    se_keep = _jackknife_se(w, jk_plain)
    line_pa = np.sqrt(np.maximum(se**2 - se_keep**2, 0.0)) if terms else None
    noise: FloatArray | None = None
    if terms:
        sigma = reading_noise(counts, smooth)[0]
        rng = np.random.default_rng(NOISE_SEED)
        shift = np.zeros(k)
        for _ in range(NOISE_DRAWS):
            added = (
                counts + rng.standard_normal(counts.shape) * math.sqrt(NOISE_ADD_VARIANCE) * sigma
            )
            again = sample_widths(
                t_ns,
                added,
                x_pa,
                design_mode1,
                w,
                slope,
                n_blocks,
                smooth,
                rows,
                None,
                blocks=blocks,
                segments=segments,
                refit_line=refit_line,
                noise_term=False,
                jackknife=False,
            )
            shift += (again.raw_width_pa - w) / NOISE_DRAWS
        noise = np.abs(shift)
        se = np.hypot(se, noise)
    # the keep rule on the jackknife of the widths alone, as before (W8): the terms say how far
    # a width may be off, not whether the play is there (with them, a loop of 120 +- 4 Pa whose
    # noise term is 45 Pa would be left uncompensated)
    return SampleWidthFit(kept_widths(w, se_keep, slope), se, w, noise, line_pa)


def _jackknife_se(w: FloatArray, jk: FloatArray) -> FloatArray:
    """The delete-one-block jackknife SE (K,) [Pa] of the widths ``w`` from the blocks' steps
    ``jk`` (B, K) (NaN rows: blocks without samples), with the Student-t factor of its blocks
    (:func:`pipeline.physics.hold_fit.small_sample_factor`, B - 1 dof)."""
    from pipeline.physics.hold_fit import small_sample_factor

    jk = jk[np.isfinite(jk).all(axis=1)]
    nb = int(jk.shape[0])
    if nb < 2:
        return np.full(w.shape, np.nan)
    jk_w = w[None, :] - (jk - jk.mean(axis=0)[None, :])
    se = np.sqrt((nb - 1) / nb * np.sum((jk_w - jk_w.mean(axis=0)) ** 2, axis=0))
    out: FloatArray = se * small_sample_factor(nb, 1)
    return out


def _deleted_line_change(
    c0: FloatArray, x_pa: FloatArray, y: FloatArray, keep: npt.NDArray[np.bool_]
) -> FloatArray:
    """The change of (W3)'s y (N, K) [Pa] when each module's line (offset, slope) is fitted on
    the rows ``keep`` only (W8): c0 the compensated counts and x_pa the static dP at the rows.

    Every module's least-squares line at once from its centred sums (the same line as
    ``np.polyfit(x, c0, 1)`` on the kept rows, to rounding): s = S_xc / S_xx, o = c_bar - s
    x_bar."""
    xk, ck = x_pa[keep], c0[keep]
    x_bar, c_bar = xk.mean(axis=0), ck.mean(axis=0)
    dx = xk - x_bar[None, :]
    s = (dx * (ck - c_bar[None, :])).sum(axis=0) / (dx * dx).sum(axis=0)
    o = c_bar - s * x_bar
    out: FloatArray = (c0 - o[None, :]) / s[None, :] - x_pa - y
    return out


def kept_widths(width_pa: FloatArray, se_pa: FloatArray, slope: npt.ArrayLike) -> FloatArray:
    """The keep rule (W5) of :func:`sample_widths`: a width beyond :data:`SAMPLE_KEEP_SIGMAS`
    of its SEs and one ADC count (1 / |slope| Pa) stays, any other is 0 (not identified)."""
    floor = 1.0 / np.maximum(np.abs(np.asarray(slope, dtype=np.float64)), 1e-12)
    ok = np.isfinite(se_pa) & (width_pa > SAMPLE_KEEP_SIGMAS * se_pa) & (width_pa > floor)
    out: FloatArray = np.where(ok, width_pa, 0.0)
    return out


def hold_means_allow(
    x_hold_pa: FloatArray,
    counts: FloatArray,
    hold_index: IntArray,
    slope: FloatArray,
    width_pa: FloatArray,
    smooth: int = 1,
    counts_smooth: FloatArray | None = None,
) -> npt.NDArray[np.bool_]:
    """Per module (K,), whether the hold means allow a width (W4).

    The hold means regressed on the holds' static dP (as in :func:`hold_widths`) with the
    counts compensated at ``width_pa`` must not fit worse than uncompensated beyond an F test
    at :data:`EVIDENCE_LEVEL`: RSS_w <= RSS_0 (1 + F(1, H - 3) / (H - 3)). Compensating a
    sensor that has no hysteresis, or too wide a loop, spoils the hold means at once (RSS x
    20-200 at 15-20 Pa), while a width that the stirred flow hides from the holds leaves
    them within a factor of about 1.3 (docs/calibration.md step 5). ``counts_smooth``: as for
    :func:`compensated_counts`.
    """
    n_k = counts.shape[1]
    out = np.ones(n_k, dtype=bool)
    rows = hold_rows(hold_index)
    hold_of_row = hold_index[rows]
    # (N, K, 2): compensated_counts at the hold samples, uncompensated and at the width
    pair = np.stack([np.zeros(n_k), np.nan_to_num(np.asarray(width_pa, np.float64))], axis=1)
    cw_all = hy.compensate_widths(
        counts,
        pair * np.abs(np.asarray(slope, np.float64))[:, None],
        hy.PLAY_WEIGHT,
        smooth,
        rows,
        counts_smooth,
    )
    for k in range(n_k):
        if not (np.isfinite(width_pa[k]) and width_pa[k] > 0):
            continue
        holds, cm = _hold_means(cw_all[:, k, :], hold_of_row, np.isfinite(counts[rows, k]))
        keep = np.isfinite(x_hold_pa[holds, k])
        holds, cm = holds[keep], cm[keep]
        dof = holds.size - 3
        if dof < 1:
            continue
        rss = _line_rss(x_hold_pa[holds, k], cm)
        limit = 1.0 + quantiles.f_ppf(1 - EVIDENCE_LEVEL, 1, dof) / dof
        out[k] = bool(rss[1] <= limit * rss[0])
    return out
