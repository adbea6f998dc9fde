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

The unmodelled field (U6) is not independent between blocks for the RMS (U7'''): an aliased
mode of the flow that drives F follows F all trial, so its error e_t has a part coherent with
F that mean(F e) does not average down. Its sign and size are unknown, so it is stated as a
prior at its bound: of all errors with the per-sample variance v_t of the model term, the one
that moves the RMS most to first order is e_t = z sqrt(v_t) sign(F_t), z ~ N(0, 1) once per
trial (Cauchy-Schwarz on mean(F e)), a field error in phase with the force. That is one more
constant parameter, of sensitivity sqrt(v_t) sign(F_t): its RMS part is
``(mean_t |F| sqrt(v))^2 / F_rms^2`` (at most ``mean_t v``), and the model term leaves the
blocks' ``ff_vs`` (``coherent_var`` of :meth:`SummarySums.add`). The mean is left as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


_NAN = {"mean_n": math.nan, "mean_se_n": math.nan, "rms_n": math.nan, "rms_se_n": math.nan}


@dataclass
class SummarySums:
    """The sums :func:`summary_se` is made of, over the finite samples seen so far: additive,
    so a trial read in parts (``forces`` in chunks) gives the same summary, up to the order
    of the floating-point additions. The constant parameters' sums are sized by the first
    part's P and every later part must have the same P."""

    n: int = 0
    f: float = 0.0  # sum F
    vw: float = 0.0  # sum var_white
    vs: float = 0.0  # sum var_slow
    ff: float = 0.0  # sum F^2
    ff_vw: float = 0.0  # sum F^2 var_white
    ff_vs: float = 0.0  # sum F^2 var_slow
    ss: float = 0.0  # sum_t sum_p S[t, p]^2
    s: FloatArray = field(default_factory=lambda: np.zeros(0))  # sum_t S[t, :] (P,)
    fs: FloatArray = field(default_factory=lambda: np.zeros(0))  # sum_t F S[t, :] (P,)
    q: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))  # sum_t S S^T (P, P)
    fc: float = 0.0  # sum |F| sqrt(var_coherent) (U7''')
    ff_vc: float = 0.0  # sum F^2 var_coherent

    def add(
        self,
        force: npt.ArrayLike,
        white_var: npt.ArrayLike,
        constant_sens: npt.ArrayLike,
        slow_var: npt.ArrayLike,
        coherent_var: npt.ArrayLike | None = None,
    ) -> None:
        """Add samples (arguments as :func:`summary_se`'s)."""
        f = np.asarray(force, dtype=np.float64)
        vw, vs = (np.asarray(x, dtype=np.float64) for x in (white_var, slow_var))
        vc = np.zeros(f.shape) if coherent_var is None else np.asarray(coherent_var, np.float64)
        sc = np.asarray(constant_sens, dtype=np.float64)
        sc = sc[:, None] if sc.ndim == 1 else sc
        ok = np.isfinite(f) & np.isfinite(vw) & np.isfinite(vs) & np.isfinite(sc).all(axis=1)
        ok &= np.isfinite(vc)
        f, vw, vs, vc, sc = f[ok], vw[ok], vs[ok], vc[ok], sc[ok]
        if self.s.size == 0 and self.n == 0:
            p = sc.shape[1]
            self.s, self.fs, self.q = np.zeros(p), np.zeros(p), np.zeros((p, p))
        if sc.shape[1] != self.s.size:
            raise ValueError(f"{sc.shape[1]} constant parameters, the sums hold {self.s.size}")
        ff = f * f
        self.n += int(f.size)
        self.f += float(f.sum())
        self.vw += float(vw.sum())
        self.vs += float(vs.sum())
        self.ff += float(ff.sum())
        self.ff_vw += float((ff * vw).sum())
        self.ff_vs += float((ff * vs).sum())
        self.fc += float((np.abs(f) * np.sqrt(vc)).sum())
        self.ff_vc += float((ff * vc).sum())
        self.ss += float(np.sum(sc * sc))
        self.s = self.s + sc.sum(axis=0)
        self.fs = self.fs + f @ sc
        self.q = self.q + sc.T @ sc

    def result(self, n_blocks: float) -> dict[str, float]:
        """``mean_n``, ``mean_se_n``, ``rms_n``, ``rms_se_n`` [N] (U7, U7', U7'', U7'''; NaN
        without samples)."""
        n = self.n
        if n == 0:
            return dict(_NAN)
        nb = max(float(n_blocks), 1.0)
        mean = self.f / n
        const_mean = float(np.sum((self.s / n) ** 2))
        mean_se = math.sqrt(self.vw / n**2 + const_mean + self.vs / n / nb)
        rms = math.sqrt(self.ff / n)
        if rms > 0:
            const_rms = float(np.sum((self.fs / n) ** 2)) + (self.fc / n) ** 2  # (U7''')
            blocks = (self.ff_vs - self.ff_vc) / n / nb  # the slow kind but its coherent part
            q = self.q / n  # Q_pq = mean_t S_p S_q: the second-order part (U7'')
            bias = (float(np.trace(q)) + self.vw / n + self.vs / n) / 2.0
            second = float(np.sum(q * q)) / 2.0 + bias**2
            rms_se = math.sqrt(self.ff_vw / n**2 + const_rms + blocks + second) / rms
        else:
            rms_se = math.sqrt(self.vw / n + self.ss / n + self.vs / n)
        return {"mean_n": mean, "mean_se_n": mean_se, "rms_n": rms, "rms_se_n": rms_se}


def summary_se(
    force: npt.ArrayLike,
    white_var: npt.ArrayLike,
    constant_sens: npt.ArrayLike,
    slow_var: npt.ArrayLike,
    n_blocks: float,
    coherent_var: npt.ArrayLike | None = None,
) -> dict[str, float]:
    """``mean_n``, ``mean_se_n``, ``rms_n``, ``rms_se_n`` [N] over the finite samples (U7,
    U7', U7'', U7''').

    Args:
        force: the force per sample (T,) [N].
        white_var, slow_var: per-sample variance of the white and slowly varying kinds (T,)
            [N^2].
        constant_sens: signed sensitivities of the constant parameters (T, P) [N per unit
            draw]; (T,) is one parameter.
        n_blocks: independent blocks of the slowly varying terms (>= 1).
        coherent_var: the part of ``slow_var`` whose error may follow F all trial (T,) [N^2]
            (the unmodelled field, U7'''; None: no part), for the RMS taken at its bound in
            phase with F instead of independent between blocks.
    """
    sums = SummarySums()
    sums.add(force, white_var, constant_sens, slow_var, coherent_var)
    return sums.result(n_blocks)
