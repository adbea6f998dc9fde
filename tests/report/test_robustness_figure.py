"""Supp. Fig. 3 figure: what it draws, where the modules sit on the ring diagram."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.colors as mcolors
import numpy as np
import pytest

from pipeline.config import Ring
from pipeline.physics.fourier import port_differences
from pipeline.report.robustness_figure import draw, write_figure
from pipeline.report.style import module_colour
from pipeline.stages.robustness import RingSamples, RobustnessResult, analyse

GAMMA = tuple(math.radians(d) for d in (30, 90, 150, 210, 270, 330))


@pytest.fixture(scope="module")
def result() -> RobustnessResult:
    t_ns = (np.arange(300) * 10_000_000).astype(np.int64)
    t = t_ns * 1e-9
    c = np.stack(
        [
            np.sin(t),
            0.5 * np.cos(2 * t),
            0.8 * np.sin(3 * t),
            3 * np.sin(1.1 * t),
            0.4 * np.cos(t),
            0.2 * np.sin(t),
        ],
        axis=1,
    )
    ring = Ring("ring1", 0.56, math.radians(60), GAMMA, "/lateral_line/ring1")
    dp = port_differences(c, GAMMA, ring.port_separation_rad)
    return analyse(RingSamples(t_ns, dp, np.ones(dp.shape, bool)), ring, 0.1, 3, trial="llff-low-1")


def test_lines_styles_and_units(result: RobustnessResult) -> None:
    fig = draw(result)
    ax, ring_ax = fig.axes
    lines = ax.get_lines()
    assert len(lines) == 1 + len(result.modules)
    assert lines[0].get_linewidth() > 2 * lines[1].get_linewidth()  # thick all-module line
    np.testing.assert_allclose(lines[0].get_ydata(), result.fy_all_n)
    np.testing.assert_allclose(lines[0].get_xdata(), np.arange(300) * 0.01)
    for m, line, fy in zip(result.modules, lines[1:], result.fy_removed_n, strict=True):
        assert line.get_linestyle() == "-."
        assert mcolors.same_color(line.get_color(), module_colour(m.gamma_rad))
        np.testing.assert_allclose(line.get_ydata(), fy)
        assert f"without m{m.module}" in line.get_label()
    assert "[s]" in ax.get_xlabel() and "[N]" in ax.get_ylabel()
    assert len(fig.legends) == 1
    assert len(fig.legends[0].get_texts()) == 1 + len(result.modules)


def test_ring_diagram_positions(result: RobustnessResult) -> None:
    """Module k is drawn at (sin gamma, -cos gamma): +y to the right, +z (down) down."""
    _, ring_ax = draw(result).axes
    markers = [line for line in ring_ax.get_lines() if line.get_marker() == "o"]
    assert len(markers) == 6
    for m, mk in zip(result.modules, markers, strict=True):
        assert mk.get_xdata()[0] == pytest.approx(math.sin(m.gamma_rad))
        assert mk.get_ydata()[0] == pytest.approx(-math.cos(m.gamma_rad))
        assert mcolors.same_color(mk.get_color(), module_colour(m.gamma_rad))
    texts = " ".join(t.get_text() for t in ring_ax.texts)
    assert "m1\n30°" in texts and "+y starboard, +z down" in texts
    assert "flow" not in texts
    _, ring_ax = draw(result, flow_rad=math.pi / 2).axes
    assert "flow" in " ".join(t.get_text() for t in ring_ax.texts)


def test_write_figure_paths_and_determinism(result: RobustnessResult, tmp_path: Path) -> None:
    paths = write_figure(result, tmp_path)
    assert [p.name for p in paths] == [
        "supp_fig3_robustness_llff-low-1_ring1.png",
        "supp_fig3_robustness_llff-low-1_ring1.svg",
    ]
    first = paths[1].read_bytes()
    write_figure(result, tmp_path)
    assert paths[1].read_bytes() == first
