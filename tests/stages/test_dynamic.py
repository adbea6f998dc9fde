"""Dynamic stage: static removal, hysteresis offsets, validity and failure codes, outputs."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import StageError
from pipeline.estimation.dynamic import COLUMNS
from pipeline.stages.dynamic import offsets_path, run_dynamic

Built = Any  # tests/stages/conftest.py:Built


def _out(b: Built) -> Path:
    return Path(b.ingest_dir).parent.parent / "dynamic" / "trial-a.parquet"


def _wide(table: Any, ring: str, column: str) -> np.ndarray:
    """One ring's column as (samples, 6), by pandas (not by the code under test)."""
    if not isinstance(table, pd.DataFrame):
        table = table.to_frame()
    rows = table[table["ring"] == ring].sort_values(["t_ns", "module"])
    return rows[column].to_numpy().reshape(-1, 6)


def test_static_removal_exact_at_large_roll(builder: Callable[..., Built]) -> None:
    """Noiseless field, rest roll 60 deg swinging to 85 deg: dynamic dP equals the truth."""
    b = builder(noiseless=True, rest_roll_deg=60.0, roll_max_deg=85.0)
    r = run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, _out(b))
    v = b.campaign.vehicle
    for ring in v.rings:
        dyn = _wide(r.table, ring.name, "dynamic_dp_pa")
        np.testing.assert_allclose(dyn, b.truth_dynamic_pa[ring.name], atol=1e-7)
        # static part against an independent construction: the field at the two ports
        stat = _wide(r.table, ring.name, "static_dp_pa")
        gy = _wide(r.table, ring.name, "gy")[:, :1]
        gz = _wide(r.table, ring.name, "gz")[:, :1]
        k = v.fluid_density_kg_m3 * v.gravity_m_s2 * v.radius_m

        a = ring.port_separation_rad / 2
        hi, lo = ring.gamma + a, ring.gamma - a
        p_hi = k * (gy * np.sin(hi) + gz * np.cos(hi))
        p_lo = k * (gy * np.sin(lo) + gz * np.cos(lo))
        np.testing.assert_allclose(stat, p_hi - p_lo, atol=1e-9)
        # static is several times the dynamic part: the removal had work to do
        assert np.abs(stat).max() > 4 * np.abs(dyn).max()


def test_hysteresis_offsets_recovered(builder: Callable[..., Built]) -> None:
    b = builder(noise_counts=2.0)
    out = _out(b)
    r = run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, out)
    side = json.loads(offsets_path(out).read_text())
    assert side["quiet_window"] == {
        "t_start_ns": r.window.t_start_ns,
        "t_end_ns": r.window.t_end_ns,
        "source": "events",
    }
    for ring in ("ring1", "ring2"):
        got = np.array([o["offset_pa"] for o in side["offsets"] if o["ring"] == ring])
        # noise 2 counts / 0.6 counts/Pa ~ 3.3 Pa per sample, 900 samples: ~0.1 Pa
        np.testing.assert_allclose(got, b.truth_offset_pa[ring], atol=0.6)
        assert np.ptp(b.truth_offset_pa[ring]) > 10  # offsets really differ between modules
        table_off = _wide(r.table, ring, "offset_pa")[0]
        np.testing.assert_allclose(table_off, got)
    # the quiet window's mean dynamic pressure is zero by construction
    tab = r.table.to_frame()
    quiet = tab[(tab.t_ns >= r.window.t_start_ns) & (tab.t_ns <= r.window.t_end_ns)]
    means = quiet.groupby(["ring", "module"])["dynamic_dp_pa"].mean()
    np.testing.assert_allclose(means.to_numpy(), 0.0, atol=1e-9)


def test_table_schema(builder: Callable[..., Built]) -> None:
    b = builder(duration_s=8.0)
    out = _out(b)
    run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, out)
    t = pd.read_parquet(out)
    assert tuple(t.columns) == COLUMNS
    assert len(t) == 2 * 6 * 8 * 200
    assert t["t_ns"].dtype == np.int64 and t["module"].dtype == np.int64
    assert t["valid"].dtype == bool and t["valid"].all()
    assert set(t["failure"]) == {""}
    assert list(t["ring"].unique()) == ["ring1", "ring2"]


def test_failure_codes(builder: Callable[..., Built]) -> None:
    b = builder(
        failures=[
            ("ring1", 3, "rail_high", 12.0, 15.0),
            ("ring1", 5, "silent", 9.0, 9.5),
            ("ring2", 2, "stuck", 10.0),
        ],
        calibration_failed=[("ring2", 6)],
        pose_gap_s=(16.0, 16.5),
    )
    out = _out(b)
    r = run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, out)
    t = (b.t_ns["ring1"] - b.t_ns["ring1"][0]) * 1e-9
    fail1 = _wide(r.table, "ring1", "failure")
    fail2 = _wide(r.table, "ring2", "failure")
    valid1 = _wide(r.table, "ring1", "valid")
    assert (fail1[(t >= 12) & (t < 15), 2] == "rail").all()
    assert (fail1[(t >= 9) & (t < 9.5), 4] == "silent").all()
    assert (fail2[t >= 10.01, 1] == "stuck").all()
    assert (fail2[:, 5] == "calibration").all()
    gap = (t >= 16) & (t < 16.5)
    assert (fail1[gap][:, [0, 1, 3, 4, 5]] == "pose").all()
    assert (valid1 == (fail1 == "")).all()
    healthy = ~gap & ~((t >= 12) & (t < 15)) & ~((t >= 9) & (t < 9.5))
    assert valid1[healthy].all()
    side = json.loads(offsets_path(out).read_text())
    kinds = {(f["ring"], f["module"], f["kind"]) for f in side["failures"]}
    assert kinds == {("ring1", 3, "rail"), ("ring1", 5, "silent"), ("ring2", 2, "stuck")}
    rail = next(f for f in side["failures"] if f["kind"] == "rail")
    assert rail["t_start_ns"] == int(b.t_ns["ring1"][np.flatnonzero(t >= 12)[0]])
    off2 = [o["offset_pa"] for o in side["offsets"] if o["ring"] == "ring2"]
    assert off2[5] is None


