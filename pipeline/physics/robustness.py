"""Leave-one-sensor-out robustness of the ring force, predicted from the geometry alone.

When module j of a ring of K fails, the force comes from a reduced fit (S(23)) over the K-1
remaining modules with one mode fewer (Supp. Fig. 3: 6 modules and 3 modes -> 5 modules and
2 modes); generalised,

    M = min(max(N - 1, 1), floor((K - 1) / 2))                                        (R1)

modes, where N is the configured number of modes (the all-module fit uses
``fourier.modes_for(K, N)`` modes; N = 1 keeps one mode).

Notation. ``A`` is the all-module design matrix (:func:`pipeline.physics.fourier.design_matrix`)
over N modes, ``P = pinv(A_f)`` the all-module pseudo-inverse with its own ``N_f = modes_for(K,
N)`` modes (padded with zero rows to the N-mode layout), ``A_r`` the reduced design matrix
(kept rows, first M modes) and ``P_r = pinv(A_r)``. Let ``p`` be the b_1 row of P and ``p_r``
the b_1 row of P_r written over all K modules (zero at the removed one). Then, for readings dP:

    b_1,all = p . dP,      b_1,red = p_r . dP,      deviation = (p_r - p) . dP            (R2)

Noise gain. With independent module noise of standard deviation sigma [Pa], std(b_1,red) =
||p_r|| sigma: ||p_r|| [Pa of b_1 per Pa of module noise] is the noise gain; times pi R l it is
the force noise gain [N/Pa] (F_y = -pi R l b_1, main-text Eq. (14)).

Bias. Write dP = A c + r with c = P dP the all-module coefficients and r the all-module fit's
residual. Substituting into (R2):

    b_1,red - b_1,all = (p_r A - e_b1) . c  +  p_r . r                                   (R3)

using p . A c = e_b1 . c (c lies in the row space of A). The first term is the bias predicted
from the all-module coefficients, with the leak vector ``L = p_r A - e_b1`` over
``[a_1..a_N, b_1..b_N]``. Splitting A into the kept modes (A_r on the kept rows) and the modes
the reduced fit cannot represent (A_u), L . c = p_r,kept (A_r c_r + A_u c_u) - b_1; when A_r has
full column rank, p_r,kept A_r = e_b1 and this is exactly

    bias_b1 = p_r,kept . (A_u c_u)                                                        (R4)

what the unrepresented modes leak into b_1 through the reduced design matrix. The second
term of (R3) is what the reduced fit makes of the all-module residual (noise and modes above N);
only its part ``(I - A P) p_r`` survives, so its expected RMS is ``sigma ||(I - A P) p_r||``.

Absolute modules (``absolute=True``): every fit also has the a_0 column, last in the layout
``[a_1..a_N, b_1..b_N, a_0]`` (:func:`pipeline.physics.fourier.design_matrix`), so the leak
vectors have 2N + 1 entries, a_0 is always represented, and (R1) counts it:
M = min(max(N - 1, 1), floor((K - 2) / 2)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from pipeline.physics.fourier import design_matrix, modes_for, n_columns, pseudo_inverse

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


def reduced_modes(n_modules: int, n_modes: int, absolute: bool = False) -> int:
    """Modes M of the leave-one-out fit, (R1): min(max(N - 1, 1), floor((K - 1) / 2)).

    Absolute modules count a_0: floor((K - 2) / 2).
    """
    return min(max(n_modes - 1, 1), (n_modules - 1 - int(absolute)) // 2)


def _padded_pinv(
    gamma: FloatArray, alpha: float, modes: int, n_modes: int, absolute: bool = False
) -> tuple[FloatArray, int, float]:
    """pinv of the ``modes``-mode design matrix, rows laid out as the ``n_modes`` layout."""
    inv, rank, cond = pseudo_inverse(design_matrix(gamma, alpha, modes, absolute))
    out = np.zeros((n_columns(n_modes, absolute), gamma.size))
    out[:modes] = inv[:modes]
    out[n_modes : n_modes + modes] = inv[modes : 2 * modes]
    if absolute:
        out[-1] = inv[-1]
    return out, rank, cond


@dataclass(frozen=True)
class FullFit:
    """Geometry of the all-module fit of one ring.

    Attributes:
        n_modes: modes N_f fitted with all K modules (``modes_for(K, N)``).
        rank: rank of the all-module design matrix.
        condition: its effective condition number.
        pinv: all-module pseudo-inverse in the N-mode layout, shape (2N, K) [Pa/Pa].
        noise_gain_b1: ||p||, std of b_1 per Pa of module noise [-].
        noise_gain_a1: the same for a_1 [-].
    """

    n_modes: int
    rank: int
    condition: float
    pinv: FloatArray
    noise_gain_b1: float
    noise_gain_a1: float


@dataclass(frozen=True)
class Removal:
    """Geometry of the leave-one-out fit without one module.

    Attributes:
        removed: index of the removed module (0-based).
        gamma_rad: its azimuth [rad].
        n_modes: modes M of the reduced fit, (R1).
        rank: rank of the reduced design matrix A_r.
        condition: its effective condition number.
        b1_row: p_r, b_1 row of the reduced pseudo-inverse over all K modules (0 at the
            removed one), shape (K,) [-].
        a1_row: the same for a_1, shape (K,) [-].
        noise_gain_b1: ||p_r||, (R2) [Pa of b_1 per Pa of module noise].
        noise_gain_a1: the same for a_1 [-].
        b1_leak: L = p_r A - e_b1, (R3): predicted b_1 bias = L . c, shape (2N,) [-].
        a1_leak: the same for a_1, shape (2N,) [-].
        deviation_row: p_r - p, (R2): b_1 deviation = deviation_row . dP, shape (K,) [-].
        residual_gain_b1: ||(I - A P) p_r||: RMS of the b_1 deviation per Pa of white module
            noise that the all-module coefficients do not carry, (R3) [-].
    """

    removed: int
    gamma_rad: float
    n_modes: int
    rank: int
    condition: float
    b1_row: FloatArray
    a1_row: FloatArray
    noise_gain_b1: float
    noise_gain_a1: float
    b1_leak: FloatArray
    a1_leak: FloatArray
    deviation_row: FloatArray
    residual_gain_b1: float


def full_fit(gamma: npt.ArrayLike, alpha: float, n_modes: int, absolute: bool = False) -> FullFit:
    """Geometry of the all-module fit: pseudo-inverse rows and noise gains (S(23)).

    Args:
        gamma: module azimuths gamma_k [rad], shape (K,).
        alpha: port separation [rad].
        n_modes: configured number of modes N.
        absolute: one-port modules (the a_0 column counts).
    """
    g = np.asarray(gamma, dtype=np.float64)
    nf = modes_for(g.size, n_modes, absolute)
    if nf < 1:
        raise ValueError(f"{g.size} modules cannot fit a single mode")
    pinv, rank, cond = _padded_pinv(g, alpha, nf, n_modes, absolute)
    return FullFit(
        nf,
        rank,
        cond,
        pinv,
        float(np.linalg.norm(pinv[n_modes])),
        float(np.linalg.norm(pinv[0])),
    )


def removal(
    gamma: npt.ArrayLike, alpha: float, n_modes: int, removed: int, absolute: bool = False
) -> Removal:
    """Noise gain and bias leak of the fit without module ``removed``, (R1)-(R4).

    Args:
        gamma: module azimuths gamma_k [rad], shape (K,).
        alpha: port separation [rad].
        n_modes: configured number of modes N of the all-module fit.
        removed: index of the removed module (0-based).
        absolute: one-port modules (the a_0 column counts).
    """
    g = np.asarray(gamma, dtype=np.float64)
    k = g.size
    if not 0 <= removed < k:
        raise ValueError(f"removed module index {removed} outside 0..{k - 1}")
    m = reduced_modes(k, n_modes, absolute)
    if m < 1:
        raise ValueError(f"{k - 1} remaining modules cannot fit a single mode")
    full = full_fit(g, alpha, n_modes, absolute)
    kept = np.delete(np.arange(k), removed)
    inv_r, rank, cond = _padded_pinv(g[kept], alpha, m, n_modes, absolute)
    width = n_columns(n_modes, absolute)
    rows = np.zeros((width, k))
    rows[:, kept] = inv_r  # P_r over all K modules, N-mode layout
    a_full = design_matrix(g, alpha, n_modes, absolute)
    # S(23) reduced: leak of the all-module coefficients into the reduced estimate, (R3)
    leak = rows @ a_full - np.eye(width)
    projector = np.eye(k) - a_full @ full.pinv  # onto the all-module residual space
    b1, a1 = n_modes, 0
    return Removal(
        removed=removed,
        gamma_rad=float(g[removed]),
        n_modes=m,
        rank=rank,
        condition=cond,
        b1_row=rows[b1],
        a1_row=rows[a1],
        noise_gain_b1=float(np.linalg.norm(rows[b1])),
        noise_gain_a1=float(np.linalg.norm(rows[a1])),
        b1_leak=leak[b1],
        a1_leak=leak[a1],
        deviation_row=rows[b1] - full.pinv[b1],
        residual_gain_b1=float(np.linalg.norm(projector @ rows[b1])),
    )


def removals(
    gamma: npt.ArrayLike, alpha: float, n_modes: int, absolute: bool = False
) -> tuple[Removal, ...]:
    """:func:`removal` for every module of the ring, in module order."""
    g = np.asarray(gamma, dtype=np.float64)
    return tuple(removal(g, alpha, n_modes, j, absolute) for j in range(g.size))


def unrepresented_leak(
    gamma: npt.ArrayLike,
    alpha: float,
    n_modes: int,
    removed: int,
    coefficients: npt.ArrayLike,
    absolute: bool = False,
) -> FloatArray:
    """Bias of b_1 in the form (R4): p_r,kept . (A_u c_u) [Pa], shape (...,).

    Only the modes above M (those the reduced fit cannot represent) enter; equal to
    :func:`predicted_bias` when the reduced design matrix has full column rank.

    Args:
        gamma: module azimuths [rad], shape (K,).
        alpha: port separation [rad].
        n_modes: configured modes N.
        removed: removed module (0-based).
        coefficients: all-module coefficients ``[a_1..a_N, b_1..b_N]`` [Pa], shape (..., 2N)
            (a_0, always represented, may follow for absolute modules: it does not enter).
        absolute: one-port modules (the a_0 column counts).
    """
    g = np.asarray(gamma, dtype=np.float64)
    c = np.asarray(coefficients, dtype=np.float64)
    m = reduced_modes(g.size, n_modes, absolute)
    kept = np.delete(np.arange(g.size), removed)
    inv_r, _, _ = pseudo_inverse(design_matrix(g[kept], alpha, m, absolute))
    a = design_matrix(g[kept], alpha, n_modes, absolute)
    unrep = np.r_[np.arange(m, n_modes), np.arange(n_modes + m, 2 * n_modes)]
    dp_unrep = c[..., unrep] @ a[:, unrep].T  # A_u c_u on the kept modules
    out: FloatArray = dp_unrep @ inv_r[m]  # b_1 row of P_r
    return out


def predicted_bias(rem: Removal, coefficients: npt.ArrayLike) -> FloatArray:
    """Predicted b_1 bias L . c of the fit without ``rem.removed``, (R3) [Pa], shape (...,).

    Args:
        rem: the removal's geometry.
        coefficients: all-module coefficients ``[a_1..a_N, b_1..b_N]`` [Pa], shape (..., 2N),
            with a_0 appended (2N + 1) for absolute modules, as ``rem.b1_leak``.
    """
    out: FloatArray = np.asarray(coefficients, dtype=np.float64) @ rem.b1_leak
    return out


def force_gain(radius_m: float, segment_length_m: float) -> float:
    """|dF_y / db_1| = pi R l [N/Pa] (F_y = -pi R l b_1, main-text Eq. (14))."""
    return math.pi * radius_m * segment_length_m


def residual_noise(
    dp: npt.ArrayLike,
    coefficients: npt.ArrayLike,
    gamma: npt.ArrayLike,
    alpha: float,
    rank: int,
    absolute: bool = False,
) -> float:
    """Module noise sigma [Pa] estimated from the all-module fit's residuals.

    sigma^2 = mean_t ||dP_t - A c_t||^2 / (K - rank): unbiased for white noise when the field
    has no modes above N; modes above N inflate it (an upper bound). NaN when K <= rank
    (no residual degrees of freedom) or no sample is finite.

    Args:
        dp: readings of all K modules, shape (T, K) [Pa].
        coefficients: all-module coefficients, shape (T, 2N) [Pa] (T, 2N + 1 with a_0 last for
            absolute modules).
        gamma: module azimuths [rad], shape (K,).
        alpha: port separation [rad].
        rank: rank of the all-module design matrix.
        absolute: one-port modules reading P(gamma_k).
    """
    x = np.asarray(dp, dtype=np.float64)
    c = np.asarray(coefficients, dtype=np.float64)
    dof = x.shape[-1] - rank
    resid = x - c @ design_matrix(gamma, alpha, c.shape[-1] // 2, absolute).T
    ok = np.all(np.isfinite(resid), axis=-1)
    if dof <= 0 or not ok.any():
        return float("nan")
    return float(np.sqrt(np.mean(np.sum(resid[ok] ** 2, axis=-1)) / dof))
