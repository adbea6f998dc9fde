"""Standard errors of a trial's mean and RMS force with correlated terms as such (U7).

The per-sample variance of a force splits (:class:`pipeline.physics.uncertainty.ForceVariance`)
into terms of three kinds:

- *white* (module noise): independent between samples, so the mean's variance is
  ``sum_t var_t / n^2``;
- *constant-parameter* (the quiet-window offset, slope, clock offset, loop widths): one error
  per trial, fully correlated in time, so a mean does not average it away: its standard error
  is the mean of the per-sample standard errors, ``mean_t se_t`` (the bound reached when the
  error keeps its sign; summing their variances as if independent would divide by sqrt(n));
- *slowly varying* (the unmodelled field, alignment): correlated over
  :data:`pipeline.physics.model_error.WINDOW_S`, so independent between n_b blocks of that
  length: ``mean_t var_t / n_b``.

For the RMS F_rms = sqrt(mean F^2), dF_rms = mean(F dF) / F_rms to first order, so the same
three kinds give ``sqrt(sum F^2 var) / (n F_rms)``, ``mean(|F| se) / F_rms`` and
``sqrt(mean(F^2 var) / n_b) / F_rms``. The three parts add in quadrature.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def summary_se(
    force: npt.ArrayLike,
    white_var: npt.ArrayLike,
    constant_var: npt.ArrayLike,
    slow_var: npt.ArrayLike,
    n_blocks: float,
) -> dict[str, float]:
    """``mean_n``, ``mean_se_n``, ``rms_n``, ``rms_se_n`` [N] over the finite samples (U7).

    Args:
        force: the force per sample (T,) [N].
        white_var, constant_var, slow_var: per-sample variance of each kind (T,) [N^2].
        n_blocks: independent blocks of the slowly varying terms (>= 1).
    """
    f = np.asarray(force, dtype=np.float64)
    vw, vc, vs = (np.asarray(x, dtype=np.float64) for x in (white_var, constant_var, slow_var))
    ok = np.isfinite(f) & np.isfinite(vw) & np.isfinite(vc) & np.isfinite(vs)
    n = int(ok.sum())
    nan = {"mean_n": math.nan, "mean_se_n": math.nan, "rms_n": math.nan, "rms_se_n": math.nan}
    if n == 0:
        return nan
    f, vw, vc, vs = f[ok], vw[ok], vc[ok], vs[ok]
    nb = max(float(n_blocks), 1.0)
    mean = float(f.mean())
    mean_se = math.sqrt(vw.sum() / n**2 + float(np.sqrt(vc).mean()) ** 2 + vs.mean() / nb)
    rms = float(np.sqrt(np.mean(f * f)))
    if rms > 0:
        rms_se = (
            math.sqrt(
                (f * f * vw).sum() / n**2
                + float(np.mean(np.abs(f) * np.sqrt(vc))) ** 2
                + float(np.mean(f * f * vs)) / nb
            )
            / rms
        )
    else:
        rms_se = math.sqrt(vw.mean() + vc.mean() + vs.mean())
    return {"mean_n": mean, "mean_se_n": mean_se, "rms_n": rms, "rms_se_n": rms_se}
