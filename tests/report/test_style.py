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

from pipeline.report.style import (
    BINS_PER_PIXEL,
    change_indices,
    figure_bytes,
    figure_formats,
    minmax_indices,
    new_figure,
    save_figure,
)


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


def test_rendering_gives_the_figure_its_own_locators_and_title_placement_back() -> None:
    """freeze_for_draws undoes itself once the formats are drawn."""
    fig = _figure()
    fig.axes[0].set_title("placed by hand", y=1.1)
    locators = [type(a.get_major_locator()) for ax in fig.axes for a in (ax.xaxis, ax.yaxis)]
    auto = [ax._autotitlepos for ax in fig.axes]
    assert auto[0] is False and all(auto[1:])
    figure_formats(fig)
    assert [type(a.get_major_locator()) for ax in fig.axes for a in (ax.xaxis, ax.yaxis)] == (
        locators
    )
    assert [ax._autotitlepos for ax in fig.axes] == auto


def _walk(n: int, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return np.linspace(0.0, 60.0, n), np.cumsum(rng.normal(0.0, 1.0, n))


def test_minmax_keeps_every_bins_extremes_ends_and_gaps() -> None:
    x, y = _walk(100_000)
    y[20_000:20_500] = np.nan  # a gap: the line must break there
    y[70_000] = np.nan
    columns = 300
    keep = minmax_indices(x, [y], columns)
    assert keep.size < 4 * BINS_PER_PIXEL * columns + 10 < x.size
    assert keep[0] == 0 and keep[-1] == x.size - 1
    assert np.all(np.diff(keep) > 0)
    bins = BINS_PER_PIXEL * columns
    b = np.clip((x / 60.0 * bins).astype(int), 0, bins - 1)
    kept = np.zeros(x.size, dtype=bool)
    kept[keep] = True
    for j in range(bins):
        sel = (b == j) & np.isfinite(y)
        if sel.any():
            assert np.nanmax(y[sel & kept]) == np.nanmax(y[sel])
            assert np.nanmin(y[sel & kept]) == np.nanmin(y[sel])

    def runs(v: np.ndarray) -> int:  # runs of finite values: the line's pieces
        f = np.isfinite(v)
        return int(np.count_nonzero(f[1:] & ~f[:-1]) + f[0])

    assert runs(y[keep]) == runs(y) == 3


def test_minmax_returns_a_short_series_whole_and_joins_band_edges() -> None:
    x, y = _walk(500)
    np.testing.assert_array_equal(minmax_indices(x, [y], 300), np.arange(500))
    x, y = _walk(50_000)
    lo, hi = y - 1.0 - np.abs(np.sin(x)), y + 1.0
    both = minmax_indices(x, [lo, hi], 100)
    assert set(minmax_indices(x, [lo], 100)) <= set(both)
    assert set(minmax_indices(x, [hi], 100)) <= set(both)


def test_change_indices_draw_the_step_series_whole() -> None:
    rng = np.random.default_rng(1)
    n = rng.integers(4, 7, 5000).astype(float)
    n[rng.random(5000) < 0.97] = np.nan  # mostly one value, a few changes and gaps
    n = np.where(np.isnan(n), 6.0, n)
    n[100:140] = np.nan
    keep = change_indices(n)
    assert keep[0] == 0 and keep[-1] == n.size - 1 and keep.size < n.size / 5
    # the step (where="post") through the kept samples has every sample's value
    last = keep[np.searchsorted(keep, np.arange(n.size), side="right") - 1]
    np.testing.assert_array_equal(n[last], n)
