"""``dynamic`` written in parts (bounded memory) against the table built whole.

A trial is run twice through :func:`pipeline.stages.dynamic.run_dynamic`: whole (the default
for a trial this short) and in parts of a few hundred samples (``whole_samples=0``), so that
every part edge falls inside a ring, on a ring boundary and inside the quiet window. The
computation is the same per ring either way (:class:`pipeline.estimation.dynamic.DynamicPass`),
so the tables must be equal value for value and the sidecars equal (docs/dynamic-forces.md
"Long trials"). A trial a chunk at a time (:mod:`pipeline.estimation.dynamic_chunked`) must
then give the ring-by-ring parts' file byte for byte.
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


def _faulty(builder: Callable[..., Built]) -> Built:
    """A railed (ring 1 module 3 from 12 s), a stuck (module 5, 8-14 s) and a silent module
    (ring 2 module 2, the whole trial), ring 2 read 2.4 ms after ring 1."""
    return builder(
        noise_counts=2.0,
        seed=5,
        ring2_time_shift_ns=2_400_000,
        failures=[
            ("ring1", 3, "rail_high", 12.0),
            ("ring1", 5, "stuck", 8.0, 14.0),
            ("ring2", 2, "silent", 0.0),
        ],
    )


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
    b = _faulty(builder)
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


# --------------------------------------------------------------------------------------------
# A chunk at a time (pipeline/estimation/dynamic_chunked.py): the parts' table, byte for byte
# --------------------------------------------------------------------------------------------


def _settled_events(b: Built, after_s: float = 16.0) -> None:
    """Add a ``quiet_start`` after the disturbance to the events (the window after it then
    comes from the events, as a logged trial's does)."""
    import pandas as pd

    path = Path(b.ingest_dir) / "events.parquet"
    ev = pd.read_parquet(path)
    t0 = int(min(int(t[0]) for t in b.t_ns.values()))
    extra = pd.DataFrame({"t_ns": [t0 + int(after_s * 1e9)], "label": ["quiet_start"]})
    pd.concat([ev, extra], ignore_index=True).to_parquet(path, index=False)


def _compare_chunked(b: Built, chunk: int, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    """The chunked path (which must be taken: the ring-by-ring pass is not called) against
    the ring-by-ring parts: the same file, byte for byte, and the same sidecar."""
    from pipeline.stages import dynamic as stage

    _, _, _, _ = _run(b, f"ringwise{chunk}", chunk_samples=chunk, whole_samples=0, chunked=False)
    ring_wise = Path(b.ingest_dir).parent.parent / f"ringwise{chunk}" / "trial-a.parquet"

    def not_here(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("the ring-by-ring pass ran")

    with monkeypatch.context() as m:
        m.setattr(stage, "DynamicPass", not_here)
        _, side, groups, _ = _run(b, f"chunked{chunk}", chunk_samples=chunk, whole_samples=0)
    chunked = Path(b.ingest_dir).parent.parent / f"chunked{chunk}" / "trial-a.parquet"
    assert groups == sum(-(-t.size // chunk) for t in b.t_ns.values())
    assert chunked.read_bytes() == ring_wise.read_bytes()
    assert offsets_path(chunked).read_bytes() == offsets_path(ring_wise).read_bytes()
    return side


@pytest.mark.parametrize("chunk", [31, 1000])
def test_chunks_give_the_parts_table(
    builder: Callable[..., Built], chunk: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Chunks shorter than their context, than the smoothing and than the quiet window; the
    window after the disturbance from the events (the drift line)."""
    b = builder(noise_counts=2.0, seed=3)
    _settled_events(b)
    side = _compare_chunked(b, chunk, monkeypatch)
    assert side["quiet_window_after"] is not None and side["drift_correction"] == "linear"


@pytest.mark.parametrize("chunk", [13, 333])
def test_chunks_with_failures_hysteresis_and_clock_offsets(
    builder: Callable[..., Built], chunk: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A railed, a stuck (8-14 s, across many chunks) and a silent module (out for the whole
    trial), ring 2 on its own clock, the play compensation (its state and the smoothing's
    gap bridges carried across chunks) and the calibration's clock offset."""
    b = _faulty(builder)
    _settled_events(b)
    _edit_calibration(
        b,
        {"hysteresis_width_pa": 4.0, "hysteresis_width_se_pa": 0.5},
        clock_offset_s=0.012,
        clock_offset_se_s=0.001,
    )
    side = _compare_chunked(b, chunk, monkeypatch)
    assert side["hysteresis_compensated"] and side["clock_offset_source"] == "calibration"
    assert {f["kind"] for f in side["failures"]} >= {"rail", "stuck"}


def test_chunks_of_a_mixed_vehicle_without_a_window_after(
    builder: Callable[..., Built], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A differential and an absolute ring; no plate stream, so no window after."""
    b = builder(ring2_absolute=True, noise_counts=1.5, seed=4, plate=False)
    side = _compare_chunked(b, 400, monkeypatch)
    assert side["quiet_window_after"] is None


def test_data_windows_and_the_lowpass_stay_ring_by_ring(builder: Callable[..., Built]) -> None:
    """A window after the disturbance that would come from the data (a plate stream, no
    events for it) and the low-pass are computed ring by ring (the same table as whole)."""
    from dataclasses import replace

    import pandas as pd

    from pipeline.config import load_campaign
    from pipeline.estimation.dynamic import Corrections
    from pipeline.estimation.dynamic_chunked import plan_windows, supported
    from pipeline.io.ingest_chunks import chunk_source

    b = builder(noise_counts=2.0, seed=3)
    campaign = load_campaign(b.campaign_path, check_logs=False)
    source = chunk_source(Path(b.ingest_dir), campaign)
    assert source is not None
    events = pd.read_parquet(Path(b.ingest_dir) / "events.parquet")
    assert plan_windows(source[0], events, None) is None  # the window after from the data
    assert plan_windows(source[0], None, None) is None  # the window before from the data
    assert plan_windows(source[0], events.iloc[:0], (0.5, 4.0)) is None  # after: the data's
    no_plate = [replace(s, has_plate=False) for s in source[0]]
    got = plan_windows(no_plate, events.iloc[:0], (0.5, 4.0))  # the manifest's, none after
    assert got is not None and got[0].source == "manifest" and got[1] is None
    assert supported(campaign, Corrections())
    assert not supported(campaign, Corrections(trial_widths=True))
    _compare(b, 500)


def test_the_clock_check_of_a_long_trial_runs_on_its_first_samples(
    builder: Callable[..., Built], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The chunked path's trial clock check: on each ring's first CLOCK_CHECK_SAMPLES samples
    and the poses around them, the same numbers as the check on those samples with the whole
    pose stream."""
    import pandas as pd

    from pipeline.config import load_campaign
    from pipeline.io.calibration_json import read_calibration_doc
    from pipeline.io.ingest_rings import read_ingest
    from pipeline.io.sidecars import read_calibration, read_corrections
    from pipeline.stages import dynamic as stage

    b = builder(noise_counts=2.0, seed=6, roll_max_deg=90.0)
    _settled_events(b)
    al = pd.read_parquet(Path(b.ingest_dir) / "aligned.parquet")
    al = al[al["ring"] == "ring1"].iloc[::2]  # a 100 Hz pose stream: the roll about x
    half = 0.5 * al["roll_rad"].to_numpy()
    zero = np.zeros(half.size)
    pd.DataFrame(
        {"t_ns": al["t_ns"].to_numpy() - 1_000_000, "qx": np.sin(half), "qy": zero,
         "qz": zero, "qw": np.cos(half)}
    ).to_parquet(Path(b.ingest_dir) / "pose.parquet", index=False)  # fmt: skip
    _edit_calibration(b, {}, clock_offset_s=0.008, clock_offset_se_s=0.001)
    monkeypatch.setattr(stage, "CLOCK_CHECK_SAMPLES", 2500)
    _, side, _, _ = _run(b, "clock", chunk_samples=600, whole_samples=0)
    campaign = load_campaign(b.campaign_path, check_logs=False)
    doc = read_calibration_doc(b.calibration_path)
    cal = read_calibration(Path(b.calibration_path), doc)
    corr = read_corrections(Path(b.calibration_path), campaign, doc)
    rings, _ = read_ingest(Path(b.ingest_dir), campaign)
    first = [
        type(rd)(rd.ring, rd.t_ns[:2500], rd.counts[:2500], rd.g_b[:2500], rd.pose_valid[:2500],
                 rd.roll_rad[:2500], rd.pitch_rad[:2500], None)
        for rd in rings
    ]  # fmt: skip
    want = stage.trial_clock_offset(
        Path(b.ingest_dir), campaign, first, cal, corr, Path(b.calibration_path), doc
    )
    whole = stage.trial_clock_offset(
        Path(b.ingest_dir), campaign, rings, cal, corr, Path(b.calibration_path), doc
    )
    want.pop("warnings")
    assert want["clock_offset_trial_s"] is not None  # the search ran
    assert want != {k: whole[k] for k in want}  # a subset: other numbers than the whole ring's
    assert {k: side[k] for k in want} == json.loads(json.dumps(want))
