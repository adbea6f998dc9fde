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
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass
class SummarySums:
    """The sums :func:`summary_se` is made of, over the finite samples seen so far: additive,
    so a trial read in parts (``forces`` in chunks) gives the same summary, up to the order
    of the floating-point additions."""

    n: int = 0
    f: float = 0.0  # sum F
    vw: float = 0.0  # sum var_white
    se_c: float = 0.0  # sum se_constant
    vc: float = 0.0  # sum var_constant
    vs: float = 0.0  # sum var_slow
    ff: float = 0.0  # sum F^2
    ff_vw: float = 0.0  # sum F^2 var_white
    absf_se_c: float = 0.0  # sum |F| se_constant
    ff_vs: float = 0.0  # sum F^2 var_slow

    def add(
        self,
        force: npt.ArrayLike,
        white_var: npt.ArrayLike,
        constant_var: npt.ArrayLike,
        slow_var: npt.ArrayLike,
    ) -> None:
        """Add samples (arguments as :func:`summary_se`'s)."""
        f = np.asarray(force, dtype=np.float64)
        vw, vc, vs = (np.asarray(x, dtype=np.float64) for x in (white_var, constant_var, slow_var))
        ok = np.isfinite(f) & np.isfinite(vw) & np.isfinite(vc) & np.isfinite(vs)
        f, vw, vc, vs = f[ok], vw[ok], vc[ok], vs[ok]
        sc, ff = np.sqrt(vc), f * f
        self.n += int(f.size)
        self.f += float(f.sum())
        self.vw += float(vw.sum())
        self.se_c += float(sc.sum())
        self.vc += float(vc.sum())
        self.vs += float(vs.sum())
        self.ff += float(ff.sum())
        self.ff_vw += float((ff * vw).sum())
        self.absf_se_c += float((np.abs(f) * sc).sum())
        self.ff_vs += float((ff * vs).sum())

    def result(self, n_blocks: float) -> dict[str, float]:
        """``mean_n``, ``mean_se_n``, ``rms_n``, ``rms_se_n`` [N] (U7; NaN without samples)."""
        n = self.n
        if n == 0:
            return {
                "mean_n": math.nan,
                "mean_se_n": math.nan,
                "rms_n": math.nan,
                "rms_se_n": math.nan,
            }
        nb = max(float(n_blocks), 1.0)
        mean = self.f / n
        mean_se = math.sqrt(self.vw / n**2 + (self.se_c / n) ** 2 + self.vs / n / nb)
        rms = math.sqrt(self.ff / n)
        if rms > 0:
            rms_se = (
                math.sqrt(self.ff_vw / n**2 + (self.absf_se_c / n) ** 2 + self.ff_vs / n / nb) / rms
            )
        else:
            rms_se = math.sqrt(self.vw / n + self.vc / n + self.vs / n)
        return {"mean_n": mean, "mean_se_n": mean_se, "rms_n": rms, "rms_se_n": rms_se}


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
    sums = SummarySums()
    sums.add(force, white_var, constant_var, slow_var)
    return sums.result(n_blocks)
