"""The example campaign's vehicle force truth, for the end-to-end tests.

``truth/<log>/vehicle.parquet`` is the simulated pressure integrated over the whole hull
surface (pipeline/sim/surface_truth.py, docs/synth.md "Truth"), not the strip model the
estimator shares with the rings' ``fy_n``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd


def vehicle_fy(raw: Path, log_stem: str, t_ns: npt.ArrayLike, column: str = "fy_n") -> np.ndarray:
    """The vehicle's sway force truth [N] interpolated at the stamps ``t_ns``."""
    df = pd.read_parquet(raw / "truth" / log_stem / "vehicle.parquet")
    t = np.asarray(t_ns)
    return np.asarray(np.interp(t, df["t_ns"].to_numpy(), df[column].to_numpy()), np.float64)
