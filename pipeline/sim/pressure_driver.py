"""A pressure driver in front of the ADC: module readings published in pascals (float32).

The ``float32-pa`` ring format of ``llpipe synth`` (docs/synth.md): many lateral-line drivers
publish pressures rather than ADC codes, converting with the sensor family's nominal
sensitivity instead of each module's own calibration. The same simulated counts (same physics,
noise, quantisation and failures) are converted as such a driver would:

    P_reported = (counts - 2**(bits - 1)) / S_nominal                                    [Pa]

with S_nominal the mean slope of Supp. Table 2 [counts/Pa]. Each module's reading is then
``gain (dP + h) + offset`` in pascals, with gain = slope / S_nominal [Pa/Pa] and offset =
(offset_counts - 2**(bits - 1)) / S_nominal [Pa]: the gain and offset the calibration recovers.
A module without a value is NaN (the message has no validity flag); a module stuck at a rail
reports a constant pressure (ingest sees it as stuck).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline.sim.sensors import TABLE2_SLOPES

FloatArray = npt.NDArray[np.float64]

#: nominal sensitivity of the driver: the mean slope of Supp. Table 2 [counts/Pa]
NOMINAL_COUNTS_PER_PA = float(np.mean(TABLE2_SLOPES))
#: ring formats of ``llpipe synth --ring-format``
RING_FORMATS = ("counts", "float32-pa")


def mid_code(adc_bits: int) -> float:
    """The ADC's mid-scale code 2**(bits - 1), the driver's zero [counts]."""
    return float(2 ** (adc_bits - 1))


def reported_pa(counts: npt.ArrayLike, adc_bits: int) -> FloatArray:
    """The driver's pressure [Pa] for ADC codes (NaN stays NaN), rounded to float32."""
    c = np.asarray(counts, dtype=np.float64)
    pa = (c - mid_code(adc_bits)) / NOMINAL_COUNTS_PER_PA
    return np.asarray(pa.astype(np.float32), dtype=np.float64)


def sensor_truth_pa(sensor: dict[str, Any], adc_bits: int) -> dict[str, Any]:
    """A truth ``sensors`` record with the driver's gain and offset added (``unit = "Pa"``,
    ``slope_pa_per_pa`` [Pa/Pa], ``calibration_offset_pa`` [Pa], the zero a calibration fit
    absorbs, as ``calibration_offset_counts`` is in counts)."""
    mid = mid_code(adc_bits)
    return sensor | {
        "unit": "Pa",
        "slope_pa_per_pa": sensor["slope_counts_per_pa"] / NOMINAL_COUNTS_PER_PA,
        "calibration_offset_pa": (sensor["calibration_offset_counts"] - mid)
        / NOMINAL_COUNTS_PER_PA,
    }
