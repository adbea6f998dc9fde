"""``dynamic`` written in parts (bounded memory) against the table built whole.

A trial is run twice through :func:`pipeline.stages.dynamic.run_dynamic`: whole (the default
for a trial this short) and in parts of a few hundred samples (``whole_samples=0``), so that
every part edge falls inside a ring, on a ring boundary and inside the quiet window. The
computation is the same per ring either way (:class:`pipeline.estimation.dynamic.DynamicPass`),
so the tables must be equal value for value and the sidecars equal (docs/dynamic-forces.md
"Long trials").
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from pipeline.stages.dynamic import offsets_path, run_dynamic

Built = Any  # tests/stages/conftest.py:Built


def _run(b: Built, name: str, **kw: Any) -> tuple[Any, dict[str, Any], int, list[str]]:
    out = Path(b.ingest_dir).parent.parent / name / "trial-a.parquet"
    res = run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, out, **kw)
    side = json.loads(offsets_path(out).read_text(encoding="utf-8"))
    assert res.rows == pq.ParquetFile(out).metadata.num_rows
    return pq.read_table(out), side, pq.ParquetFile(out).metadata.num_row_groups, res.warnings


def _compare(b: Built, chunk: int) -> None:
    tw, sw, _, ww = _run(b, "whole")
    tc, sc, groups, wc = _run(b, f"parts{chunk}", chunk_samples=chunk, whole_samples=0)
    assert groups == sum(-(-t.size // chunk) for t in b.t_ns.values())  # one per part
    assert tw.schema.equals(tc.schema, check_metadata=True)
    for name in tw.column_names:
        a = tw.column(name).to_numpy(zero_copy_only=False)
        c = tc.column(name).to_numpy(zero_copy_only=False)
        assert a.dtype == c.dtype, name
        if a.dtype.kind == "f":  # the bits of every float, NaN included
            a, c = a.view(np.uint64), c.view(np.uint64)
        np.testing.assert_array_equal(a, c, err_msg=name)
    assert sw == sc
    assert ww == wc


def _edit_calibration(b: Built, sensors: dict[str, Any], **top: Any) -> None:
    """Add ``sensors`` to every sensor record and ``top`` to the calibration JSON."""
    path = Path(b.calibration_path)
    doc = json.loads(path.read_text(encoding="utf-8"))
    for s in doc["sensors"]:
        s.update(sensors)
    doc.update(top)
    path.write_text(json.dumps(doc), encoding="utf-8")


@pytest.mark.parametrize("chunk", [257, 1000])
def test_parts_give_the_whole_table(builder: Callable[..., Built], chunk: int) -> None:
    """20 s at 200 Hz (4000 samples per ring), quiet window 0-5 s, drift window at the end."""
    b = builder(noise_counts=2.0, seed=3)
    _compare(b, chunk)


def test_parts_with_failures_hysteresis_a_clock_offset_and_the_lowpass(
    builder: Callable[..., Built],
) -> None:
    """A railed, a stuck and a silent module (failure intervals, a module out for the whole trial),
    ring 2 on its own clock, the play compensation (calibration widths), the calibration's
    clock offset (attitude shifted) and the zero-phase low-pass."""
    b = builder(
        noise_counts=2.0,
        seed=5,
        ring2_time_shift_ns=2_400_000,
        failures=[
            ("ring1", 3, "rail_high", 12.0),
            ("ring1", 5, "stuck", 8.0, 14.0),
            ("ring2", 2, "silent", 0.0),
        ],
    )
    _edit_calibration(
        b,
        {"hysteresis_width_pa": 4.0, "hysteresis_width_se_pa": 0.5},
        clock_offset_s=0.012,
        clock_offset_se_s=0.001,
    )
    with Path(b.campaign_path).open("a", encoding="utf-8") as fh:
        fh.write("\n[processing]\nlowpass_hz = 20.0\n")
    _, side, _, warnings = _run(b, "probe")
    assert side["hysteresis_compensated"] and side["lowpass_hz"] == 20.0
    assert side["clock_offset_source"] == "calibration" and side["failures"]
    assert any("excluded for the whole trial" in w for w in warnings)
    _compare(b, 333)


def test_parts_of_a_mixed_vehicle(builder: Callable[..., Built]) -> None:
    """A differential and an absolute ring (its static head from the heave)."""
    b = builder(ring2_absolute=True, noise_counts=1.5, seed=4)
    _compare(b, 400)
