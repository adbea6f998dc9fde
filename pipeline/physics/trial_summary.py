"""Standard errors of a trial's mean and RMS force with correlated terms as such (U7).

The per-sample variance of a force splits (:class:`pipeline.physics.uncertainty.ForceVariance`)
into terms of three kinds:

- *white* (module noise): independent between samples, so the mean's variance is
  ``sum_t var_t / n^2``;
- *constant-parameter* (the quiet-window offset, slope, clock offset, loop widths): one error
  per trial, fully correlated in time, given as signed sensitivities S[t, p] (the force error
  is ``S @ c`` with c ~ N(0, I) drawn once per trial,
  :func:`pipeline.physics.uncertainty.constant_sensitivities`): the mean's error is
  ``sum_p c_p mean_t S[t, p]``, so its variance is ``sum_p (mean_t S[t, p])^2`` (U7'). Before,
  the mean of the per-sample SEs, ``mean_t se_t``, was used: the bound reached only when
  every part keeps one sign all trial; a slope error times a pressure that swings with the
  wave, or a clock error times a static-pressure rate that does, averages out of the mean;
- *slowly varying* (the unmodelled field, alignment): correlated over
  :data:`pipeline.physics.model_error.WINDOW_S`, so independent between n_b blocks of that
  length: ``mean_t var_t / n_b``.

For the RMS F_rms = sqrt(mean F^2), dF_rms = mean(F dF) / F_rms to first order, so the same
three kinds give ``sqrt(sum F^2 var) / (n F_rms)``,
``sqrt(sum_p (mean_t F S[t, p])^2) / F_rms`` and ``sqrt(mean(F^2 var) / n_b) / F_rms``. The
three parts add in quadrature (docs/dynamic-forces.md 2.2, U7 and U7'). A constant error that
keeps its sign while F changes its sign leaves mean(F dF) small and the second order
matters (U7''): F_rms'^2 = F_rms^2 + 2 mean(F e) + mean(e^2), so the RMS also carries the bias
``mean(e^2) / (2 F_rms)`` (e^2 of every kind: ``tr Q + mean var_white + mean var_slow``, with
``Q_pq = mean_t S_p S_q``) and the spread of the quadratic form c^T Q c / (2 F_rms), variance
``2 tr(Q^2) / (4 F_rms^2)``; both enter the RMS's SE as its root mean square error.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def summary_se(
    force: npt.ArrayLike,
    white_var: npt.ArrayLike,
    constant_sens: npt.ArrayLike,
    slow_var: npt.ArrayLike,
    n_blocks: float,
) -> dict[str, float]:
    """``mean_n``, ``mean_se_n``, ``rms_n``, ``rms_se_n`` [N] over the finite samples (U7,
    U7').

    Args:
        force: the force per sample (T,) [N].
        white_var, slow_var: per-sample variance of the white and slowly varying kinds (T,)
            [N^2].
        constant_sens: signed sensitivities of the constant parameters (T, P) [N per unit
            draw]; (T,) is one parameter.
        n_blocks: independent blocks of the slowly varying terms (>= 1).
    """
    f = np.asarray(force, dtype=np.float64)
    vw, vs = (np.asarray(x, dtype=np.float64) for x in (white_var, slow_var))
    sc = np.asarray(constant_sens, dtype=np.float64)
    sc = sc[:, None] if sc.ndim == 1 else sc
    ok = np.isfinite(f) & np.isfinite(vw) & np.isfinite(vs) & np.isfinite(sc).all(axis=1)
    n = int(ok.sum())
    nan = {"mean_n": math.nan, "mean_se_n": math.nan, "rms_n": math.nan, "rms_se_n": math.nan}
    if n == 0:
        return nan
    f, vw, vs, sc = f[ok], vw[ok], vs[ok], sc[ok]
    nb = max(float(n_blocks), 1.0)
    mean = float(f.mean())
    const_mean = float(np.sum(sc.mean(axis=0) ** 2))
    mean_se = math.sqrt(vw.sum() / n**2 + const_mean + vs.mean() / nb)
    rms = float(np.sqrt(np.mean(f * f)))
    if rms > 0:
        const_rms = float(np.sum((f[:, None] * sc).mean(axis=0) ** 2))
        q = sc.T @ sc / n  # Q_pq = mean_t S_p S_q: the second-order part (U7'')
        bias = (float(np.trace(q)) + float(vw.mean()) + float(vs.mean())) / 2.0
        second = float(np.sum(q * q)) / 2.0 + bias**2
        rms_se = (
            math.sqrt(
                (f * f * vw).sum() / n**2 + const_rms + float(np.mean(f * f * vs)) / nb + second
            )
            / rms
        )
    else:
        rms_se = math.sqrt(vw.mean() + float(np.sum(sc * sc, axis=1).mean()) + vs.mean())
    return {"mean_n": mean, "mean_se_n": mean_se, "rms_n": rms, "rms_se_n": rms_se}
