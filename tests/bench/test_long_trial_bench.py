"""The long-trial bench's output check: it must tell a wrong chunked table from a right one."""

from pathlib import Path

import numpy as np

from pipeline.bench.long_trial import SE_RTOL, same_forces
from pipeline.io.parquet import write_columns


def _write(path: Path, fy: np.ndarray, se: np.ndarray) -> Path:
    write_columns({"t_ns": np.arange(fy.size, dtype=np.int64), "fy_n": fy, "fy_se_n": se}, path)
    return path


def test_same_forces_accepts_the_stated_se_tolerance_only(tmp_path: Path) -> None:
    """Forces exactly; standard errors within SE_RTOL (the width term's per-chunk play state,
    docs/dynamic-forces.md 2.4), and not beyond it."""
    fy = np.array([1.0, np.nan, 3.0])
    se = np.array([0.1, np.nan, 0.3])
    a = _write(tmp_path / "a.parquet", fy, se)
    assert same_forces(a, _write(tmp_path / "b.parquet", fy, se * (1 + SE_RTOL / 2))) == ""
    assert "fy_se_n" in same_forces(a, _write(tmp_path / "c.parquet", fy, se * (1 + 2 * SE_RTOL)))
    assert "fy_n" in same_forces(a, _write(tmp_path / "d.parquet", fy + 1e-12, se))
