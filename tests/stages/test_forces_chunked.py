"""``forces`` in chunks (bounded memory) against the whole-trial computation.

A trial is run twice through :func:`pipeline.stages.forces.run_forces`: whole (the default
chunk holds it) and in chunks of a few hundred samples, far shorter than the 2 s context
margin and than the quiet window, so that every chunk edge, the quiet window's own chunk and
the chunks without it are all exercised. The forces and their integer columns must be equal
exactly; the standard errors and the sidecar's sums within a relative 1e-9 (the order of the
floating-point additions differs, docs/dynamic-forces.md "Long trials").
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from pipeline.stages import forces as forces_stage
from pipeline.stages.dynamic import run_dynamic
from pipeline.stages.forces import run_forces

Built = Any  # tests/stages/conftest.py:Built

#: relative tolerance of the standard errors and the sidecar's sums (module docstring)
RTOL = 1e-9

#: per-sample forces, ranks and attitude: the same arithmetic on the same samples, so equal
EXACT = ("_fy_n", "_fz_n", "_rank", "_n_modes", "_n_valid", "t_ns", "roll_rad", "pitch_rad")


def _run(b: Built, chunk: int, name: str) -> tuple[pd.DataFrame, dict[str, Any], list[str]]:
    root = Path(b.ingest_dir).parent.parent
    dyn = root / "dynamic" / "trial-a.parquet"
    if not dyn.exists():
        run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, dyn)
    out = root / name / "trial-a.parquet"
    res = run_forces(
        dyn, b.campaign_path, out, b.calibration_path, chunk_samples=chunk, whole_samples=chunk
    )
    side = json.loads(forces_stage.sidecar_path(out).read_text(encoding="utf-8"))
    return pd.read_parquet(out), side, res.warnings


def _close(a: Any, b: Any, where: str) -> None:
    """Nested JSON values equal, numbers within :data:`RTOL`."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), where
        for k in a:
            _close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _close(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert b == pytest.approx(a, rel=RTOL, abs=1e-300), where
    else:
        assert a == b, where


def _compare(whole: tuple[Any, ...], parts: tuple[Any, ...]) -> None:
    fw, sw, ww = whole
    fc, sc, wc = parts
    assert list(fw.columns) == list(fc.columns)
    assert len(fw) == len(fc)
    for c in fw.columns:
        a, b = fw[c].to_numpy(), fc[c].to_numpy()
        assert a.dtype == b.dtype, c
        if c.endswith(EXACT):
            np.testing.assert_array_equal(a, b, err_msg=c)
        else:
            np.testing.assert_allclose(b, a, rtol=RTOL, atol=0.0, err_msg=c)
    assert ww == wc
    _close(sw, sc, "sidecar")


@pytest.mark.parametrize("chunk", [250, 1111])
def test_chunks_give_the_whole_trials_forces(builder: Callable[..., Built], chunk: int) -> None:
    """20 s at 200 Hz (4000 samples), quiet window 0-5 s, drift window at the end."""
    b = builder(noise_counts=2.0, seed=3)
    _compare(_run(b, 10**9, "whole"), _run(b, chunk, f"chunks{chunk}"))


def test_chunks_with_a_failure_and_a_ring_on_its_own_clock(
    builder: Callable[..., Built],
) -> None:
    """A module railed from 12 s (fewer modes, a pattern change inside a chunk), ring 2 read
    2.4 ms after ring 1 (interpolated onto ring 1's times: the chord, its noise factor and the
    alignment term), fewer than 3 modules of ring 1 for a second (NaN warnings summed over
    chunks)."""
    b = builder(
        noise_counts=2.0,
        seed=5,
        ring2_time_shift_ns=2_400_000,
        failures=[
            ("ring1", 3, "rail_high", 12.0),
            ("ring1", 1, "silent", 15.0, 16.0),
            ("ring1", 2, "silent", 15.0, 16.0),
            ("ring1", 4, "silent", 15.0, 16.0),
        ],
    )
    whole = _run(b, 10**9, "whole")
    assert any("fewer than 3 valid modules" in w for w in whole[2])
    _compare(whole, _run(b, 333, "chunks"))


def test_chunks_of_a_mixed_vehicle(builder: Callable[..., Built]) -> None:
    """A differential and an absolute ring (the a_0 column, the absolute design's residuals)."""
    b = builder(ring2_absolute=True, noise_counts=1.5, seed=4)
    _compare(_run(b, 10**9, "whole"), _run(b, 400, "chunks"))


def test_without_the_context_margin_the_chunks_differ(
    builder: Callable[..., Built], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The comparison can fail: with no context around each chunk the model-error moving mean
    and the rate fits see the chunk's edges, and the standard errors move far beyond RTOL."""
    b = builder(noise_counts=2.0, seed=3, ring2_time_shift_ns=2_400_000)
    fw, _, _ = _run(b, 10**9, "whole")
    monkeypatch.setattr(forces_stage, "MARGIN_S", 0.0)
    fc, _, _ = _run(b, 250, "chunks")
    np.testing.assert_array_equal(fw["ring1_fy_n"].to_numpy(), fc["ring1_fy_n"].to_numpy())
    rel = np.nanmax(np.abs(fc["fy_se_n"] - fw["fy_se_n"]) / fw["fy_se_n"])
    assert rel > 1e3 * RTOL


def test_a_table_not_in_dynamics_layout_is_computed_whole(
    builder: Callable[..., Built],
) -> None:
    """Rows shuffled: the scan refuses the layout and the stage reads the table whole, with
    the same result as from the ordered table."""
    b = builder(noise_counts=2.0, seed=3)
    whole = _run(b, 10**9, "whole")
    root = Path(b.ingest_dir).parent.parent
    dyn = root / "dynamic" / "trial-a.parquet"
    table = pd.read_parquet(dyn)
    shuffled = root / "shuffled" / "trial-a.parquet"
    shuffled.parent.mkdir()
    table.sample(frac=1.0, random_state=0).to_parquet(shuffled, index=False)
    side = dyn.with_name("trial-a.offsets.json")
    shuffled.with_name(side.name).write_text(side.read_text(encoding="utf-8"), encoding="utf-8")
    out = root / "from-shuffled" / "trial-a.parquet"
    res = run_forces(
        shuffled, b.campaign_path, out, b.calibration_path, chunk_samples=250, whole_samples=0
    )
    assert res.rows == len(whole[0])
    np.testing.assert_array_equal(pd.read_parquet(out)["fy_n"], whole[0]["fy_n"])


def test_chunks_on_jittered_clocks(builder: Callable[..., Built]) -> None:
    """Both rings' stamps jittered by up to 0.2 ms (as a real logger's, and the example
    campaign's): the medians of the spacings then differ from chunk to chunk, and another
    ring's nearest sample at the quiet window's edges lies outside it; the chunks must still
    take the trial's (the period, each ring's rate-fit spacing, the quiet samples' neighbours)."""
    # the quiet window ends 1 ms after a ring-1 sample, before the ring-2 sample 2.4 ms later
    # that is that sample's nearest
    b = builder(
        noise_counts=2.0, seed=6, ring2_time_shift_ns=2_400_000, quiet_window_s=(0.0, 4.001)
    )
    root = Path(b.ingest_dir).parent.parent
    dyn = root / "dynamic" / "trial-a.parquet"
    run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, dyn)
    table = pd.read_parquet(dyn)
    rng = np.random.default_rng(0)
    for ring in ("ring1", "ring2"):
        rows = np.flatnonzero(table["ring"].to_numpy() == ring)
        n = rows.size // 6
        jitter = np.repeat(rng.integers(-200_000, 200_001, n), 6)
        table.loc[table.index[rows], "t_ns"] = table["t_ns"].to_numpy()[rows] + jitter
    table.to_parquet(dyn, index=False)
    _compare(_run(b, 10**9, "whole"), _run(b, 300, "chunks"))


def test_a_long_table_missing_a_column_fails_in_one_line(builder: Callable[..., Built]) -> None:
    """No ``gx`` in a table long enough for chunks: the whole-table reader's one error line
    (file and column), not a pyarrow traceback."""
    from pipeline.errors import StageError

    b = builder(noise_counts=2.0, seed=3)
    root = Path(b.ingest_dir).parent.parent
    dyn = root / "dynamic" / "trial-a.parquet"
    run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, dyn)
    pd.read_parquet(dyn).drop(columns=["gx"]).to_parquet(dyn, index=False)
    with pytest.raises(StageError, match=r"trial-a\.parquet: missing column\(s\) 'gx'"):
        run_forces(dyn, b.campaign_path, root / "f" / "t.parquet", b.calibration_path, 250, 250)
    assert not (root / "f" / "t.parquet").exists()
