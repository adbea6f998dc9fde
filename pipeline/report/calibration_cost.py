"""What a calibration's slope error costs in newtons on the trials it serves.

A module whose slope is off by the relative error ``eps`` (here: its drift since the previous
calibration, the part the day's data cannot tell from a true change) turns its dynamic pressure
``p`` into ``(1 + eps) p``: a pressure error ``eps p``. A pressure error between 0 and ``dp``
on the segment the ring stands for (R the ring's hull radius, l its segment length) pushes
with at most ``dp 2 R l``, reached when it covers one side (sway force
``l R int e(gamma) sin(gamma) d gamma``), so

    cost = |eps| * p_rms * 2 R l   [N]

is the scale of the force error one module's slope error can cause, with ``p_rms`` the RMS of
that module's dynamic pressure over the trials that use the calibration. It is an upper
estimate: one module carries only a share of the ring's Fourier fit. An offset error costs
0 N: each trial's quiet window zeroes it (docs/dynamic-forces.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline import layout
from pipeline.errors import StageError


def slope_cost_n(
    slope_error_rel: float, p_rms_pa: float, radius_m: float, segment_length_m: float
) -> float:
    """``|eps| p_rms 2 R l`` [N]: the bound on the force error of a slope error ``eps`` [-]."""
    return abs(slope_error_rel) * p_rms_pa * 2.0 * radius_m * segment_length_m


def typical_pressures(processed: Path, trials: Sequence[str]) -> dict[tuple[str, int], float]:
    """RMS dynamic pressure [Pa] of every (ring, module) over the valid samples of ``trials``
    (``PROCESSED/dynamic/<trial>.parquet``); trials without a dynamic table are skipped."""
    sums: dict[tuple[str, int], list[float]] = {}
    for trial in trials:
        path = layout.dynamic_table(processed, trial)
        if not path.is_file():
            continue
        try:
            d = pd.read_parquet(path, columns=["ring", "module", "dynamic_dp_pa", "valid"])
        except Exception as err:  # pyarrow raises several types for a bad file
            raise StageError(f"{path}: cannot read Parquet: {err}") from err
        x = d["dynamic_dp_pa"].to_numpy(dtype=np.float64)
        ok = d["valid"].to_numpy(dtype=bool) & np.isfinite(x)
        d = d.loc[ok].assign(sq=x[ok] ** 2)
        for (ring, module), g in d.groupby(["ring", "module"], sort=True):
            acc = sums.setdefault((str(ring), int(str(module))), [0.0, 0.0])
            acc[0] += float(g["sq"].sum())
            acc[1] += float(len(g))
    return {k: math.sqrt(s / n) for k, (s, n) in sums.items() if n > 0}


def drift_costs(
    drift: pd.DataFrame,
    pressures: dict[tuple[str, int], float],
    geometry: dict[str, tuple[float, float]],
) -> list[float]:
    """:func:`slope_cost_n` of each row of a drift table (``ring``, ``sensor``,
    ``slope_change_pct``) with ``geometry[ring] = (R, l)`` [m]; NaN where a number is missing."""
    out = []
    for ring, module, pct in zip(
        drift["ring"].astype(str), drift["sensor"], drift["slope_change_pct"], strict=True
    ):
        p = pressures.get((ring, int(module)), math.nan)
        r, seg = geometry.get(ring, (math.nan, math.nan))
        out.append(slope_cost_n(float(pct) / 100.0, p, r, seg))
    return out
