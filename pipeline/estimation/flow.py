"""Array algorithms of the flow inversion: the ring plane's frames, gaps and fit-pattern
segments (docs/flow.md F3, F4). Pure functions of arrays: no files (issue 26's layering; the
``flow`` stage, :mod:`pipeline.stages.flow`, calls them)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]


def to_world(r_wb: FloatArray, body_yz: FloatArray) -> FloatArray:
    """World (y, z) of a ring-plane body vector (y, z): R_wb (0, b_y, b_z), shape (T, 2)."""
    return np.stack(
        [
            r_wb[:, 1, 1] * body_yz[:, 0] + r_wb[:, 1, 2] * body_yz[:, 1],
            r_wb[:, 2, 1] * body_yz[:, 0] + r_wb[:, 2, 2] * body_yz[:, 1],
        ],
        axis=-1,
    )


def plane_map(r_wb: FloatArray, axial_ratio: float = 0.0) -> FloatArray:
    """The matrix A (T, 2, 2) of :func:`to_body`: body (y, z) = A (w_y, w_z) for the world
    vector (k w_y, w_y, w_z), k = ``axial_ratio``."""
    k = axial_ratio
    return np.stack(
        [
            np.stack([r_wb[:, 1, 1] + k * r_wb[:, 0, 1], r_wb[:, 2, 1]], axis=-1),
            np.stack([r_wb[:, 1, 2] + k * r_wb[:, 0, 2], r_wb[:, 2, 2]], axis=-1),
        ],
        axis=-2,
    )


def to_body(r_wb: FloatArray, world_yz: FloatArray, axial_ratio: float = 0.0) -> FloatArray:
    """Body (y, z) of a world vector (k w_y, w_y, w_z): R_wb^T (k w_y, w_y, w_z) restricted to
    the ring plane, shape (T, 2); k = ``axial_ratio`` the flow's world-x (along the hull)
    component per world-y one (0: a flow in the tank's y-z plane; docs/flow.md F3)."""
    return np.asarray(
        np.einsum("tij,tj->ti", plane_map(r_wb, axial_ratio), world_yz), dtype=np.float64
    )


#: Below this |det| of the ring plane's map onto the world's y-z plane (the hull yawed by
#: more than 60 degrees from the tank's y-z plane) the velocity is not reconstructed [-].
MIN_PLANE_DET = 0.5


def from_body(r_wb: FloatArray, body_yz: FloatArray, axial_ratio: float = 0.0) -> FloatArray:
    """The world (y, z) of a flow (k w_y, w_y, w_z) whose ring-plane body components are
    ``body_yz``: the inverse of :func:`to_body` with the same k = ``axial_ratio`` (not the
    transpose :func:`to_world`, which drops the part along the hull's axis: cos^2 pitch of the
    heave), NaN where the map's |det| is below :data:`MIN_PLANE_DET`; shape (T, 2)."""
    a = r_wb[:, 1, 1] + axial_ratio * r_wb[:, 0, 1]  # body y = a w_y + b w_z
    b = r_wb[:, 2, 1]
    c = r_wb[:, 1, 2] + axial_ratio * r_wb[:, 0, 2]  # body z = c w_y + d w_z
    d = r_wb[:, 2, 2]
    det = a * d - b * c
    det = np.where(np.abs(det) >= MIN_PLANE_DET, det, np.nan)
    by, bz = body_yz[:, 0], body_yz[:, 1]
    return np.stack([(d * by - b * bz) / det, (a * bz - c * by) / det], axis=-1)


def axial_in_body(r_wb: FloatArray) -> FloatArray:
    """Ring-plane body (y, z) of a unit world-x vector (along the tank's x axis, which the
    hull's axis is near): rows 1-2 of R_wb^T (1, 0, 0), shape (T, 2)."""
    return np.asarray(r_wb[:, 0, 1:], dtype=np.float64)


def rotate_var(r_wb: FloatArray, var_yz: FloatArray, world: bool) -> FloatArray:
    """Variances of the rotated components (the two taken independent)."""
    m = np.stack(
        [
            np.stack([r_wb[:, 1, 1], r_wb[:, 1, 2]], -1),
            np.stack([r_wb[:, 2, 1], r_wb[:, 2, 2]], -1),
        ],
        -2,
    )  # rows: world y, z; columns: body y, z
    if not world:
        m = np.swapaxes(m, -1, -2)
    return np.asarray(np.einsum("tij,tj->ti", m**2, var_yz), dtype=np.float64)


def fill_gaps(x: FloatArray, t: FloatArray) -> FloatArray:
    """NaN samples of each column linearly interpolated (for the integral), (T, 2)."""
    out = x.copy()
    for j in range(x.shape[1]):
        ok = np.isfinite(x[:, j])
        if ok.sum() >= 2:
            out[~ok, j] = np.interp(t[~ok], t[ok], x[ok, j])
        else:
            out[:, j] = 0.0
    return out


def interp_quaternions(t_q: FloatArray, t: FloatArray, q: FloatArray) -> FloatArray:
    """Quaternions at ``t_q`` by componentwise interpolation (sign-continuous, normalised)."""
    q = q.copy()
    flip = np.concatenate([[1.0], np.sign(np.sum(q[1:] * q[:-1], axis=1))])
    q *= np.cumprod(np.where(flip == 0, 1.0, flip))[:, None]
    out = np.stack([np.interp(t_q, t, q[:, j]) for j in range(4)], axis=1)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return np.asarray(out / np.where(norm > 0, norm, np.nan), dtype=np.float64)


def fit_patterns(n_valid: IntArray, condition: FloatArray, ok: BoolArray) -> IntArray:
    """One id per distinct fit design (its valid modules' count and condition number), -1
    where the ring has no fit at the sample, shape (T,)."""
    key = np.stack([np.asarray(n_valid, np.float64), np.round(condition, 9)], axis=1)
    key = np.where(np.isfinite(key), key, -1.0)
    _, inverse = np.unique(key, axis=0, return_inverse=True)
    out: IntArray = np.where(ok, inverse.reshape(-1), -1).astype(np.int64)
    return out


def segment_means(x: FloatArray, pattern: IntArray) -> FloatArray:
    """Each sample's (T, 2) mean over the contiguous run of its pattern (NaN-aware; runs of
    pattern -1 get NaN)."""
    starts = np.flatnonzero(np.diff(pattern, prepend=pattern[0] - 1))
    out = np.full_like(x, np.nan)
    for a, b in zip(starts, [*starts[1:], pattern.size], strict=True):
        n = np.isfinite(x[a:b]).sum(axis=0)
        if pattern[a] >= 0:
            out[a:b] = np.where(n > 0, np.nansum(x[a:b], axis=0) / np.maximum(n, 1), np.nan)
    return out


def mean_removal_variance(
    u: FloatArray, t_s: FloatArray, pattern: IntArray, period_s: float
) -> FloatArray:
    """Variance (T, 2) [m^2/s^4] of the bias that removing g's mean per run of ``pattern``
    (docs/flow.md F4) leaves: the true relative-flow acceleration's mean over a run of T
    seconds is (u(end) - u(start)) / T, which the removal takes for an error. The velocities
    at the run's ends are those of a flow at an unknown phase: their mean squares, those of
    the estimate ``u`` (T, 2) [m/s] over one ``period_s`` at either end (small where the run
    starts or ends quiet), over T^2. NaN-aware; 0 on runs of pattern -1 or shorter than two
    periods."""
    starts = np.flatnonzero(np.diff(pattern, prepend=pattern[0] - 1))
    out = np.zeros_like(u)
    for a, b in zip(starts, [*starts[1:], pattern.size], strict=True):
        span = float(t_s[b - 1] - t_s[a])
        if pattern[a] < 0 or not span > 2 * period_s:
            continue
        head = u[a:b][t_s[a:b] <= t_s[a] + period_s]
        tail = u[a:b][t_s[a:b] >= t_s[b - 1] - period_s]
        ms = np.nan_to_num(np.nanmean(head**2, axis=0)) + np.nan_to_num(np.nanmean(tail**2, axis=0))
        out[a:b] = ms / span**2
    return out


def near_change(t_s: FloatArray, label: IntArray, span_s: float) -> BoolArray:
    """Samples within ``span_s`` [s] of a change of ``label`` (T,) (e.g. the disturbance's
    onset: where the high-pass's transients are)."""
    change = t_s[1:][np.diff(label) != 0]
    if change.size == 0:
        return np.zeros(t_s.size, dtype=bool)
    j = np.searchsorted(change, t_s)
    last = change.size - 1
    before = change[np.clip(j - 1, 0, last)]
    after = change[np.clip(j, 0, last)]
    out: BoolArray = np.minimum(np.abs(t_s - before), np.abs(t_s - after)) < span_s
    return out