def test_module_dead_in_quiet_window_is_excluded(builder: Callable[..., Built]) -> None:
    b = builder(failures=[("ring1", 2, "silent", 0.0, 6.0)])
    r = run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, _out(b))
    assert not _wide(r.table, "ring1", "valid")[:, 1].any()
    assert (_wide(pd.read_parquet(_out(b)), "ring1", "failure")[:, 1] == "silent").all()
    assert any("ring1 module 2" in w and "quiet window" in w for w in r.warnings)


def test_missing_input_names_file(builder: Callable[..., Built]) -> None:
    b = builder(duration_s=6.0)
    (Path(b.ingest_dir) / "aligned.parquet").unlink()
    with pytest.raises(StageError, match="aligned.parquet: missing input file"):
        run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, _out(b))
    with pytest.raises(StageError, match="calibration file not found"):
        run_dynamic(b.ingest_dir, b.campaign_path, Path(b.ingest_dir) / "nope.json", _out(b))


def test_a_clock_per_ring_is_the_single_offset_for_that_ring(
    builder: Callable[..., Built], tmp_path: Path
) -> None:
    """Issue 29: ``clock_offset_s`` on one ring shifts that ring's attitude exactly as
    ``processing.clock_offset_s`` shifts every ring's, and leaves the other ring alone."""
    b = builder(rest_roll_deg=20.0)
    base = Path(b.campaign_path).read_text()

    def run(text: str, name: str) -> pd.DataFrame:
        manifest = tmp_path / name / "campaign.toml"
        manifest.parent.mkdir()
        manifest.write_text(text)
        out = tmp_path / name / "dyn.parquet"
        run_dynamic(b.ingest_dir, manifest, b.calibration_path, out)
        return pd.read_parquet(out).sort_values(["ring", "t_ns", "module"])

    cols = ["t_ns", "dynamic_dp_pa", "static_dp_pa"]
    none = run(base, "none")
    every = run(base + "\n[processing]\nclock_offset_s = 0.04\n", "every")
    ring2 = base.replace('name = "ring2"\n', 'name = "ring2"\nclock_offset_s = 0.04\n', 1)
    own = run(ring2, "own")
    for ring, same_as in (("ring1", none), ("ring2", every)):
        a, c = own[own["ring"] == ring][cols], same_as[same_as["ring"] == ring][cols]
        assert np.array_equal(a.to_numpy(), c.to_numpy(), equal_nan=True), ring
    moved = every[every["ring"] == "ring2"]["static_dp_pa"].to_numpy()
    still = none[none["ring"] == "ring2"]["static_dp_pa"].to_numpy()
    assert np.nanmax(np.abs(moved - still)) > 0.1  # the offset does move ring 2 [Pa]
    doc = json.loads((tmp_path / "own" / "dyn.offsets.json").read_text())
    assert doc["clock_offset_by_ring_s"] == {"ring1": 0.0, "ring2": 0.04}


def test_a_read_stagger_takes_each_module_s_static_part_at_its_own_instant(
    builder: Callable[..., Built], tmp_path: Path
) -> None:
    """Issue 29: module k of a ring with ``read_stagger_s`` was read s_k after the stamp, so
    its static part is the one a clock offset of -s_k gives (the others' columns unchanged)."""
    b = builder(rest_roll_deg=20.0)
    base = Path(b.campaign_path).read_text()
    stagger = [0.0, 0.02, 0.02, 0.05, 0.0, 0.05]

    def static(text: str, name: str) -> np.ndarray:
        manifest = tmp_path / name / "campaign.toml"
        manifest.parent.mkdir()
        manifest.write_text(text)
        out = tmp_path / name / "dyn.parquet"
        run_dynamic(b.ingest_dir, manifest, b.calibration_path, out)
        return _wide(pd.read_parquet(out), "ring2", "static_dp_pa")

    own = static(
        base.replace('name = "ring2"\n', f'name = "ring2"\nread_stagger_s = {stagger}\n', 1), "own"
    )
    for s_k in sorted(set(stagger)):
        clock = f"\n[processing]\nclock_offset_s = {-s_k}\n" if s_k else ""
        want = static(base + clock, f"at-{s_k}")
        cols = [k for k, x in enumerate(stagger) if x == s_k]
        both = np.isfinite(own[:, cols]) & np.isfinite(want[:, cols])
        assert both.mean() > 0.95
        np.testing.assert_allclose(own[:, cols][both], want[:, cols][both], rtol=0, atol=1e-9)
        if s_k:  # the stagger moved these modules
            assert np.nanmax(np.abs(want[:, cols] - static(base, f"none-{s_k}")[:, cols])) > 0.01
