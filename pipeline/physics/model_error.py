"""The unmodelled field's variance from a ring's fit residuals, or from a prior (U6).

The per-sample Fourier fit (S(23), :mod:`pipeline.physics.fourier`) represents the first N
modes; the field's higher modes alias into the fitted coefficients and so into the force.
Taken as independent between modules with variance sigma_m^2(t) per module, they add
``sigma_m^2(t) sum_k w_k(t)^2`` to the force variance (:mod:`pipeline.physics.uncertainty`).

**From the data.** Where a sample has more valid modules than the fit's rank p, the residual
sum of squares over its K - p degrees of freedom estimates, in expectation, the noise variance
plus the unmodelled variance the residual space can see (the classical lack-of-fit estimate):

    s^2(t) = sum_k r_k(t)^2 / (K - p),   sigma_m^2(t) = max(<s^2>_t - <s^2>_quiet, 0) / v^2  (M1)

with <.>_t a moving mean over :data:`WINDOW_S` (the residual of one sample has few degrees
of freedom), <s^2>_quiet its quiet-window value (noise alone; the noise term already carries
it) and v the *visibility* of the next modes in the residual space,
``v = ||P D|| / ||D||`` (P = I - A A^+ the residual projector of the ring's design A, D the
design columns of modes N + 1 .. N + :data:`NEXT_MODES`): a ring whose differential modules
share their ports (six modules at 60 degrees with alpha = 60 degrees) has the all-ones vector
as its only residual direction, orthogonal to every mode (v = 0): its residuals see sensor
faults, never an unmodelled field.

**From a prior** where the residuals cannot see the field (no redundancy, or
v < :data:`MIN_VISIBILITY`): ``sigma_m(t) = f rms_k (dP_dyn,k(t) - a_0(t))`` with the
fraction f of ``pipeline/data/model_error.toml`` (with its source there), a fraction of the
field's *non-mean* rms, as the source's content figures are. A differential module reads no
a_0; an absolute ring's modules all read it (the incident wave's own pressure, 230-290 Pa rms
on the absolute example campaign, docs/synth.md), and it carries no force and no higher
mode, so the fit's a_0 is taken out of the scale (M2; before, the prior scaled it too).

Units: pressures [Pa], variances [Pa^2].
"""

from __future__ import annotations

import tomllib
from importlib import resources

import numpy as np
import numpy.typing as npt

from pipeline.physics.fourier import design_matrix

FloatArray = npt.NDArray[np.float64]

#: moving-mean window of the residual variance (M1) [s]: a few periods of the wave forces'
#: harmonics (0.3-1.8 Hz), so it follows the disturbance's envelope, not each sample
WINDOW_S = 2.0
#: modes beyond the fitted ones whose visibility counts
NEXT_MODES = 3
#: below this visibility the residuals do not estimate the field: the prior is used
MIN_VISIBILITY = 0.3


def prior_fraction() -> float:
    """The prior fraction f of ``pipeline/data/model_error.toml``."""
    text = resources.files("pipeline").joinpath("data/model_error.toml").read_text("utf-8")
    return float(tomllib.loads(text)["prior"]["fraction"])


def visibility(gamma: npt.ArrayLike, alpha: float, n_modes: int, absolute: bool = False) -> float:
    """v = ||P D||_F / ||D||_F of modes n_modes + 1 .. n_modes + NEXT_MODES (M1)."""
    g = np.asarray(gamma, dtype=np.float64)
    if n_modes <= 0:
        return 0.0
    a = design_matrix(g, alpha, n_modes, absolute)
    p = np.eye(g.size) - a @ np.linalg.pinv(a)
    m = n_modes + NEXT_MODES
    big = design_matrix(g, alpha, m, absolute)
    d = np.hstack([big[:, n_modes:m], big[:, m + n_modes : 2 * m]])
    den = float(np.linalg.norm(d))
    return float(np.linalg.norm(p @ d)) / den if den > 0 else 0.0


def moving_mean(x: FloatArray, n: int) -> FloatArray:
    """Centred moving mean over ``n`` samples of the finite values (NaN where none)."""
    ok = np.isfinite(x)
    k = np.ones(max(n, 1))
    s = np.convolve(np.where(ok, x, 0.0), k, mode="same")
    c = np.convolve(ok.astype(np.float64), k, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(c > 0, s / c, np.nan)
    return np.asarray(out, dtype=np.float64)


def model_variance(
    residual: FloatArray,
    dof: npt.ArrayLike,
    in_quiet: npt.ArrayLike,
    dyn: FloatArray,
    window_n: int,
    vis: float,
    fraction: float,
    a0: FloatArray | None = None,
) -> tuple[FloatArray, str]:
    """sigma_m^2(t) per sample (T,) [Pa^2] (M1) and its source, ``residuals`` or ``prior``.

    Args:
        residual: fit residuals (T, K) [Pa], NaN where the module is not used.
        dof: K - p per sample (T,) (0: no redundancy).
        in_quiet: the quiet-window samples (T,).
        dyn: the dynamic pressures (T, K) [Pa] (the prior's scale), NaN where invalid.
        window_n: samples of the moving mean.
        vis: :func:`visibility` of the ring's design.
        fraction: the prior's f.
        a0: the fit's a_0 per sample (T,) [Pa] of an absolute ring, taken out of the prior's
            scale (M2); NaN where not fitted (the valid modules' mean is taken out there);
            None for a differential ring.
    """
    d = np.asarray(dof, dtype=np.float64)
    q = np.asarray(in_quiet, dtype=bool)
    if vis >= MIN_VISIBILITY and (d > 0).any():
        with np.errstate(invalid="ignore", divide="ignore"):
            s2 = np.where(d > 0, np.nansum(residual**2, axis=1) / d, np.nan)
        quiet = s2[q & np.isfinite(s2)]
        noise = float(np.mean(quiet)) if quiet.size else 0.0
        est = np.maximum(moving_mean(s2, window_n) - noise, 0.0) / vis**2
        if np.isfinite(est).any():
            return np.asarray(np.where(np.isfinite(est), est, 0.0), dtype=np.float64), "residuals"
    ok = np.isfinite(dyn)
    n_ok = ok.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        if a0 is not None:
            mean = np.where(ok, dyn, 0.0).sum(axis=1) / n_ok
            dyn = dyn - np.where(np.isfinite(a0), a0, mean)[:, None]
        ms = np.where(n_ok > 0, np.where(ok, dyn * dyn, 0.0).sum(axis=1) / n_ok, np.nan)
    ms = moving_mean(ms, window_n)
    return np.asarray(np.nan_to_num(fraction**2 * ms), dtype=np.float64), "prior"
