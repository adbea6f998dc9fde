"""Fixtures for the stage tests: a campaign manifest and dynamic tables from known fields."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd
import pytest

from pipeline.physics.fourier import port_differences

#: The source's ring: six modules at odd multiples of 30 degrees, ports 60 degrees apart.
SOURCE_GAMMA = tuple(math.radians(d) for d in (30, 90, 150, 210, 270, 330))
SOURCE_ALPHA = math.radians(60.0)

CAMPAIGN = """\
name = "robustness-test"

[vehicle]
radius_m = 0.1
length_m = 1.12

[[vehicle.rings]]
name = "ring1"
segment_length_m = 0.56
port_separation_rad = {alpha!r}
module_angles_rad = {gamma}

[[vehicle.rings]]
name = "ring2"
segment_length_m = 0.56
port_separation_rad = {alpha!r}
module_angles_rad = {gamma}

[processing]
fourier_modes = 3

[[calibration]]
name = "cal-1"
log = "calibration_1.mcap"

[[trial]]
name = "pid-low-1"
log = "trial_pid_low_1.mcap"
calibration = "cal-1"
controller = "pid"
disturbance = "low"

[[trial]]
name = "llff-high-1"
log = "trial_llff_high_1.mcap"
calibration = "cal-1"
controller = "llff"
disturbance = "high"

[[trial]]
name = "llff-low-1"
log = "trial_llff_low_1.mcap"
calibration = "cal-1"
controller = "llff"
disturbance = "low"
"""


@pytest.fixture
def campaign_toml(tmp_path: Path) -> Path:
    """A manifest with two source rings and an LLFF low trial that is not the first trial."""
    raw = tmp_path / "raw"
    raw.mkdir()
    path = raw / "campaign.toml"
    path.write_text(CAMPAIGN.format(alpha=SOURCE_ALPHA, gamma=list(SOURCE_GAMMA)), encoding="utf-8")
    return path


DynamicWriter = Callable[..., Path]


def dynamic_frame(
    t_ns: npt.NDArray[np.int64],
    rings: dict[str, npt.NDArray[np.float64]],
    gamma: tuple[float, ...] = SOURCE_GAMMA,
    alpha: float = SOURCE_ALPHA,
    noise_pa: float = 0.0,
    invalid: dict[str, npt.NDArray[np.bool_]] | None = None,
    seed: int = 0,
) -> pd.DataFrame:
    """Long-format dynamic table (docs/contracts.md "dynamic") from known coefficients.

    Args:
        t_ns: sample times (T,) [ns].
        rings: ring name -> coefficients ``[a_1..a_N, b_1..b_N]`` per sample, (T, 2N) [Pa].
        gamma, alpha: geometry shared by the rings [rad].
        noise_pa: Gaussian noise added to every reading [Pa].
        invalid: ring name -> (T, K) mask of readings to mark invalid (value set to NaN).
        seed: noise seed.
    """
    rng = np.random.default_rng(seed)
    frames = []
    k = len(gamma)
    for name, coef in rings.items():
        dp = port_differences(coef, gamma, alpha) + noise_pa * rng.standard_normal((len(t_ns), k))
        bad = np.zeros_like(dp, dtype=bool) if invalid is None else invalid.get(name, False)
        bad = np.broadcast_to(bad, dp.shape)
        for j in range(k):
            frames.append(
                pd.DataFrame(
                    {
                        "t_ns": t_ns,
                        "ring": name,
                        "module": j + 1,
                        "gamma_rad": gamma[j],
                        "counts": 2048.0 + dp[:, j],
                        "dp_pa": dp[:, j],
                        "static_dp_pa": 0.0,
                        "offset_pa": 0.0,
                        "dynamic_dp_pa": np.where(bad[:, j], np.nan, dp[:, j]),
                        "valid": ~bad[:, j],
                        "failure": np.where(bad[:, j], "silent", ""),
                        "gx": 0.0,
                        "gy": 0.0,
                        "gz": 1.0,
                        "roll_rad": 0.0,
                        "pitch_rad": 0.0,
                    }
                )
            )
    df = pd.concat(frames, ignore_index=True).sort_values(["t_ns", "ring", "module"])
    return df.reset_index(drop=True)


@pytest.fixture
def write_dynamic(tmp_path: Path) -> DynamicWriter:
    """Write :func:`dynamic_frame` to ``tmp_path/processed/dynamic/<trial>.parquet``."""

    def write(trial: str, *args: object, **kwargs: object) -> Path:
        path = tmp_path / "processed" / "dynamic" / f"{trial}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        dynamic_frame(*args, **kwargs).to_parquet(path, index=False)  # type: ignore[arg-type]
        return path

    return write
