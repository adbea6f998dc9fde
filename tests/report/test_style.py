"""A figure's PNG and SVG are laid out once, at the same positions, with the same bytes each run."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine

from pipeline.report.style import figure_bytes, figure_formats, new_figure, save_figure


@pytest.fixture(autouse=True)
def _close_figures() -> Iterator[None]:
    yield
    plt.close("all")


def _figure() -> Figure:
    fig, axes = new_figure(2, 2, width_in=5.0, height_in=3.5, squeeze=False)
    t = np.linspace(0.0, 10.0, 500)
    for k, ax in enumerate(axes.flat):
        ax.plot(t, 1e3 * np.sin(t + k), label=f"module {k}")
        ax.set_ylabel("dP [Pa]")
        ax.set_title(f"panel {k}: a long title that needs room", fontsize=7)
    axes[1][0].set_xlabel("Time [s]")
    fig.legend(loc="outside lower center", ncols=4)
    fig.suptitle("four panels")
    return fig


def _positions(fig: Figure) -> list[tuple[float, ...]]:
    return [tuple(np.round(ax.get_position().bounds, 12)) for ax in fig.axes]


def test_layout_runs_once_and_every_format_gets_its_positions(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls: list[list[tuple[float, ...]]] = []
    execute = ConstrainedLayoutEngine.execute

    def counted(self: ConstrainedLayoutEngine, fig: Figure) -> None:
        execute(self, fig)
        calls.append(_positions(fig))

    monkeypatch.setattr(ConstrainedLayoutEngine, "execute", counted)
    fig = _figure()
    before = _positions(fig)
    out = figure_formats(fig)
    assert list(out) == ["png", "svg"]
    assert len(calls) == 1  # the PNG's savefig laid it out; the SVG's did not again
    assert calls[0] != before  # the layout moved the axes (so the check above means something)
    assert _positions(fig) == calls[0]  # the SVG was drawn where the layout put the axes
    assert isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)  # restored


def test_png_is_the_one_savefig_writes_and_both_are_deterministic() -> None:
    alone = figure_bytes(_figure(), "png")  # a fresh figure's own savefig
    a, b = figure_formats(_figure()), figure_formats(_figure())
    assert a["png"] == alone
    assert a == b
    assert a["svg"].startswith(b"<?xml") and b"four panels" in a["svg"]


def test_the_svg_has_the_pngs_layout() -> None:
    """The SVG's axes frames sit where the PNG's layout put them: the same positions as a
    figure laid out by a PNG savefig, drawn as SVG without layout."""
    fig = _figure()
    figure_bytes(fig, "png")
    fig.set_layout_engine("none")
    expected = figure_bytes(fig, "svg")
    assert figure_formats(_figure())["svg"] == expected


def test_save_figure_writes_both_and_closes(tmp_path: Path) -> None:
    fig = _figure()
    paths = save_figure(fig, tmp_path / "f")
    assert [p.name for p in paths] == ["f.png", "f.svg"]
    assert paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert re.search(rb"<svg", paths[1].read_bytes())
    assert not plt.fignum_exists(fig.number)
