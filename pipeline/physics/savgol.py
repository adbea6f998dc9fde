"""Centred quadratic Savitzky-Golay filters in numpy: the smoothed value and the slope.

A quadratic least-squares fit over n = 2m + 1 samples centred on sample t gives, at the
centre [Savitzky & Golay 1964],

    value:  sum_j c_j x(t + j),  c_j = (3 (3 m^2 + 3 m - 1) - 15 j^2) / ((2m - 1)(2m + 1)(2m + 3))
    slope:  sum_j j x(t + j) / (delta S),  S = sum_j j^2 = m (m + 1)(2m + 1) / 3

(j = -m..m, delta the sample spacing; the j and j^2 terms are orthogonal over the symmetric
window, so the slope is the linear fit's). The first and last m samples take the value or the
slope of the quadratic fitted to the first and last n samples, as scipy's
``savgol_filter(..., mode="interp")`` does; tests check both against it. Numpy only: importing
scipy.signal costs more than these filters do in a stage (about 1.5 s).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def _centred(x: FloatArray, c: FloatArray) -> FloatArray:
    """sum_j c_j x(t + j) for the inner samples, (T - 2m, K)."""
    n = c.size
    n_in = x.shape[0] - (n - 1)
    inner = np.zeros((n_in, x.shape[1]))
    for i in range(n):
        inner += c[i] * x[i : i + n_in]
    return inner


def _edges(x: FloatArray, out: FloatArray, n: int, slope: bool, delta: float) -> None:
    """The first and last m rows of ``out`` from a quadratic fitted to the first and last n
    samples: its value, or with ``slope`` its derivative [per delta]."""
    m, n_t = n // 2, x.shape[0]
    pos = np.arange(n, dtype=np.float64)
    vander = np.stack([pos * pos, pos, np.ones(n)], axis=1)
    at_rows = vander if not slope else np.stack([2 * pos, np.ones(n), np.zeros(n)], axis=1)
    for rows, at in ((slice(0, n), slice(0, m)), (slice(n_t - n, n_t), slice(n - m, n))):
        coef = np.linalg.lstsq(vander, x[rows], rcond=None)[0]  # (3, K)
        edge = at_rows[at] @ coef
        if slope:
            edge = edge / delta
        if at.start == 0:
            out[:m] = edge
        else:
            out[n_t - m :] = edge


def value_coefficients(n: int) -> FloatArray:
    """c_j, j = -m..m, of the fit's value at the centre of n = 2m + 1 samples (module
    docstring)."""
    m = n // 2
    j = np.arange(-m, m + 1, dtype=np.float64)
    c: FloatArray = (3.0 * (3 * m * m + 3 * m - 1) - 15.0 * j * j) / (
        (2 * m - 1) * (2 * m + 1) * (2 * m + 3)
    )
    return c


def centred(x: FloatArray, n: int) -> FloatArray:
    """The fit's value at the inner samples m .. T - m - 1 of the columns of ``x`` (T, K):
    (T - 2m, K), each value the sum over its own window only (so a stretch of a longer
    array with m samples either side gives that array's values, bit for bit)."""
    return _centred(x, value_coefficients(n))


def edge_values(block: FloatArray, n: int, tail: bool) -> FloatArray:
    """The first (or with ``tail`` the last) m values of :func:`smooth` of an array whose
    first (last) n rows are ``block`` (n, K): the quadratic fitted to them (the same numbers
    as :func:`smooth`, the same fit of the same block)."""
    ends = np.concatenate([block, block])
    edge = np.empty_like(ends)
    _edges(ends, edge, n, False, 1.0)
    m = n // 2
    out: FloatArray = edge[2 * n - m :] if tail else edge[:m]
    return out


def smooth(x: npt.ArrayLike, n: int) -> FloatArray:
    """The quadratic fit's value at every sample of the columns of ``x`` (T, K); T >= n, n odd."""
    xa = np.asarray(x, dtype=np.float64)
    m = n // 2
    c = value_coefficients(n)
    out = np.empty_like(xa)
    out[m : xa.shape[0] - m] = _centred(xa, c)
    _edges(xa, out, n, False, 1.0)
    return out


def smooth_columns(
    column: Callable[[int], FloatArray], ends: FloatArray, n: int
) -> Iterator[tuple[int, FloatArray]]:
    """:func:`smooth` of the (T, K) array whose column k is ``column(k)`` (T,), one column at
    a time: yields ``(k, smoothed column k)``. ``ends`` (2n, K): the array's first n and last
    n rows (the edge fits'). The same numbers bit for bit (each inner value is the same sum
    over its own column; the edge fits run on the same (n, K) blocks of all columns at once),
    holding one column, never the whole array."""
    m = n // 2
    c = value_coefficients(n)
    edge = np.empty_like(ends)
    _edges(ends, edge, n, False, 1.0)
    for k in range(ends.shape[1]):
        x_k = np.asarray(column(k), dtype=np.float64)[:, None]
        n_t = x_k.shape[0]
        out = np.empty(n_t)
        out[m : n_t - m] = _centred(x_k, c)[:, 0]
        out[:m], out[n_t - m :] = edge[:m, k], edge[2 * n - m :, k]
        yield k, out


def slope(x: npt.ArrayLike, n: int, delta: float) -> FloatArray:
    """The quadratic fit's derivative at every sample [x units per delta's unit]: of the
    columns of ``x`` (T, K), or of ``x`` (T,); T >= n, n odd, samples ``delta`` apart."""
    xa = np.asarray(x, dtype=np.float64)
    one = xa.ndim == 1
    x2 = xa[:, None] if one else xa
    m = n // 2
    j = np.arange(-m, m + 1, dtype=np.float64)
    out = np.empty_like(x2)
    out[m : x2.shape[0] - m] = _centred(x2, j / (delta * float(j @ j)))
    _edges(x2, out, n, True, delta)
    return out[:, 0] if one else out
