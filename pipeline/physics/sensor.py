"""Sensor electronics: the linear ADC model, its clamp and its failure codes (docs/conventions.md).

    counts = offset + slope dP,      dP = (counts - offset) / slope

with slope [counts/Pa] and offset [counts]. Healthy outputs are clamped by the electronics to
5 % .. 95 % of the ADC span; the ADC's minimum (0) or maximum (2**bits - 1) code means a failed
sensor; a module that does not answer gives no value (NaN here) for that sample.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from pipeline.config import Ring

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

CLAMP_LOW = 0.05
CLAMP_HIGH = 0.95


def counts_from_dp(dp: npt.ArrayLike, slope: npt.ArrayLike, offset: npt.ArrayLike) -> FloatArray:
    """Ideal (unquantised, unclamped) ADC reading [counts] of a pressure difference [Pa]."""
    return np.asarray(offset, dtype=np.float64) + np.asarray(slope, dtype=np.float64) * np.asarray(
        dp, dtype=np.float64
    )


def dp_from_counts(
    counts: npt.ArrayLike, slope: npt.ArrayLike, offset: npt.ArrayLike
) -> FloatArray:
    """Calibrated pressure difference dP = (counts - offset) / slope [Pa]."""
    return (
        np.asarray(counts, dtype=np.float64) - np.asarray(offset, dtype=np.float64)
    ) / np.asarray(slope, dtype=np.float64)


def clamp_limits(adc_bits: int) -> tuple[float, float]:
    """The electronics' clamp [counts]: 5 % and 95 % of the ADC span."""
    top = float(2**adc_bits - 1)
    return CLAMP_LOW * top, CLAMP_HIGH * top


def quantise(counts: npt.ArrayLike, adc_bits: int) -> FloatArray:
    """Clamp to 5-95 % of the span and round to integer codes, as the healthy electronics do."""
    lo, hi = clamp_limits(adc_bits)
    c = np.clip(np.asarray(counts, dtype=np.float64), lo, hi)
    return np.asarray(np.round(c), dtype=np.float64)


def at_rail(counts: npt.ArrayLike, adc_bits: int) -> BoolArray:
    """True where a reading is the ADC's minimum or maximum code (a failed sensor)."""
    c = np.asarray(counts, dtype=np.float64)
    return np.asarray((c <= 0) | (c >= 2**adc_bits - 1), dtype=bool)


def ring_rails(values: npt.ArrayLike, ring: Ring) -> BoolArray:
    """:func:`at_rail` with the ring's own ADC bits for a ring logged in counts; never for a ring
    logged in a pressure unit, whose failures are missing values and stuck readings
    (docs/manifest.md). NaN is never a rail."""
    if not ring.in_counts:
        return np.zeros(np.shape(values), dtype=bool)
    return at_rail(values, ring.adc_bits)


def silent(counts: npt.ArrayLike) -> BoolArray:
    """True where a module gave no value (NaN)."""
    out: BoolArray = ~np.isfinite(np.asarray(counts, dtype=np.float64))
    return out
