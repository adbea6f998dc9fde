"""Accuracy measures shared by the tests and the accuracy checks."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def nrmse(
    estimate: npt.ArrayLike, reference: npt.ArrayLike, mask: npt.ArrayLike | None = None
) -> float:
    """Normalised RMS error RMS(estimate - reference) / RMS(reference) [-].

    Over the samples selected by ``mask`` (all if None) where both are finite; NaN when no
    sample is left or the reference is identically zero.
    """
    e = np.asarray(estimate, dtype=np.float64)
    t = np.asarray(reference, dtype=np.float64)
    sel = np.isfinite(e) & np.isfinite(t)
    if mask is not None:
        sel &= np.asarray(mask, dtype=bool)
    if not sel.any():
        return float("nan")
    denom = float(np.sqrt(np.mean(t[sel] ** 2)))
    if denom == 0:
        return float("nan")
    return float(np.sqrt(np.mean((e[sel] - t[sel]) ** 2)) / denom)
