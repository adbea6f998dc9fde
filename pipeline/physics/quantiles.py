"""Quantiles of Student's t and Fisher's F and the normal CDF, from ``scipy.special``.

The same special functions ``scipy.stats`` evaluates for ``t.ppf``, ``f.ppf`` and
``norm.cdf`` (``stdtrit``, ``fdtri``, ``ndtr``), without importing ``scipy.stats``, which
costs a stage about 1.3 s (``scipy.special`` 0.3 s, imported at the first call). Tests
check them against scipy.stats.
"""

from __future__ import annotations


def t_ppf(p: float, df: float) -> float:
    """The p-quantile of Student's t with ``df`` degrees of freedom."""
    from scipy import special

    return float(special.stdtrit(df, p))


def f_ppf(p: float, dfn: float, dfd: float) -> float:
    """The p-quantile of Fisher's F with (``dfn``, ``dfd``) degrees of freedom."""
    from scipy import special

    return float(special.fdtri(dfn, dfd, p))


def norm_cdf(x: float) -> float:
    """The standard normal CDF at ``x``."""
    from scipy import special

    return float(special.ndtr(x))
