"""Supp. Fig. 2: static sway force surface, operating region, static vs dynamic histograms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from matplotlib.lines import Line2D
from matplotlib.path import Path as MplPath

from pipeline.cli import main
from pipeline.config import Ring, Vehicle
from pipeline.errors import StageError
from pipeline.report import buoyancy as bu

VEHICLE = Vehicle(
    radius_m=0.1,
    length_m=1.12,
    fluid_density_kg_m3=998.0,
    gravity_m_s2=9.81,
    adc_bits=12,
    world_up=(0.0, 0.0, 1.0),
    body_in_rigid_body=(0.0, 0.0, 0.0, 1.0),
    rings=(Ring("ring1", 0.56, np.pi / 3, (0.5, 1.5), "/lateral_line/ring1"),),
)


def test_static_sway_magnitude_closed_form() -> None:
    roll = np.deg2rad(np.array([0.0, 30.0, -90.0, 90.0, 45.0, 180.0]))
    pitch = np.deg2rad(np.array([0.0, 0.0, 0.0, 20.0, -60.0, 10.0]))
    rgv = 998.0 * 9.81 * np.pi * 0.1**2 * 1.12
    want = rgv * np.abs(np.sin(roll) * np.cos(pitch))
    np.testing.assert_allclose(bu.static_sway_magnitude(VEHICLE, roll, pitch), want, atol=1e-9)
    # docs/errata.md item 2: +-345 N at roll +-90 deg (not +-180 deg as printed)
    assert bu.static_sway_magnitude(VEHICLE, np.pi / 2, 0.0) == pytest.approx(344.6, abs=0.5)
    assert bu.static_sway_magnitude(VEHICLE, np.pi, 0.0) == pytest.approx(0.0, abs=1e-9)


def test_operating_region_contains_the_bulk() -> None:
    rng = np.random.default_rng(0)
    roll = np.deg2rad(rng.uniform(-30, 30, 5000))
    pitch = np.deg2rad(rng.uniform(-10, 10, 5000))
    roll[0] = np.deg2rad(170.0)  # one glitch must not inflate the region
    poly = bu.operating_region(roll, pitch)
    assert poly is not None and np.array_equal(poly[0], poly[-1])
    path = MplPath(poly)
    inside = path.contains_points(np.column_stack([np.rad2deg(roll), np.rad2deg(pitch)]))
    assert inside.mean() > 0.97
    assert poly[:, 0].max() < 31 and poly[:, 0].min() > -31
    assert bu.operating_region([0.0, 0.0], [0.0, 0.0]) is None


def _forces_dir(tmp_path: Path) -> Path:
    rng = np.random.default_rng(1)
    d = tmp_path / "processed" / "forces"
    d.mkdir(parents=True)
    rgv = 998.0 * 9.81 * np.pi * 0.1**2 * 1.12
    for i in range(3):
        n = 2000
        roll = np.deg2rad(30 * np.sin(np.linspace(0, 20, n) + i))
        pitch = np.deg2rad(5 * np.sin(np.linspace(0, 7, n)))
        pd.DataFrame(
            {
                "t_ns": np.arange(n, dtype=np.int64),
                "roll_rad": roll,
                "pitch_rad": pitch,
                "static_fy_n": -rgv * np.sin(roll) * np.cos(pitch),
                "fy_n": rng.normal(0, 8, n),
            }
        ).to_parquet(d / f"trial-{i}.parquet")
    return d


def test_histogram_summary_static_several_times_dynamic(tmp_path: Path) -> None:
    samples = bu.load_force_samples(_forces_dir(tmp_path))
    assert samples.trials == ("trial-0", "trial-1", "trial-2")
    s = bu.summarise(samples)
    assert s.n_samples == 6000
    assert s.median_static_n == pytest.approx(np.median(np.abs(samples.static_fy_n)))
    assert s.ratio > 3  # static forces several times the dynamic ones


def test_figures_show_region_and_both_histograms(tmp_path: Path) -> None:
    samples = bu.load_force_samples(_forces_dir(tmp_path))
    fig = bu.figure_contour(VEHICLE, samples)
    ax = fig.axes[0]
    dashed = [ln for ln in ax.get_lines() if isinstance(ln, Line2D) and ln.get_linestyle() == "--"]
    assert len(dashed) == 1  # the operating region
    assert "[deg]" in ax.get_xlabel() and "[deg]" in ax.get_ylabel()
    fig_b, s = bu.figure_histograms(samples)
    ax_b = fig_b.axes[0]
    heights = [p.get_height() for p in ax_b.patches]
    assert sum(heights) == pytest.approx(2.0, rel=0.01)  # two probability histograms
    assert "[N]" in ax_b.get_xlabel()
    assert f"{s.ratio:.1f}x" in ax_b.get_title()


def test_cli_writes_both_figures(tmp_path: Path) -> None:
    d = _forces_dir(tmp_path)
    raw = tmp_path / "raw"  # REPORTS beside the raw folder, never inside it
    raw.mkdir()
    (raw / "campaign.toml").write_text(
        """name = "x"
[vehicle]
radius_m = 0.1
length_m = 1.12
[[vehicle.rings]]
name = "ring1"
segment_length_m = 0.56
port_separation_rad = 1.0
module_angles_rad = [0.5, 1.5, 2.5]
"""
    )
    args = ["--processed", str(d.parent), "--reports", str(tmp_path / "reports")]
    res = CliRunner().invoke(main, ["buoyancy", "--campaign", str(raw), *args])
    out = tmp_path / "reports" / "figures"
    assert res.exit_code == 0, res.output
    for base in (bu.FIG_A, bu.FIG_B):
        assert (out / f"{base}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in (out / f"{base}.svg").read_bytes()[:400]
    assert "static" in res.output and "x dynamic" in res.output
    with pytest.raises(StageError, match="no forces tables"):
        bu.load_force_samples(out)
