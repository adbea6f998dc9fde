"""Straight-line fits of many modules at many candidate lags at once, from moment sums.

The clock-offset search (docs/calibration.md "Clock offset and hysteresis", (L1)-(L3)) fits
every module's counts y_k(t) to its static reading x_k(t - tau) by a line, at every lag tau of a
grid, and needs each fit's residual sum of squares split into the jackknife's blocks. The
reading is linear in a few features of the attitude (g_b and, for absolute modules, the
height): x_lk(t) = sum_f a_kf f_lf(t), so every sum the fits need is a product of a
lag-dependent left factor (L, T) with a lag-free right factor (T, K), one matrix product per
block:

    n_lbk   = sum_t in b  ok_lt w_tk            S_x,lbk  = sum_f a_kf sum_t ok_lt f_lft w_tk
    S_y,lbk = sum_t ok_lt w_tk y_tk             S_xy,lbk = sum_f a_kf sum_t ok_lt f_lft w_tk y_tk
    S_yy    = sum_t ok_lt w_tk y_tk^2           S_xx,lbk = sum_ff' a_kf a_kf' sum_t ok f_f f_f' w

(ok: the lag's attitude is valid at t; w: the module's sample is usable). With the module's
totals over the blocks (n, means xbar, ybar, slope s = sum (x - xbar)(y - ybar) / sum (x - xbar)^2)
the residual of block b is

    RSS_lbk = C_yy - 2 s C_xy + s^2 C_xx,   C_uv = S_uv - vbar S_u - ubar S_v + ubar vbar n

(the centred sums of the block about the fit's means). The work per lag is O(T F^2) instead
of O(T K) passes over every module's residuals; features and counts are centred first so the
sums cancel little (the fit has an intercept, so a constant shift changes no residual).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: a module needs this many samples at a lag to count in that lag's residual
MIN_SAMPLES = 3
#: values of the left factors held at once (a few lags' worth: 4 MB, so they stay in cache)
CHUNK_VALUES = 500_000


@dataclass(frozen=True)
class FeatureMoments:
    """The sums of :func:`block_rss` that do not involve the counts, per lag, block and module:
    n_lbk (L, B, K), S_f (L, B, K, F) and S_ff' (L, B, K, P) over the pairs f <= f', of the
    centred features."""

    n: FloatArray
    s_f: FloatArray
    s_ff: FloatArray


def block_rss(
    features: FloatArray,
    ok: BoolArray,
    weights: FloatArray,
    y: FloatArray,
    usable: BoolArray,
    blocks: IntArray,
    n_blocks: int,
    moments: FeatureMoments | None = None,
) -> tuple[FloatArray, FloatArray, FeatureMoments]:
    """Per-block RSS (L, B) of the per-module line fits y_k = o_k + s_k x_k, the used sample
    count per lag (L,), and the :class:`FeatureMoments` of the call.

    Args:
        features: f_lft, shape (L, T, F): the features at each lag's shifted times.
        ok: (L, T): where a lag's features are valid (others are left out of every sum).
        weights: a_kf, shape (K, F): module k reads x = f . a_k.
        y: (T, K) the modules' samples (anything where not ``usable``).
        usable: (T, K) which samples enter the fits.
        blocks: (T,) block index of each sample, in [0, n_blocks).
        n_blocks: B.
        moments: those of a call with the same features, ok, usable and blocks (other
            counts y): only the sums with the counts are made (two thirds of the work with
            two features), the same to the last bit. None: made here.

    A module with fewer than :data:`MIN_SAMPLES` used samples at a lag adds nothing to that
    lag's RSS (its samples still count in the used count); a module whose x does not vary
    there gets slope 0.
    """
    n_l, n_t, n_f = features.shape
    n_k = y.shape[1]
    if np.any(np.diff(blocks) < 0):  # make every block one contiguous run of samples
        order = np.argsort(blocks, kind="stable")
        blocks, features, ok, y, usable = (
            blocks[order],
            features[:, order],
            ok[:, order],
            y[order],
            usable[order],
        )
    bounds = np.searchsorted(blocks, np.arange(n_blocks + 1))
    w = usable.astype(np.float64)
    with np.errstate(invalid="ignore"):
        y0 = np.where(usable, y, 0.0).sum(axis=0) / np.maximum(usable.sum(axis=0), 1)
    yc = np.where(usable, y - y0, 0.0)
    yy = yc * yc
    # a constant per feature changes no fit's residual (each has its own intercept): centre
    # on the first lag's means so that the sums cancel little
    first = ok[0, :, None] & np.isfinite(features[0])
    centre = np.where(first, features[0], 0.0).sum(axis=0) / np.maximum(first.sum(axis=0), 1)
    pairs = [(i, j) for i in range(n_f) for j in range(i, n_f)]
    lin = 1 + n_f  # rows needed against the counts
    n_r = lin + len(pairs)
    # the sums per left factor, lag, block and module: against the usable mask (R, L, B, K)
    # (none when the moments are given) and against the counts (1 + F, L, B, K)
    mw_all = np.zeros((n_r if moments is None else 0, n_l, n_blocks, n_k))
    my_all = np.zeros((lin, n_l, n_blocks, n_k))
    s_yy = np.zeros((n_l, n_blocks, n_k))
    # left factors (R, lags, T): valid, the centred features and their products (0 where not
    # valid; the products only for the moments), a few lags at a time in one reused buffer
    # (it stays in cache)
    chunk = max(1, min(n_l, CHUNK_VALUES // max(n_r * n_t, 1)))
    buf = np.empty((n_r if moments is None else lin, chunk, n_t))
    valid = np.empty((chunk, n_t), dtype=bool)
    for l0 in range(0, n_l, chunk):
        m = min(chunk, n_l - l0)
        left, v = buf[:, :m], valid[:m]
        np.copyto(v, ok[l0 : l0 + m])
        for i in range(n_f):
            np.subtract(features[l0 : l0 + m, :, i], centre[i], out=left[1 + i])
            v &= np.isfinite(left[1 + i])
        np.copyto(left[0], v)
        for i in range(n_f):
            np.copyto(left[1 + i], 0.0, where=~v)
        if moments is None:
            for p, (i, j) in enumerate(pairs):
                np.multiply(left[1 + i], left[1 + j], out=left[lin + p])
        rows = slice(l0, l0 + m)
        for b in range(n_blocks):
            a, e = int(bounds[b]), int(bounds[b + 1])
            if e <= a:
                continue
            lb = left[:, :, a:e]
            if moments is None:
                mw_all[:, rows, b] = (lb.reshape(n_r * m, e - a) @ w[a:e]).reshape(n_r, m, n_k)
            my_all[:, rows, b] = (lb[:lin].reshape(lin * m, e - a) @ yc[a:e]).reshape(lin, m, n_k)
            s_yy[rows, b] = lb[0] @ yy[a:e]
    if moments is None:
        n = mw_all[0]
        s_f = np.ascontiguousarray(np.moveaxis(mw_all[1:lin], 0, -1))
        s_ff = np.ascontiguousarray(np.moveaxis(mw_all[lin:], 0, -1))
    else:
        n, s_f, s_ff = moments.n, moments.s_f, moments.s_ff
    s_y = my_all[0]
    s_fy = np.ascontiguousarray(np.moveaxis(my_all[1:], 0, -1))
    a_k = np.asarray(weights, dtype=np.float64)
    # x-moments: S_x = sum_f a_kf S_f, S_xy = sum_f a_kf S_fy, S_xx = sum_ff' a_kf a_kf' S_ff'
    pair_w = np.stack(
        [a_k[:, i] * a_k[:, j] * (1.0 if i == j else 2.0) for i, j in pairs], axis=-1
    )  # (K, P): the symmetric pairs counted twice
    s_x = np.einsum("lbkf,kf->lbk", s_f, a_k)
    s_xy = np.einsum("lbkf,kf->lbk", s_fy, a_k)
    s_xx = np.einsum("lbkp,kp->lbk", s_ff, pair_w)
    tot_n = n.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        xm = np.nan_to_num(s_x.sum(axis=1) / tot_n)[:, None, :]
        ym = np.nan_to_num(s_y.sum(axis=1) / tot_n)[:, None, :]
    c_xx = s_xx - 2.0 * xm * s_x + xm * xm * n
    c_xy = s_xy - ym * s_x - xm * s_y + xm * ym * n
    c_yy = s_yy - 2.0 * ym * s_y + ym * ym * n
    sxx, sxy = c_xx.sum(axis=1), c_xy.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = np.where(sxx > 0, sxy / np.where(sxx > 0, sxx, 1.0), 0.0)[:, None, :]
    e2 = c_yy - 2.0 * slope * c_xy + slope * slope * c_xx
    e2 = np.where((tot_n >= MIN_SAMPLES)[:, None, :], e2, 0.0)
    return e2.sum(axis=2), tot_n.sum(axis=1), FeatureMoments(n, s_f, s_ff)
