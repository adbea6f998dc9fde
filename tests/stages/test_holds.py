"""Hold detection: found from the attitude, trimmed, robust to jitter; /events markers honoured."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from calib_fixtures import NS, PITCH_DEG, ROLL_DEG, CalLog, build_cal_log
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.estimation.holds import (
    Hold,
    distinct_orientations,
    find_holds,
    gravity_rate,
    hold_markers,
    still_runs,
)
from pipeline.physics.attitude import gravity_from_roll_pitch

SETTINGS = {"rate_threshold_rad_s": 0.02, "min_duration_s": 5.0, "settle_s": 2.0, "max_gap_s": 0.25}


def _search(log: CalLog, **kw: object) -> tuple[list[Hold], str, tuple[str, ...]]:
    a = pd.read_parquet(log.ingest_dir / "aligned.parquet")
    a = a[a["ring"] == "ring1"]
    ev = None
    p = log.ingest_dir / "events.parquet"
    if p.exists():
        e = pd.read_parquet(p)
        ev = list(zip(e["t_ns"].tolist(), e["label"].tolist(), strict=True))
    s = find_holds(
        a["t_ns"].to_numpy(),
        a[["gx", "gy", "gz"]].to_numpy(),
        a["pose_valid"].to_numpy(),
        markers=ev,
        **{**SETTINGS, **kw},  # type: ignore[arg-type]
    )
    return list(s.holds), s.source, s.warnings


def test_gravity_rate_of_a_steady_rotation() -> None:
    t = (np.arange(2000) * 5_000_000).astype(np.int64)  # 200 Hz, 10 s
    w = 0.3  # rad/s about x
    g = gravity_from_roll_pitch(w * t / NS, np.zeros(t.size))
    rate = gravity_rate(t, g)
    inner = rate[200:-200]
    assert np.allclose(inner, w, rtol=2e-2)
    still = gravity_rate(t, np.tile([0.0, 0.0, 1.0], (t.size, 1)))
    assert np.nanmax(still) < 1e-12
    bad = np.ones(t.size, dtype=bool)
    bad[1000] = False
    assert np.isnan(gravity_rate(t, g, bad)[1000])


def test_holds_found_trimmed_and_attitude_recovered(cal_log: CalLog) -> None:
    holds, source, _ = _search(cal_log)
    assert source == "detected"
    assert len(holds) == 7
    for h, (a, b), r, p in zip(holds, cal_log.hold_windows_ns, ROLL_DEG, PITCH_DEG, strict=True):
        # the still run may begin in the last, slowest 0.5 s of the easing rotation; the
        # settle trim then keeps the first 1.5 s after it stopped out
        assert h.t_start_ns >= a + int(1.5 * NS)
        assert h.t_end_ns <= b + NS // 2
        assert h.duration_s > 8.0  # 12 s holds keep most of their length
        assert math.degrees(h.roll_rad) == pytest.approx(r, abs=0.05)
        assert math.degrees(h.pitch_rad) == pytest.approx(p, abs=0.05)
        assert np.linalg.norm(h.g_b) == pytest.approx(1.0)
    assert distinct_orientations(holds) == 7


def test_robust_to_heavy_mocap_jitter(tmp_path: Path) -> None:
    log = build_cal_log(tmp_path, seed=3, jitter_rad=math.radians(0.3))
    holds, _, _ = _search(log)
    assert len(holds) == 7
    for h, r in zip(holds, ROLL_DEG, strict=True):
        assert math.degrees(h.roll_rad) == pytest.approx(r, abs=0.05)


def test_settle_trim_is_applied(cal_log: CalLog) -> None:
    trimmed, _, _ = _search(cal_log)
    raw, _, _ = _search(cal_log, settle_s=0.0)
    for a, b in zip(trimmed, raw, strict=True):
        assert a.still_start_ns == b.still_start_ns
        assert a.t_start_ns - b.t_start_ns == pytest.approx(2 * NS, abs=5_000_000)


def test_unmarked_pause_detected_without_events(tmp_path: Path) -> None:
    log = build_cal_log(tmp_path, extra_pause=True)
    holds, source, _ = _search(log)
    assert source == "detected" and len(holds) == 8
    assert log.extra_pause_ns is not None
    assert any(log.extra_pause_ns[0] <= h.t_start_ns <= log.extra_pause_ns[1] for h in holds)


@pytest.mark.parametrize("style", ["hold", "pairs"])
def test_event_markers_select_holds(tmp_path: Path, style: str) -> None:
    log = build_cal_log(tmp_path, extra_pause=True, events=style)
    holds, source, warnings = _search(log)
    assert source == "events" and not warnings
    assert len(holds) == 7  # the unmarked pause is ignored
    for h, (a, b) in zip(holds, log.hold_windows_ns, strict=True):
        assert h.source == "events"
        assert h.t_start_ns >= a + int(0.3 * NS) + 2 * NS - 10_000_000
        if style == "pairs":
            assert h.t_end_ns <= b - int(0.5 * NS)


def test_marker_without_still_period_is_skipped_with_warning(cal_log: CalLog) -> None:
    a = pd.read_parquet(cal_log.ingest_dir / "aligned.parquet")
    a = a[a["ring"] == "ring1"]
    t = a["t_ns"].to_numpy()
    a0, b0 = cal_log.hold_windows_ns[0]
    # the second marker sits in the rotation after hold 1 and is closed 1 s later
    markers = [(a0, "HOLD"), (b0 + NS, "hold"), (b0 + 2 * NS, "hold_end"), (b0, "quiet_start")]
    s = find_holds(t, a[["gx", "gy", "gz"]].to_numpy(), None, markers=markers, **SETTINGS)
    assert len(s.holds) == 1
    assert len(s.warnings) == 1 and "marker skipped" in s.warnings[0]


def test_still_runs_split_at_time_gaps() -> None:
    t = np.array([0, 1, 2, 3, 10, 11, 12], dtype=np.int64) * 100_000_000
    still = np.array([1, 1, 0, 1, 1, 1, 1], dtype=bool)
    assert still_runs(t, still, max_gap_s=0.25) == [(0, 2), (3, 4), (4, 7)]


def test_hold_markers_filter_and_sort() -> None:
    ev = [(5, "quiet_start"), (3, "Hold_End"), (1, " hold ")]
    assert hold_markers(ev) == [(1, "hold"), (3, "hold_end")]


@settings(max_examples=25, deadline=None)
@given(
    n_holds=st.integers(3, 6),
    seed=st.integers(0, 2**31 - 1),
    rate_hz=st.sampled_from([100.0, 200.0, 240.0]),
    jitter=st.floats(0.0, 0.003),
)
def test_property_every_hold_found_with_its_attitude(
    n_holds: int, seed: int, rate_hz: float, jitter: float
) -> None:
    rng = np.random.default_rng(seed)
    # orientations at least ~10 degrees apart in roll, random pitch
    rolls = np.radians(rng.permutation(np.arange(-80, 81, 12))[:n_holds].astype(float))
    pitches = np.radians(rng.uniform(-25, 25, n_holds))
    durations = rng.uniform(7.0, 15.0, n_holds)
    moves = rng.uniform(1.5, 4.0, n_holds + 1)
    knots_t, knots = [0.0], [np.array([0.0, 0.0])]
    for r, p, d, m in zip(rolls, pitches, durations, moves[:-1], strict=True):
        knots_t += [knots_t[-1] + m, knots_t[-1] + m + d]
        knots += [np.array([r, p])] * 2
    knots_t.append(knots_t[-1] + moves[-1])
    knots.append(np.zeros(2))
    ts = np.arange(0.0, knots_t[-1], 1.0 / rate_hz)
    seg = np.clip(np.searchsorted(knots_t, ts, side="right") - 1, 0, len(knots) - 2)
    u = (ts - np.take(knots_t, seg)) / (np.take(knots_t, seg + 1) - np.take(knots_t, seg))
    a, b = np.array(knots)[seg], np.array(knots)[seg + 1]
    att = a + (b - a) * (0.5 - 0.5 * np.cos(np.pi * u))[:, None]
    att += rng.normal(0.0, jitter, att.shape)
    g = gravity_from_roll_pitch(att[:, 0], att[:, 1])
    t = (ts * NS).astype(np.int64)
    s = find_holds(t, g, None, **SETTINGS)
    assert len(s.holds) == n_holds
    for h, r, p in zip(s.holds, rolls, pitches, strict=True):
        assert h.roll_rad == pytest.approx(r, abs=np.radians(0.1))
        assert h.pitch_rad == pytest.approx(p, abs=np.radians(0.1))
