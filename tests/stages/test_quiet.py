"""Quiet window: from events, from the data, manifest override, and a one-line error."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.cli import main
from pipeline.errors import StageError
from pipeline.estimation import quiet
from pipeline.stages.dynamic import run_dynamic

Built = Any  # tests/stages/conftest.py:Built (conftest modules are not imported by name)


def _run(b: Built, name: str = "trial-a") -> Path:
    out = b.ingest_dir.parent.parent / "dynamic" / f"{name}.parquet"
    return out


def test_window_from_events(builder: Callable[..., Built]) -> None:
    b = builder()
    r = run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, _run(b))
    t0 = int(b.t_ns["ring1"][0])
    assert r.window.source == "events"
    assert r.window.t_start_ns == t0 + 500_000_000
    assert r.window.t_end_ns == b.disturbance_start_ns - 1


def test_window_from_data(builder: Callable[..., Built]) -> None:
    b = builder(events=False)
    r = run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, _run(b))
    assert r.window.source == "data"
    # inside the true quiet part (the smooth ramp stays below the noise for ~0.2 s) and long
    assert r.window.t_end_ns <= b.disturbance_start_ns + 250_000_000
    assert r.window.duration_s >= 4.0


def test_window_from_data_without_plate(builder: Callable[..., Built]) -> None:
    b = builder(events=False, plate=False)
    r = run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, _run(b))
    assert r.window.source == "data"
    assert r.window.t_end_ns <= b.disturbance_start_ns + 250_000_000
    assert r.window.duration_s >= 4.0


def test_manifest_overrides_events(builder: Callable[..., Built]) -> None:
    b = builder(quiet_window_s=(1.0, 3.5))
    r = run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, _run(b))
    t0 = int(b.t_ns["ring1"][0])
    assert r.window.source == "manifest"
    assert (r.window.t_start_ns, r.window.t_end_ns) == (t0 + 1_000_000_000, t0 + 3_500_000_000)


def test_manifest_window_applies_only_to_its_trial(builder: Callable[..., Built]) -> None:
    b = builder(quiet_window_s=(1.0, 3.5))
    r = run_dynamic(
        b.ingest_dir, b.campaign_path, b.calibration_path, _run(b, "other"), trial="other"
    )
    assert r.window.source == "events"


def test_no_window_is_one_line_error(builder: Callable[..., Built]) -> None:
    b = builder(events=False, quiet_s=1.0)  # disturbance after 1 s: shorter than 3 s minimum
    with pytest.raises(StageError, match="trial 'trial-a': no usable quiet window"):
        run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, _run(b))
    res = CliRunner().invoke(
        main,
        [
            "dynamic",
            str(b.ingest_dir),
            "--campaign",
            str(b.campaign_path),
            "--calibration",
            str(b.calibration_path),
            "--output",
            str(_run(b)),
        ],
    )
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and "trial-a" in lines[0] and "quiet window" in lines[0]
    assert not _run(b).exists()


def test_events_without_disturbance_use_next_event() -> None:
    w = quiet.from_events([10, 50, 90], ["quiet_start", "hold", "other"], 0)
    assert w == quiet.QuietWindow(10, 49, "events")
    assert quiet.from_events([10], ["hold"], 0) is None
    w = quiet.from_events([70], ["disturbance_start"], 5)
    assert w == quiet.QuietWindow(5, 69, "events")


def test_rolling_std_matches_brute_force() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(5.0, 2.0, (200, 3))
    valid = rng.random((200, 3)) > 0.1
    got = quiet.rolling_std(x, valid, 20)
    for i in (15, 60, 199):
        for k in range(3):
            sel = valid[max(0, i - 19) : i + 1, k]
            vals = x[max(0, i - 19) : i + 1, k][sel]
            want = np.std(vals, ddof=1) if vals.size >= 10 else np.nan
            np.testing.assert_allclose(got[i, k], want, rtol=1e-9, atol=1e-12)


def test_window_after_from_events() -> None:
    before = quiet.QuietWindow(0, 6_000_000_000, "events")
    t = np.array([0, 6_000_000_000, 6_000_000_000, 30_000_000_000, 90_000_000_000])
    lab = ["quiet_start", "quiet_end", "disturbance_start", "disturbance_end", "quiet_start"]
    w = quiet.after_from_events(t, lab, before, 97_000_000_000)
    assert w == quiet.QuietWindow(90_000_000_000, 97_000_000_000, "events")
    # a quiet_start only before the disturbance gives no window after
    assert quiet.after_from_events(t[:4], lab[:4], before, 97_000_000_000) is None


def test_window_after_from_data_needs_a_settled_tank() -> None:
    rng = np.random.default_rng(1)
    dt = 5_000_000
    t = np.arange(0, 60_000_000_000, dt, dtype=np.int64)
    ts = t * 1e-9
    plate = np.where((ts > 7) & (ts < 25), 0.05 * np.sin(2 * np.pi * 0.3 * ts), 0.0)
    flow = np.where(ts > 8, np.exp(-np.clip(ts - 25, 0, None) / 6.0), 0.0) * 20.0
    resid = (flow * np.sin(2 * np.pi * 0.3 * ts))[:, None] + rng.normal(0, 1.0, (t.size, 6))
    valid = np.ones(resid.shape, bool)
    before = quiet.QuietWindow(500_000_000, 6_500_000_000, "data")
    w = quiet.after_from_data(t, resid, valid, plate, before, 3.0)
    assert w is not None and w.source == "data"
    assert w.t_start_ns >= 45_000_000_000  # 20 s after the plate stopped at 25 s
    assert w.t_end_ns == t[-1] and 3.0 <= w.duration_s <= 7.0
    # a trial that ends 15 s after the plate stops has no settled window
    short = t < 40_000_000_000
    assert (
        quiet.after_from_data(t[short], resid[short], valid[short], plate[short], before, 3) is None
    )
    assert quiet.after_from_data(t, resid, valid, None, before, 3.0) is None


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 40),
    st.integers(1, 8),
    st.floats(0.0, 1.0),
    st.integers(0, 2**31 - 1),
)
def test_row_median_is_nanmedian_to_the_bit(
    n_t: int, n_k: int, nan_share: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 3.0, (n_t, n_k))
    x[rng.random(x.shape) < nan_share] = np.nan
    x[rng.random(x.shape) < 0.1] = 1.5  # ties
    got = quiet.row_median(x)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows
        want = np.nanmedian(x, axis=1)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(want)
    assert (got[ok].view(np.int64) == want[ok].view(np.int64)).all()


def _plain_activity(resid: np.ndarray, valid: np.ndarray, w: int, centred: bool) -> np.ndarray:
    """The activity as the module docstring states it: rolling_std, shifted half a window when
    centred, then np.nanmedian over the modules of the rows with a value."""
    std = quiet.rolling_std(resid, valid, w)
    if centred:
        shifted = np.full_like(std, np.nan)
        shifted[: std.shape[0] - w // 2] = std[w // 2 :]
        std = shifted
    out = np.full(std.shape[0], np.nan)
    rows = np.isfinite(std).any(axis=1)
    out[rows] = np.nanmedian(std[rows], axis=1)
    return out


def test_ring_activity_is_the_plain_construction_and_serves_both_windows() -> None:
    rng = np.random.default_rng(3)
    dt = 5_000_000
    t = np.arange(0, 40_000_000_000, dt, dtype=np.int64)
    resid = rng.normal(0.0, 1.0, (t.size, 6))
    resid[t > 10_000_000_000] *= 5.0
    valid = rng.random(resid.shape) > 0.05
    valid[:300, 2] = False
    act = quiet.RingActivity(t, resid, valid)
    assert act.window == 100
    for centred, got in ((False, act.trailing), (True, act.centred())):
        want = _plain_activity(resid, valid, act.window, centred)
        assert np.array_equal(got, want, equal_nan=True)
    plate = np.where((t > 12_000_000_000) & (t < 15_000_000_000), 0.05, 0.0)
    before = quiet.from_data(t, resid, valid, plate, 3.0)
    assert before == quiet.from_data(t, resid, valid, plate, 3.0, activity=act)
    assert before is not None
    after = quiet.after_from_data(t, resid, valid, plate, before, 3.0)
    assert after == quiet.after_from_data(t, resid, valid, plate, before, 3.0, activity=act)
