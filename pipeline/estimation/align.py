"""Alignment: pose, plate and controller state interpolated onto pressure sample times.

Rules (docs/ingest.md):

- positions, plate position, set-point and command force: linear in time;
- quaternions: spherical linear interpolation (slerp) between the two bracketing samples, the
  second sign-flipped first when their dot product is negative (q and -q are one rotation), so
  the short arc is taken; nearly equal quaternions fall back to normalised lerp;
- the controller mode (a label): the most recent sample at or before the query time;
- never extrapolated: a query time before the first or after the last source sample is
  invalid; a query time inside a gap between source samples longer than ``max_gap_ns`` is
  invalid; so is one inside a span where a stream's clock stepped back (two stretches of the
  stream share those times, so which sample belongs where is unknown). Invalid rows carry NaN.

Everything here is a pure function of arrays, and :class:`StreamCursor`, which feeds them a
bounded window of a time-sorted stream of batches so that memory does not grow with the log's
length; :func:`pipeline.stages.ingest.aligned.align_ring` streams one ring's samples through
them into aligned.parquet.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: a quaternion whose norm is within this of 1 is normalised; otherwise it is invalid
QUATERNION_NORM_TOLERANCE = 0.1


def bracket(
    t_src: IntArray, t_query: IntArray, max_gap_ns: int
) -> tuple[npt.NDArray[np.intp], FloatArray, BoolArray]:
    """Left bracketing index, fraction and validity of each query time.

    Args:
        t_src: sorted source times [ns], shape (n,).
        t_query: query times [ns], shape (m,).
        max_gap_ns: longest source gap interpolated across [ns].

    Returns:
        ``(i, u, valid)``: source index i with t_src[i] <= t < t_src[i+1] (clipped to a valid
        index), fraction u = (t - t_src[i]) / (t_src[i+1] - t_src[i]) in [0, 1], and valid =
        inside the source span and the bracketing gap no longer than ``max_gap_ns``.
    """
    n = t_src.size
    m = t_query.size
    if n == 0:
        return np.zeros(m, np.intp), np.zeros(m), np.zeros(m, bool)
    i = np.searchsorted(t_src, t_query, side="right") - 1
    inside = (i >= 0) & (t_query <= t_src[-1])
    i = np.clip(i, 0, max(n - 2, 0))
    if n == 1:
        exact = t_query == t_src[0]
        return np.zeros(m, np.intp), np.zeros(m), exact
    t0 = t_src[i]
    dt = t_src[i + 1] - t0
    u = np.clip((t_query - t0) / np.maximum(dt, 1), 0.0, 1.0).astype(np.float64)
    on_left = t_query == t0
    on_right = t_query == t_src[i + 1]
    valid = inside & ((dt <= max_gap_ns) | on_left | on_right)
    return i, u, valid


def interpolate_linear(
    values: FloatArray, i: npt.NDArray[np.intp], u: FloatArray, valid: BoolArray
) -> FloatArray:
    """Linear interpolation of ``values`` (n,) or (n, d) at brackets; NaN where invalid."""
    if values.shape[0] == 0:
        return np.full((i.size, *values.shape[1:]), np.nan)
    if values.shape[0] == 1:
        out = np.repeat(values[:1], i.size, axis=0).astype(np.float64)
    else:
        uu = u.reshape(-1, *([1] * (values.ndim - 1)))
        out = (1.0 - uu) * values[i] + uu * values[i + 1]
    out[~valid] = np.nan
    return out


def slerp(q: FloatArray, i: npt.NDArray[np.intp], u: FloatArray, valid: BoolArray) -> FloatArray:
    """Slerp of unit quaternions ``q`` (n, 4) ``[x, y, z, w]`` at brackets; NaN where invalid.

    q(u) = sin((1-u) W)/sin W q0 + sin(u W)/sin W q1 with cos W = |q0 . q1| and q1 sign-flipped
    when q0 . q1 < 0 (shortest arc); normalised lerp when W < 1e-6 rad.
    """
    if q.shape[0] < 2:
        return interpolate_linear(q, i, u, valid)
    q0 = q[i]
    q1 = q[i + 1].copy()
    d = np.einsum("ij,ij->i", q0, q1)
    flip = d < 0
    q1[flip] *= -1.0
    d = np.clip(np.abs(d), -1.0, 1.0)
    w = np.arccos(d)
    s = np.sin(w)
    small = s < 1e-6
    safe = np.where(small, 1.0, s)
    a = np.where(small, 1.0 - u, np.sin((1.0 - u) * w) / safe)
    b = np.where(small, u, np.sin(u * w) / safe)
    out = a[:, None] * q0 + b[:, None] * q1
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    out[~valid] = np.nan
    return out


def hold_previous(
    values: npt.NDArray[Any], i: npt.NDArray[np.intp], u: FloatArray, valid: BoolArray
) -> npt.NDArray[Any]:
    """Most recent sample at or before the query (the right one when the query hits it)."""
    if values.shape[0] == 0:
        return np.full(i.size, "", dtype=object)
    j = i.copy()
    if values.shape[0] > 1:
        j = np.where(u >= 1.0, i + 1, i)
    out = values[j].astype(object)
    out[~valid] = ""
    return out


def clean_quaternions(q: FloatArray) -> tuple[FloatArray, BoolArray]:
    """Normalise quaternions (n, 4) whose norm is plausible; flag NaN/zero/implausible ones.

    Returns the normalised quaternions and ``ok`` (norm finite and within
    :data:`QUATERNION_NORM_TOLERANCE` of 1).
    """
    with np.errstate(invalid="ignore"):
        n = np.linalg.norm(q, axis=1)
        ok = np.isfinite(n) & (np.abs(n - 1.0) <= QUATERNION_NORM_TOLERANCE)
        out = q / np.where(ok, n, 1.0)[:, None]
    out[~ok] = np.nan
    return out, ok


class StreamCursor:
    """A sliding window over a time-sorted stream, read batch by batch.

    :meth:`window` returns the source samples needed to interpolate at times in [a, b]: the
    last sample at or before a, everything up to b and the first sample after b. Calls must
    come with non-decreasing ``a``; samples older than that are forgotten.

    Args:
        batches: iterator of column dicts (sorted by ``t_ns`` across batches).
        keep: optional row filter applied to each batch (for example valid quaternions only).
    """

    def __init__(
        self,
        batches: Iterator[Mapping[str, npt.NDArray[Any]]],
        keep: Callable[[dict[str, npt.NDArray[Any]]], dict[str, npt.NDArray[Any]]] | None = None,
    ) -> None:
        self._it = batches
        self._keep = keep
        self._cols: dict[str, npt.NDArray[Any]] | None = None
        self._done = False

    def _more(self) -> bool:
        for b in self._it:
            cols = dict(b)
            if self._keep is not None:
                cols = self._keep(cols)
            if self._cols is None:
                self._cols = cols
            else:
                self._cols = {k: np.concatenate([self._cols[k], cols[k]]) for k in self._cols}
            return True
        self._done = True
        return False

    def window(self, a: int, b: int) -> dict[str, npt.NDArray[Any]] | None:
        """Source samples covering [a, b] [ns] (None if the stream is empty)."""
        while not self._done and (self._cols is None or self._cols["t_ns"][-1] <= b):
            self._more()
        if self._cols is None:
            return None
        t = self._cols["t_ns"]
        first = max(int(np.searchsorted(t, a, side="right")) - 1, 0)
        if first > 0:
            self._cols = {k: v[first:] for k, v in self._cols.items()}
        return self._cols


def in_spans(t: IntArray, spans: Sequence[tuple[int, int]]) -> BoolArray:
    """Whether each time [ns] lies in one of the closed, sorted, disjoint ``spans`` [ns]."""
    if not spans:
        return np.zeros(t.size, bool)
    starts = np.array([a for a, _ in spans], dtype=np.int64)
    ends = np.array([b for _, b in spans], dtype=np.int64)
    j = np.searchsorted(starts, t, side="right") - 1
    return (j >= 0) & (t <= ends[np.clip(j, 0, None)])


def pose_window_filter(cols: dict[str, npt.NDArray[Any]]) -> dict[str, npt.NDArray[Any]]:
    """Keep pose samples with a finite position and a plausible quaternion, normalised."""
    q = np.stack([cols["qx"], cols["qy"], cols["qz"], cols["qw"]], axis=1).astype(np.float64)
    qn, ok = clean_quaternions(q)
    pos = np.stack([cols["x_m"], cols["y_m"], cols["z_m"]], axis=1).astype(np.float64)
    ok &= np.isfinite(pos).all(axis=1)
    out = {k: v[ok] for k, v in cols.items()}
    out["qx"], out["qy"], out["qz"], out["qw"] = (qn[ok, j] for j in range(4))
    return out


def shift_onto_clock(
    t_ns: IntArray,
    values: FloatArray,
    valid: BoolArray,
    offset_ns: float,
    span_ns: tuple[int, int] | None = None,
) -> tuple[FloatArray, BoolArray]:
    """Re-align per-sample values (T, d) from stamps t onto the instants t - offset.

    ``values`` were aligned onto the pressure stamps t as if both clocks agreed; a pressure
    sample stamped t was really taken at mocap time t - offset (the calibration's
    ``clock_offset_s``), so the values belonging to it are those at t - offset, linearly
    interpolated between the neighbouring samples. Never extrapolated: a shifted time outside
    the samples, or next to an invalid one, is invalid (NaN).

    ``span_ns``: the first and last stamp of the whole log when ``t_ns`` is a stretch of it
    (with samples of context either side, so that every shifted time inside the log falls
    between two of them: the values there are the whole log's, bit for bit); None: ``t_ns``
    is the whole log.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    if offset_ns == 0 or t.size < 2:
        return np.array(values, dtype=np.float64, copy=True), np.array(valid, dtype=bool)
    q = t.astype(np.float64) - float(offset_ns)
    tf = t.astype(np.float64)
    i = np.clip(np.searchsorted(tf, q, side="right") - 1, 0, t.size - 2)
    lo, hi = (tf[0], tf[-1]) if span_ns is None else (float(span_ns[0]), float(span_ns[1]))
    inside = (q >= lo) & (q <= hi)
    u = np.clip((q - tf[i]) / np.maximum(tf[i + 1] - tf[i], 1.0), 0.0, 1.0)
    v = np.asarray(valid, dtype=bool)
    ok = inside & v[i] & v[i + 1]
    vals = np.asarray(values, dtype=np.float64)
    out = (1.0 - u)[:, None] * vals[i] + u[:, None] * vals[i + 1]
    out[~ok] = np.nan
    return out, ok
