"""A calibration line that treats the static hold as the unit: hold means, Huber fit, jackknife.

The samples of one hold are strongly correlated (slosh, hysteresis, a slow thermal drift all
move the whole hold together), so a fit over samples with independent-sample standard errors
claims a precision the data do not have. Here each hold h of one module contributes one point

    (x_h, ybar_h),   x_h = dP_s at the hold's mean attitude [Pa],  ybar_h = mean counts [counts],

with the standard error of ybar_h from batch means (the hold cut into ``n_batches`` consecutive
pieces; SE = std(piece means) / sqrt(pieces), which stays honest for correlated samples).

The line ybar = offset + slope x is fitted to the hold means with Huber's M-estimator
(iteratively reweighted least squares, tuning constant c = 1.345 for 95 % efficiency at the
normal; Huber 1981, *Robust Statistics*, Sect. 7.8), scale = 1.4826 MAD of the residuals,
floored at the median hold-mean SE so that a near-perfect fit does not down-weight holds for
their noise alone: one hold disturbed by an unsettled flow or a grip on the hull is
down-weighted instead of tilting the line.

Standard errors and covariance of (slope, offset) come from Wu's weighted delete-one-hold
jackknife (Wu 1986, *Ann. Statist.* 14, 1261-1295; Shao & Tu 1995, *The Jackknife and
Bootstrap*, ch. 7):

    theta_(-h) = fit without hold h,  theta = the fit of all H holds,
    l_h = w_h a_h^T (A^T W A)^-1 a_h   (the leverage of hold h, a_h its row of the design,
                                        w_h its Huber weight),
    Cov_J = sum_h (1 - l_h) (theta_(-h) - theta)(theta_(-h) - theta)^T,            (J1)

which needs no model of how the holds scatter (it sees hold-to-hold scatter whatever its cause).
For a least-squares line theta - theta_(-h) = L_h e_h / (1 - l_h) (L_h the column of the
estimator's matrix, e_h the residual), so (J1) is the HC2 sandwich sum_h L_h L_h^T e_h^2 /
(1 - l_h), unbiased when the holds scatter alike since E e_h^2 = (1 - l_h) sigma^2. The
ordinary jackknife, (H - 1) / H sum_h (theta_(-h) - thetabar)^2, is the HC3 form sum_h L_h^2
e_h^2 / (1 - l_h)^2 less a small term: with seven holds and a leverage of 2/7 to 3/7 per hold
it overstated the variance by a factor of about 1 / (1 - l) (docs/calibration.md, item 4:
the offset's +-1 se held 0.88-0.94 of the truths of the validation ensemble before). With H
holds (J1) has about H - 2 degrees of freedom, so the interval
+-2 se_J covers the truth less often than the normal 95.45 % (about 90 % for seven holds:
the standard error is itself estimated from few holds). The stated standard errors are
therefore the small-sample (Student-t) ones,

    se = se_J t_{H-2}(Phi(2)) / 2,        Cov = Cov_J (t_{H-2}(Phi(2)) / 2)^2,

so that +-2 se is the 95.45 % interval (factor 1.32 for seven holds, 1.11 for twelve; no
tuning: the factor follows from H alone). ``tests/physics/test_hold_fit.py`` checks the
coverage by Monte Carlo with hold-level scatter, where per-sample OLS errors cover ~17 %.

An error common to every hold of a module, such as the play compensation's (a loop width
set wrong moves each compensated hold mean by its own amount, the same in every refit), is
invisible to any delete-one-hold scheme. A parameter q that the hold means depend on but the
line does not fit enters as its own term,

    Cov += (L u)(L u)^T,      L = (A^T W A)^-1 A^T W,      u_h = (d ybar_h / d q) se(q),   (J2)

L the converged Huber fit's linear response to the hold means (its weights held) and u the
hold means' shift for a one-SE error of q (``hold_shifts``); the eta prior's term below has
the same form with u = -d sd. (J2) is added after the small-sample factor: se(q) is not
estimated from the holds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.physics import quantiles

FloatArray = npt.NDArray[np.float64]

#: Huber's tuning constant (95 % efficiency under normal errors).
HUBER_C = 1.345
#: Consistency factor of the MAD for the normal distribution.
MAD_NORMAL = 1.4826
#: Pieces a hold is cut into for the batch-means standard error of its mean.
N_BATCHES = 10


@dataclass(frozen=True)
class HoldMeans:
    """Per-hold means of one module.

    Attributes:
        mean: mean of the usable samples per hold, shape (H,) [y units] (NaN: none).
        se: batch-means standard error of each mean, shape (H,) [y units] (NaN: < 2 pieces).
        n: usable samples per hold, shape (H,).
    """

    mean: FloatArray
    se: FloatArray
    n: npt.NDArray[np.int64]


def hold_means(
    y: npt.ArrayLike, hold_index: npt.ArrayLike, n_holds: int, n_batches: int = N_BATCHES
) -> HoldMeans:
    """Mean and batch-means standard error of ``y`` per hold (NaN samples left out).

    Args:
        y: samples in time order, shape (n,).
        hold_index: hold of each sample (0..n_holds-1; other values ignored), shape (n,).
        n_holds: H.
        n_batches: pieces per hold for the standard error.
    """
    ya = np.asarray(y, dtype=np.float64)
    hi = np.asarray(hold_index, dtype=np.int64)
    mean = np.full(n_holds, np.nan)
    se = np.full(n_holds, np.nan)
    n = np.zeros(n_holds, dtype=np.int64)
    for h in range(n_holds):
        v = ya[(hi == h) & np.isfinite(ya)]
        n[h] = v.size
        if v.size == 0:
            continue
        mean[h] = float(v.mean())
        pieces = min(n_batches, v.size)
        if pieces >= 2:
            bm = np.array([p.mean() for p in np.array_split(v, pieces)])
            se[h] = float(bm.std(ddof=1) / np.sqrt(pieces))
    return HoldMeans(mean, se, n)


def _median(v: FloatArray) -> float:
    """``np.median`` of a small 1-d array, bit for bit (the middle one of the sorted values, or
    the mean of the middle two; NaN if any is NaN) without its general machinery, which costs
    far more than the sort of a few hold residuals (:func:`huber_fit` takes two per
    iteration)."""
    s = np.sort(v)
    if not s.size or np.isnan(s[-1]):
        return float("nan")
    h = s.size // 2
    return float(s[h]) if s.size % 2 else float((s[h - 1] + s[h]) / 2.0)


def huber_fit(
    design: npt.ArrayLike,
    y: npt.ArrayLike,
    scale_floor: float = 0.0,
    c: float = HUBER_C,
    max_iter: int = 50,
) -> tuple[FloatArray, FloatArray]:
    """Huber M-estimate of y = design @ beta by IRLS.

    Args:
        design: regressors, shape (H, P) (finite).
        y: ordinates, shape (H,) (finite).
        scale_floor: smallest residual scale used [y units].
        c: Huber tuning constant.
        max_iter: IRLS iterations at most.

    Returns:
        ``(beta, weights)``; weights in (0, 1], 1 for a point within c scales. beta is NaN when
        the weighted design is rank-deficient.
    """
    a = np.asarray(design, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    beta, w = _huber_fits(a, ya[None, :], np.array([scale_floor], dtype=np.float64), c, max_iter)
    return beta[0], w[0]


def huber_line(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    scale_floor: float = 0.0,
    c: float = HUBER_C,
    max_iter: int = 50,
) -> tuple[float, float, FloatArray]:
    """Huber M-estimate of y = offset + slope x (:func:`huber_fit`).

    Returns:
        ``(slope, offset, weights)``; NaN slope and offset with fewer than 2 distinct x.
    """
    xa = np.asarray(x, dtype=np.float64)
    if xa.size < 2 or np.ptp(xa) == 0:
        return float("nan"), float("nan"), np.ones(xa.size)
    beta, w = huber_fit(np.column_stack([np.ones(xa.size), xa]), y, scale_floor, c, max_iter)
    return float(beta[1]), float(beta[0]), w


def small_sample_factor(n_holds: int, n_params: int = 2) -> float:
    """t_{H-P}(Phi(2)) / 2: turns a jackknife SE from H holds and P fitted parameters into one
    whose +-2 se interval covers 95.45 % (module docstring); 1 in the large-H limit."""
    df = max(n_holds - n_params, 1)
    return quantiles.t_ppf(quantiles.norm_cdf(2.0), df) / 2.0


def leverages(design: npt.ArrayLike, weights: npt.ArrayLike) -> FloatArray:
    """l_h = w_h a_h^T (A^T W A)^-1 a_h of each row of ``design`` (H, P) with ``weights`` (H,)
    (the diagonal of the weighted hat matrix; they sum to P)."""
    a = np.asarray(design, dtype=np.float64)
    lev: FloatArray = np.einsum("hp,ph->h", a, linear_response(a, weights))
    return lev


def weighted_jackknife(
    theta: npt.ArrayLike, beta: npt.ArrayLike, design: npt.ArrayLike, weights: npt.ArrayLike
) -> FloatArray:
    """Wu's weighted delete-one covariance (J1) [parameter units^2]: ``theta`` (H, P) the
    delete-one fits, ``beta`` (P,) the full fit, ``design`` (H, P) and ``weights`` (H,) of it."""
    lev = np.clip(leverages(design, weights), 0.0, 1.0)
    d = np.asarray(theta, dtype=np.float64) - np.asarray(beta, dtype=np.float64)
    cov: FloatArray = (d * (1.0 - lev)[:, None]).T @ d
    return cov


def linear_response(design: npt.ArrayLike, weights: npt.ArrayLike) -> FloatArray:
    """L = (A^T W A)^-1 A^T W, shape (P, H): the weighted least-squares fit's response to its
    ordinates (``design`` A (H, P), ``weights`` W (H,), held), as (J2) uses it."""
    a = np.asarray(design, dtype=np.float64)
    aw = a * np.asarray(weights, dtype=np.float64)[:, None]
    out: FloatArray = np.asarray(np.linalg.solve(a.T @ aw, aw.T), dtype=np.float64)
    return out


@dataclass(frozen=True)
class HoldLineFit:
    """Result of :func:`fit_hold_line` for one module.

    Attributes:
        slope: [y / x units].
        offset: [y units].
        slope_se: standard error of the slope (weighted jackknife (J1), small-sample; NaN
            with < 3 holds).
        offset_se: standard error of the offset (same).
        slope_offset_cov: covariance of slope and offset (same) [y^2 / x units].
        weights: Huber weight of each hold used, shape (H_used,).
        residual: hold mean minus the line, shape (H_used,) [y units].
        n_holds: holds used (with a finite mean).
        hysteresis: eta, the direction term [y units] (NaN when not fitted).
        hysteresis_se: its standard error (same method).
    """

    slope: float
    offset: float
    slope_se: float
    offset_se: float
    slope_offset_cov: float
    weights: FloatArray
    residual: FloatArray
    n_holds: int
    hysteresis: float = float("nan")
    hysteresis_se: float = float("nan")


def direction_identifiable(direction: npt.ArrayLike) -> bool:
    """Whether holds approached from both sides (at least two each) separate the hysteresis
    term from the offset, robustly enough to survive deleting any one hold."""
    d = np.asarray(direction, dtype=np.float64)
    return bool((d > 0).sum() >= 2 and (d < 0).sum() >= 2)


def fit_hold_line(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    y_se: npt.ArrayLike,
    direction: npt.ArrayLike | None = None,
    eta_prior: tuple[float, float] | None = None,
    hold_shifts: npt.ArrayLike | None = None,
) -> HoldLineFit:
    """Huber line through hold means with delete-one-hold jackknife errors (module docstring).

    Args:
        x: hold abscissae, shape (H,) [x units].
        y: hold means, shape (H,) (NaN: hold without a usable sample, left out).
        y_se: standard errors of the hold means, shape (H,) (for the scale floor only).
        direction: optional, shape (H,): +1 when the hold was approached from below (its
            pressure rose into it), -1 from above, 0 unknown or relaxed. A play-type
            hysteresis makes the reading lag: y = offset + slope x + eta d with the half-loop
            eta [y units] (negative). When the directions are identifiable
            (:func:`direction_identifiable`) eta is fitted with the line.
        eta_prior: ``(eta, sd)`` [y units] used when they are not: the hold means are
            corrected by eta d before the line is fitted, and the correction's uncertainty sd
            is propagated into the covariance (J J^T sd^2, J the fit's linear response to d).
            Without it (or without directions) a plain line is fitted.
        hold_shifts: optional, shape (M, H) [y units]: per row, the hold means' shift for a
            one-SE error of a parameter the fit does not see (J2; e.g. a module's loop width
            under the play compensation); each adds (L u)(L u)^T to the covariance (NaN
            entries count as 0).
    """
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    sa = np.asarray(y_se, dtype=np.float64)
    da = np.zeros(xa.size) if direction is None else np.asarray(direction, dtype=np.float64)
    use = np.isfinite(xa) & np.isfinite(ya) & np.isfinite(da)
    xs, ys, ds = xa[use], ya[use], da[use]
    shifts = (
        np.zeros((0, int(use.sum())))
        if hold_shifts is None
        else np.nan_to_num(np.atleast_2d(np.asarray(hold_shifts, dtype=np.float64))[:, use])
    )
    se_ok = sa[use][np.isfinite(sa[use])]
    floor = float(np.median(se_ok)) if se_ok.size else 0.0
    h = xs.size
    nan = float("nan")
    if h < 2 or np.ptp(xs) == 0:
        return HoldLineFit(nan, nan, nan, nan, nan, np.ones(h), np.full(h, np.nan), h)
    with_d = direction is not None and direction_identifiable(ds)
    prior = None if with_d or direction is None or not np.any(ds) else eta_prior
    if prior is not None:
        ys = ys - prior[0] * ds
    cols = [np.ones(h), xs] + ([ds] if with_d else [])
    design = np.column_stack(cols)
    floors = np.array([floor])
    betas, ws, covs = _jackknifed_fits(design, ys[None, :], floors)
    if with_d and not np.isfinite(betas[0]).all():  # direction confounded with x: plain line
        with_d, design = False, design[:, :2]
        betas, ws, covs = _jackknifed_fits(design, ys[None, :], floors)
    beta, w, cov = betas[0], ws[0], covs[0]
    eta = float(beta[2]) if with_d else (prior[0] if prior is not None else nan)
    resid = ys - design @ beta if np.isfinite(beta).all() else np.full(h, np.nan)
    if not np.isfinite(cov).all():  # too few holds for the refits, or a refit failed
        return HoldLineFit(float(beta[1]), float(beta[0]), nan, nan, nan, w, resid, h, eta)
    eta_se = nan
    response = linear_response(design, w)
    if prior is not None:
        jac = -response @ ds  # d beta / d eta
        cov = cov + np.outer(jac, jac) * prior[1] ** 2
        eta_se = prior[1]
    for u in shifts:  # (J2)
        lu = response @ u
        cov = cov + np.outer(lu, lu)
    if with_d:
        eta_se = float(np.sqrt(cov[2, 2]))
    return HoldLineFit(
        float(beta[1]),
        float(beta[0]),
        float(np.sqrt(cov[1, 1])),
        float(np.sqrt(cov[0, 0])),
        float(cov[0, 1]),
        w,
        resid,
        h,
        eta,
        eta_se,
    )


def _huber_fits(
    design: FloatArray,
    y: FloatArray,
    scale_floor: FloatArray,
    c: float = HUBER_C,
    max_iter: int = 50,
) -> tuple[FloatArray, FloatArray]:
    """The IRLS of :func:`huber_fit` (the one implementation: :func:`huber_fit` is its row
    of one) of one design (H, P) to many ordinates ``y`` (N, H) with a scale floor each (N,),
    every row stepped together (a stack of SVDs per step: one SVD for the rank, numpy's
    matrix_rank tolerance, and the least-squares solution) and a row left alone once it has
    converged (np.allclose's rule on beta, and on the weights). Returns ``beta``
    (N, P) and ``weights`` (N, H); a row whose weighted design is rank-deficient gets NaN."""
    n, h = y.shape
    p = design.shape[1]
    w = np.ones((n, h))
    beta = np.full((n, p), np.nan)
    if h < p:
        return beta, w
    eps = np.finfo(np.float64).eps * max(design.shape)
    rows = np.arange(n)
    for _ in range(max_iter):
        if not rows.size:
            break
        sw = np.sqrt(w[rows])
        yr = y[rows]
        u_svd, s, vt = np.linalg.svd(design[None, :, :] * sw[:, :, None], full_matrices=False)
        bad = ~(s > s[:, :1] * eps).all(axis=1)
        beta[rows[bad]] = np.nan
        good = ~bad
        rows, sw, yr, u_svd, s, vt = rows[good], sw[good], yr[good], u_svd[good], s[good], vt[good]
        coef = np.einsum("nhp,nh->np", u_svd, yr * sw) / s
        new = np.einsum("npq,np->nq", vt, coef)
        r = yr - new @ design.T
        med = np.median(r, axis=1)
        scale = np.maximum(
            MAD_NORMAL * np.median(np.abs(r - med[:, None]), axis=1), scale_floor[rows]
        )
        safe = np.where(scale > 0, scale, 1.0)
        u = np.where(scale[:, None] > 0, np.abs(r) / safe[:, None], 0.0)
        w_new = np.where(u <= c, 1.0, c / np.maximum(u, 1e-300))
        old = beta[rows]
        done = np.all(np.abs(new - old) <= 1e-12 + 1e-12 * np.abs(old), axis=1)
        beta[rows] = new
        wr = w[rows]
        done &= np.all(np.abs(w_new - wr) <= 1e-8 + 1e-5 * np.abs(wr), axis=1)
        w[rows[~done]] = w_new[~done]
        rows = rows[~done]
    return beta, w


def _jackknifed_fits(
    design: FloatArray, y: FloatArray, scale_floor: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The Huber fits (:func:`_huber_fits`) of ``y`` (N, H) on ``design`` (H, P), their
    delete-one-hold refits and the weighted jackknife's covariance (J1) with the small-sample
    factor: ``beta`` (N, P), ``weights`` (N, H) and ``cov`` (N, P, P), NaN where there are
    fewer than P + 1 holds or the fit or a refit is rank-deficient. The one path of
    :func:`fit_hold_line` (N = 1) and :func:`fit_hold_lines`."""
    n, h = y.shape
    p = design.shape[1]
    beta, w = _huber_fits(design, y, scale_floor)
    cov = np.full((n, p, p), np.nan)
    if h < p + 1:
        return beta, w, cov
    theta = np.empty((n, h, p))
    for i in range(h):
        keep = np.arange(h) != i
        theta[:, i] = _huber_fits(design[keep], y[:, keep], scale_floor)[0]
    factor = small_sample_factor(h, p) ** 2
    for k in range(n):
        if np.isfinite(beta[k]).all() and np.isfinite(theta[k]).all():
            cov[k] = weighted_jackknife(theta[k], beta[k], design, w[k]) * factor
    return beta, w, cov


@dataclass(frozen=True)
class HoldLineFits:
    """:class:`HoldLineFit` of many calibrations of one hold design (:func:`fit_hold_lines`):
    each attribute the field of that name per calibration, shape (N,) (``weights`` and
    ``residual`` (N, H))."""

    slope: FloatArray
    offset: FloatArray
    slope_se: FloatArray
    offset_se: FloatArray
    slope_offset_cov: FloatArray
    weights: FloatArray
    residual: FloatArray
    hysteresis: FloatArray
    hysteresis_se: FloatArray


def fit_hold_lines(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    y_se: npt.ArrayLike,
    direction: npt.ArrayLike | None = None,
) -> HoldLineFits:
    """:func:`fit_hold_line` of N calibrations that share the holds' abscissae ``x`` (H,) and
    ``direction`` (H,) (or none), with hold means ``y`` (N, H) and their SEs ``y_se`` (N, H)
    or (H,), all finite (a Monte Carlo's batch entry point: the Huber fits of all N and of
    their delete-one-hold refits run as stacks; the jackknife (J1) and the small-sample
    factor are :func:`weighted_jackknife`'s and :func:`small_sample_factor`'s per row). Equal
    to :func:`fit_hold_line` row by row to rounding (tests/physics/test_hold_fit.py); a row
    the stacked fit cannot serve (a rank-deficient refit, a direction confounded with x) is
    fitted by :func:`fit_hold_line` itself. No ``eta_prior`` nor ``hold_shifts``."""
    xa = np.asarray(x, dtype=np.float64)
    ya = np.atleast_2d(np.asarray(y, dtype=np.float64))
    sa = np.broadcast_to(np.asarray(y_se, dtype=np.float64), ya.shape)
    da = np.zeros(xa.size) if direction is None else np.asarray(direction, dtype=np.float64)
    if not (np.isfinite(xa).all() and np.isfinite(ya).all() and np.isfinite(da).all()):
        raise ValueError("fit_hold_lines needs finite holds (fit_hold_line leaves NaN ones out)")
    n, h = ya.shape
    nan = np.full(n, np.nan)
    with_d = direction is not None and direction_identifiable(da)
    if h < 2 or np.ptp(xa) == 0:  # no line: row by row
        fits = [fit_hold_line(xa, row, se, direction) for row, se in zip(ya, sa, strict=True)]
        return _stacked(fits, n, h)
    # a one-sided design without a prior is the plain line (fit_hold_line's eta NaN)
    design = np.column_stack([np.ones(h), xa] + ([da] if with_d else []))
    floor = np.array([_median(s[np.isfinite(s)]) if np.isfinite(s).any() else 0.0 for s in sa])
    beta, w, cov = _jackknifed_fits(design, ya, floor)
    resid = ya - beta @ design.T
    redo: npt.NDArray[np.bool_] = np.asarray(~np.isfinite(cov).all(axis=(1, 2)))
    out = HoldLineFits(
        beta[:, 1],
        beta[:, 0],
        np.sqrt(cov[:, 1, 1]),
        np.sqrt(cov[:, 0, 0]),
        cov[:, 0, 1],
        w,
        resid,
        beta[:, 2] if with_d else nan,
        np.sqrt(cov[:, 2, 2]) if with_d else nan.copy(),
    )
    for k in np.flatnonzero(redo):
        f = fit_hold_line(xa, ya[k], sa[k], direction)
        for name in ("slope", "offset", "slope_se", "offset_se", "slope_offset_cov"):
            getattr(out, name)[k] = getattr(f, name)
        out.hysteresis[k], out.hysteresis_se[k] = f.hysteresis, f.hysteresis_se
        out.weights[k], out.residual[k] = f.weights, f.residual
    return out


def _stacked(fits: list[HoldLineFit], n: int, h: int) -> HoldLineFits:
    """The :class:`HoldLineFits` of ``n`` single fits of ``h`` holds each."""

    def col(name: str) -> FloatArray:
        return np.array([getattr(f, name) for f in fits], dtype=np.float64).reshape(n)

    def mat(name: str) -> FloatArray:
        return np.array([getattr(f, name) for f in fits], dtype=np.float64).reshape(n, h)

    return HoldLineFits(
        col("slope"),
        col("offset"),
        col("slope_se"),
        col("offset_se"),
        col("slope_offset_cov"),
        mat("weights"),
        mat("residual"),
        col("hysteresis"),
        col("hysteresis_se"),
    )
