"""Ring pressure field as a Fourier series in azimuth, and its pseudo-inverse fit (S(23)).

The pressure around a ring is

    P(gamma) = a_0 + sum_{n=1..N} (a_n cos n gamma + b_n sin n gamma)            [Pa]

and a module with ports at gamma_k +- alpha/2 measures

    dP_k = sum_n 2 sin(n alpha / 2) (b_n cos n gamma_k - a_n sin n gamma_k),

so a_0 cancels. Stacking rows gives ``A_F C = dP`` with ``C = [a_1..a_N, b_1..b_N]``; the fit is
``C = pinv(A_F) dP`` (Eq. S(23) in the supplement, with the pseudo-inverse for overdetermined or
rank-deficient geometries: the minimum-norm solution sets unobservable modes to zero).

An absolute module (one port, ``ports = 1``, docs/dynamic-forces.md "Absolute sensors") reads the
field itself, P_k = P(gamma_k): its design matrix has the rows
``[cos n gamma_k .. , sin n gamma_k .., 1]`` over ``C = [a_1..a_N, b_1..b_N, a_0]`` (a_0 last,
so the first 2N entries keep the differential layout), and a_0 costs one module: N modes need
2N + 1 absolute modules.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

#: Relative singular-value cut-off of the pseudo-inverse: modes whose column is smaller than
#: this fraction of the largest singular value count as unobservable and are set to zero.
RCOND = 1e-9


def n_columns(n_modes: int, absolute: bool = False) -> int:
    """Unknowns of an N-mode fit: 2N, plus a_0 for absolute modules."""
    return 2 * n_modes + int(absolute)


def design_matrix(
    gamma: npt.ArrayLike, alpha: float, n_modes: int, absolute: bool = False
) -> FloatArray:
    """Design matrix A_F mapping coefficients to module readings.

    Differential (default): shape (K, 2N), ``[a_1..a_N, b_1..b_N]`` to dP_k (S(23)).
    Absolute: shape (K, 2N + 1), ``[a_1..a_N, b_1..b_N, a_0]`` to P(gamma_k).

    Args:
        gamma: module azimuths gamma_k [rad], shape (K,).
        alpha: port separation [rad] (unused when ``absolute``).
        n_modes: number of modes N.
        absolute: one-port modules reading P(gamma_k).
    """
    g = np.asarray(gamma, dtype=np.float64)[:, None]
    n = np.arange(1, n_modes + 1, dtype=np.float64)[None, :]
    if absolute:
        return np.hstack([np.cos(n * g), np.sin(n * g), np.ones_like(g)])
    w = 2.0 * np.sin(n * alpha / 2.0)
    return np.hstack([-w * np.sin(n * g), w * np.cos(n * g)])


def field(coefficients: npt.ArrayLike, gamma: npt.ArrayLike, a0: npt.ArrayLike = 0.0) -> FloatArray:
    """Evaluate P(gamma) of coefficients ``[a_1..a_N, b_1..b_N]`` (shape (..., 2N)) [Pa].

    Returns shape (..., M) for M angles.
    """
    c = np.asarray(coefficients, dtype=np.float64)
    n_modes = c.shape[-1] // 2
    g = np.asarray(gamma, dtype=np.float64)
    n = np.arange(1, n_modes + 1, dtype=np.float64)
    cos = np.cos(np.multiply.outer(n, g))  # (N, M)
    sin = np.sin(np.multiply.outer(n, g))
    out: FloatArray = np.asarray(a0)[..., None] + c[..., :n_modes] @ cos + c[..., n_modes:] @ sin
    return out


def port_differences(coefficients: npt.ArrayLike, gamma: npt.ArrayLike, alpha: float) -> FloatArray:
    """Module readings dP_k = P(gamma_k + alpha/2) - P(gamma_k - alpha/2) [Pa], shape (..., K)."""
    c = np.asarray(coefficients, dtype=np.float64)
    return c @ design_matrix(gamma, alpha, c.shape[-1] // 2).T


def module_readings(
    coefficients: npt.ArrayLike,
    gamma: npt.ArrayLike,
    alpha: float,
    absolute: bool = False,
    a0: npt.ArrayLike = 0.0,
) -> FloatArray:
    """What the modules read of a field ``[a_1..a_N, b_1..b_N]`` (shape (..., 2N)) [Pa].

    Differential: :func:`port_differences`; absolute: P(gamma_k) = a_0 + sum_n (...), by
    the same design matrix the inversion uses. Shape (..., K).
    """
    if not absolute:
        return port_differences(coefficients, gamma, alpha)
    c = np.asarray(coefficients, dtype=np.float64)
    full = np.concatenate(
        [c, np.broadcast_to(np.asarray(a0, np.float64), c.shape[:-1])[..., None]], -1
    )
    return full @ design_matrix(gamma, alpha, c.shape[-1] // 2, absolute=True).T


@dataclass(frozen=True)
class Fit:
    """Result of one pseudo-inverse fit.

    Attributes:
        coefficients: ``[a_1..a_N, b_1..b_N]`` [Pa], shape (..., 2N).
        rank: numerical rank of A_F (a_0's column included for absolute modules).
        condition: effective condition number s_max / s_min over the singular values kept
            (the unobservable directions dropped by the pseudo-inverse are excluded; the rank
            says how many there were).
        a0: the mean pressure a_0 [Pa], shape (...,), for absolute modules; None otherwise
            (differential modules cannot see it).
    """

    coefficients: FloatArray
    rank: int
    condition: float
    a0: FloatArray | None = None


def _kept(s: FloatArray) -> BoolArray:
    """Singular values (descending) the pseudo-inverse keeps: above RCOND of the largest."""
    out: BoolArray = s > RCOND * s[0] if s.size and s[0] > 0 else np.zeros(s.shape, bool)
    return out


def pseudo_inverse(a: FloatArray) -> tuple[FloatArray, int, float]:
    """Moore-Penrose pseudo-inverse of ``a`` with its rank and effective condition number."""
    u, s, vt = np.linalg.svd(a, full_matrices=False)
    keep = _kept(s)
    if not keep.any():
        return np.zeros(a.T.shape), 0, float("inf")
    inv = (vt[keep].T / s[keep]) @ u[:, keep].T
    return inv, int(keep.sum()), float(s[0] / s[keep][-1])


def fit(
    dp: npt.ArrayLike, gamma: npt.ArrayLike, alpha: float, n_modes: int, absolute: bool = False
) -> Fit:
    """Fit Fourier coefficients to module readings (S(23)); ``dp`` of shape (..., K) [Pa].

    With ``absolute`` the readings are P(gamma_k) and the fit also returns a_0.
    """
    inv, rank, cond = pseudo_inverse(design_matrix(gamma, alpha, n_modes, absolute))
    c = np.asarray(dp, dtype=np.float64) @ inv.T
    if absolute:
        return Fit(np.ascontiguousarray(c[..., :-1]), rank, cond, np.asarray(c[..., -1]))
    return Fit(c, rank, cond)


@dataclass(frozen=True)
class BatchFit:
    """Per-sample fits over a validity mask.

    Attributes:
        coefficients: shape (T, 2N_max), ``[a_1..a_N, b_1..b_N]`` [Pa]; modes above the number
            used for a sample are 0, and a sample with too few valid modules is all NaN.
        n_modes: modes fitted per sample, shape (T,) (0 where too few modules).
        rank: rank of the reduced design matrix per sample, shape (T,) (0 where not fitted).
        condition: effective condition number per sample, shape (T,) (NaN where not fitted).
        n_valid: valid modules per sample, shape (T,).
        a0: a_0 per sample [Pa], shape (T,), for absolute modules (NaN where not fitted);
            all NaN for differential modules, which cannot see it.
    """

    coefficients: FloatArray
    n_modes: IntArray
    rank: IntArray
    condition: FloatArray
    n_valid: IntArray
    a0: FloatArray | None = None


def modes_for(n_valid: int, max_modes: int, absolute: bool = False) -> int:
    """The source's counting rule: min(max_modes, floor(n_valid / 2)) modes for n_valid modules.

    Absolute modules also fit a_0, one unknown more: min(max_modes, floor((n_valid - 1) / 2)).
    """
    return min(max_modes, (n_valid - int(absolute)) // 2)


def _rank(a: FloatArray) -> int:
    """Rank of ``a`` by the same cut-off as :func:`pseudo_inverse`."""
    s = np.asarray(np.linalg.svd(a, compute_uv=False), dtype=np.float64)
    return int(_kept(s).sum())


def observable_modes(
    gamma: npt.ArrayLike, cols: npt.ArrayLike, alpha: float, max_modes: int, absolute: bool = False
) -> int:
    """Most modes m <= M that the modules ``cols`` observe as well as the whole ring does.

    M = ``modes_for(K, max_modes)`` is what the whole ring of K modules fits. The modules' rows
    are a subset of the ring's, so equal rank means the same observable subspace: the reduced
    fit loses no direction the full ring could see and adds no bias. On a ring whose every
    mode is observable this is the source's counting rule
    (:func:`modes_for`); where a mode is invisible anyway (six modules at odd multiples of
    30 degrees cannot see b_3, docs/conventions.md), losing one module keeps all N modes instead of
    dropping to N - 1 and aliasing a_3 into b_1 (``docs/dynamic-forces.md``). For absolute
    modules the ranks include a_0's column.
    """
    g = np.asarray(gamma, dtype=np.float64)
    c = np.asarray(cols, dtype=np.intp)
    for m in range(modes_for(g.size, max_modes, absolute), 0, -1):
        sub, whole = design_matrix(g[c], alpha, m, absolute), design_matrix(g, alpha, m, absolute)
        if c.size and _rank(sub) == _rank(whole):
            return m
    return 0


#: Mode rules of :func:`batch_fit`: ``observable`` (default) or the source's ``count``.
MODE_RULES = ("observable", "count")


def batch_fit(
    dp: npt.ArrayLike,
    valid: npt.ArrayLike | None,
    gamma: npt.ArrayLike,
    alpha: float,
    max_modes: int,
    min_modules: int = 3,
    mode_rule: str = "observable",
    absolute: bool = False,
) -> BatchFit:
    """Fit every sample with its own valid modules, one pseudo-inverse per distinct mask.

    A sample with valid mask m uses the modules in m and, by ``mode_rule``, either
    ``observable_modes`` (default: every mode the remaining modules still observe as well as
    the whole ring) or the source's ``count`` rule ``modes_for(|m|, max_modes)`` =
    min(N, floor(|m| / 2)); the two agree whenever every mode is observable. With fewer than
    ``min_modules`` valid modules its coefficients are NaN (never a wrong number). Invalid
    entries of ``dp`` are ignored whatever their value (NaN included).

    Args:
        dp: module readings, shape (T, K) [Pa].
        valid: boolean mask of shape (T, K), or None for all valid (NaN readings are invalid).
        gamma: module azimuths, shape (K,) [rad].
        alpha: port separation [rad].
        max_modes: modes N fitted when enough modules are valid.
        min_modules: fewest valid modules that give a fit.
        mode_rule: ``observable`` or ``count`` (see above).
        absolute: the readings are P(gamma_k) of one-port modules; the fit gains a_0's column
            (:func:`design_matrix`) and the mode rules count it.
    """
    if mode_rule not in MODE_RULES:
        raise ValueError(f"mode_rule must be one of {MODE_RULES}, got {mode_rule!r}")
    x = np.asarray(dp, dtype=np.float64)
    t, k = x.shape
    mask = np.isfinite(x) if valid is None else (np.asarray(valid, dtype=bool) & np.isfinite(x))
    g = np.asarray(gamma, dtype=np.float64)
    n_modes = np.zeros(t, dtype=np.int64)
    rank = np.zeros(t, dtype=np.int64)
    cond = np.full(t, np.nan)
    width = n_columns(max_modes, absolute)
    if t == 0:
        empty = np.zeros(0, dtype=np.int64)
        return _split(np.full((t, width), np.nan), n_modes, rank, cond, empty, max_modes)
    patterns, inverse = mask_patterns(mask)
    n_valid = patterns.sum(axis=1).astype(np.int64)[inverse]
    # One pseudo-inverse per pattern, as weights (2 N_max, |cols|) with zero rows for the modes
    # above the m fitted; None where too few modules are valid.
    solved: list[tuple[npt.NDArray[np.intp], FloatArray, int, int, float] | None] = []
    for pattern in patterns:
        cols = np.flatnonzero(pattern)
        if mode_rule == "count":
            m = modes_for(cols.size, max_modes, absolute)
        else:
            m = observable_modes(g, cols, alpha, max_modes, absolute)
        if cols.size < min_modules or m < 1:
            solved.append(None)
            continue
        inv, r, c = pseudo_inverse(design_matrix(g[cols], alpha, m, absolute))
        w = np.zeros((width, cols.size))
        w[:m] = inv[:m]
        w[max_modes : max_modes + m] = inv[m : 2 * m]
        if absolute:
            w[-1] = inv[-1]
        solved.append((cols, w, m, r, c))

    def apply(xs: FloatArray, cols: npt.NDArray[np.intp], w: FloatArray, dest: FloatArray) -> None:
        # dest = xs[:, cols] @ w.T, written as (w @ xs.T).T into dest's transposed view: the
        # K-major product is much faster than x @ w.T for tall x, and makes no temporary
        sub = xs if cols.size == k else xs[:, cols]
        np.matmul(w, sub.T, out=dest.T)

    # Samples are in time order and masks change rarely: when the patterns form few runs,
    # work on contiguous slices (views) instead of gathering and scattering rows.
    edges = np.concatenate([[0], np.flatnonzero(np.diff(inverse)) + 1, [t]])
    if edges.size - 1 <= max(1, t // 256):
        out = np.empty((t, width))
        for s0, s1 in zip(edges[:-1], edges[1:], strict=True):
            sol = solved[int(inverse[s0])]
            if sol is None:
                out[s0:s1] = np.nan
                continue
            cols, w, m, r, c = sol
            apply(x[s0:s1], cols, w, out[s0:s1])
            n_modes[s0:s1], rank[s0:s1], cond[s0:s1] = m, r, c
        return _split(out, n_modes, rank, cond, n_valid, max_modes)
    out = np.full((t, width), np.nan)
    for p_index, sol in enumerate(solved):
        if sol is None:
            continue
        cols, w, m, r, c = sol
        rows = np.flatnonzero(inverse == p_index)
        block = np.empty((rows.size, width))
        apply(x[rows], cols, w, block)
        out[rows] = block
        n_modes[rows] = m
        rank[rows] = r
        cond[rows] = c
    return _split(out, n_modes, rank, cond, n_valid, max_modes)


def _split(
    out: FloatArray,
    n_modes: IntArray,
    rank: IntArray,
    cond: FloatArray,
    n_valid: IntArray,
    max_modes: int,
) -> BatchFit:
    """BatchFit of the fitted columns: a trailing a_0 column (absolute modules) goes to ``a0``."""
    if out.shape[1] == 2 * max_modes:
        return BatchFit(out, n_modes, rank, cond, n_valid, np.full(out.shape[0], np.nan))
    coef = np.ascontiguousarray(out[:, : 2 * max_modes])
    return BatchFit(coef, n_modes, rank, cond, n_valid, np.ascontiguousarray(out[:, -1]))


def mask_patterns(mask: npt.ArrayLike) -> tuple[BoolArray, IntArray]:
    """Distinct rows of a boolean mask (P, K) and each row's pattern index (T,).

    Equivalent to ``np.unique(mask, axis=0, return_inverse=True)`` (same pattern order), but
    rows are first packed into integers, which is far faster for long masks: a count table for
    K <= 20 (linear time), a 1-D unique for K <= 62, the row-wise unique beyond.
    """
    m = np.asarray(mask, dtype=bool)
    t, k = m.shape
    if k > 62 or t == 0:
        patterns, inverse = np.unique(m, axis=0, return_inverse=True)
        return patterns, np.asarray(inverse, dtype=np.int64).reshape(-1)
    # bit j of the code is column k-1-j, so that code order equals np.unique's row order
    packed = np.packbits(m, axis=1)  # big-endian bytes, zero-padded on the right
    code = packed[:, 0].astype(np.int64)
    for byte in range(1, packed.shape[1]):
        code = (code << 8) | packed[:, byte]
    code >>= 8 * packed.shape[1] - k
    if k <= 20:
        keys = np.flatnonzero(np.bincount(code, minlength=1 << k)).astype(np.int64)
        lut = np.zeros(1 << k, dtype=np.int64)
        lut[keys] = np.arange(keys.size)
        inverse = lut[code]
    else:
        keys, inv = np.unique(code, return_inverse=True)
        inverse = np.asarray(inv, dtype=np.int64).reshape(-1)
    patterns = ((keys[:, None] >> (k - 1 - np.arange(k))) & 1).astype(bool)
    return patterns, inverse


def first_mode(coefficients: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(a_1, b_1) of coefficient arrays ``[a_1..a_N, b_1..b_N]`` of shape (..., 2N) [Pa]."""
    c = np.asarray(coefficients, dtype=np.float64)
    return c[..., 0], c[..., c.shape[-1] // 2]
