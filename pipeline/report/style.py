"""One figure style for every plot, and atomic PNG + SVG output.

Colours: :data:`OKABE_ITO` for categories, :func:`module_colour` (a cyclic map of the azimuth)
for sensor modules; both checked for colour-blind readers by tests/report/test_palette.py.
Use :func:`new_figure` for a figure in the house style and :func:`save_figure` to write it as
``<base>.png`` and ``<base>.svg``. Axes always carry units: "Sway force F_y [N]".
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.axis import Axis  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.ticker import FixedLocator, Locator, NullLocator  # noqa: E402

from pipeline.io.atomic import write_bytes  # noqa: E402
from pipeline.report.colour_vision import lab_to_srgb, rgb_to_hex  # noqa: E402

IntArray = npt.NDArray[np.int64]

#: The Okabe-Ito palette of eight colours told apart by readers with any common colour-vision
#: deficiency (M. Okabe and K. Ito, "Color Universal Design (CUD): how to make figures and
#: presentations that are friendly to colorblind people", 2002/2008, jfly.uni-koeln.de/color),
#: for categories: controllers, force components, static against dynamic.
OKABE_ITO = {
    "black": "#000000",
    "orange": "#e69f00",
    "sky blue": "#56b4e9",
    "bluish green": "#009e73",
    "yellow": "#f0e442",
    "blue": "#0072b2",
    "vermillion": "#d55e00",
    "reddish purple": "#cc79a7",
}
#: Categories in the order they are given out (yellow last: thin lines of it vanish on white).
CATEGORY_COLOURS = tuple(
    OKABE_ITO[k]
    for k in (
        "blue",
        "vermillion",
        "bluish green",
        "orange",
        "reddish purple",
        "sky blue",
        "black",
        "yellow",
    )
)
#: Fixed colours for the usual controller labels (pipeline/report/trial_figures.py).
CONTROLLER_COLOURS = {
    "passive": OKABE_ITO["black"],
    "pid": OKABE_ITO["vermillion"],
    "llff": OKABE_ITO["blue"],
}

#: The cyclic azimuth map of the modules: an ellipse in CIE L*a*b* around the hull, light grey
#: at gamma = 0 (body +z, down), green at +pi/2 (starboard, as a ship's starboard light), dark
#: grey at pi (up), purple at 3 pi/2 (port). Its lightness swing and its yellow-blue swing (b*)
#: are what red-green dichromats keep, so modules stay apart for them
#: (tests/report/test_palette.py; chosen for the largest smallest CIEDE2000 difference between
#: the modules of 6- and 8-module rings under protanopia and deuteranopia).
AZIMUTH_L_CENTRE = 50.0
AZIMUTH_L_SWING = 20.0
AZIMUTH_A_SWING = 40.0
AZIMUTH_B_SWING = 50.0


def azimuth_lab(gamma_rad: float) -> tuple[float, float, float]:
    """CIE L*a*b* of the azimuth map at ``gamma_rad`` (period 2 pi)."""
    return (
        AZIMUTH_L_CENTRE + AZIMUTH_L_SWING * math.cos(gamma_rad),
        -AZIMUTH_A_SWING * math.sin(gamma_rad),
        AZIMUTH_B_SWING * math.sin(gamma_rad),
    )


def module_colour(gamma_rad: float) -> str:
    """Colour of a module at azimuth ``gamma_rad`` [rad] (the cyclic azimuth map): the same
    on every ring and in every figure."""
    return rgb_to_hex(lab_to_srgb(np.asarray(azimuth_lab(gamma_rad))))


def category_colour(index: int) -> str:
    """The ``index``-th category colour (0-based, Okabe-Ito)."""
    return CATEGORY_COLOURS[index % len(CATEGORY_COLOURS)]


RC: Any = {
    "figure.dpi": 110,
    "savefig.dpi": 150,
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "svg.hashsalt": "llpipe",  # deterministic SVG ids
    "svg.fonttype": "none",
}


def new_figure(
    nrows: int = 1, ncols: int = 1, width_in: float = 6.4, height_in: float = 4.0, **kw: Any
) -> tuple[Figure, Any]:
    """A figure in the house style and its axes (as ``plt.subplots`` returns them)."""
    with plt.rc_context(RC):
        fig, axes = plt.subplots(
            nrows, ncols, figsize=(width_in, height_in), layout="constrained", **kw
        )
    return fig, axes


def figure_bytes(fig: Figure, fmt: str) -> bytes:
    """The figure rendered as ``fmt`` (png or svg), without metadata that varies per run."""
    buf = io.BytesIO()
    meta = {"Software": None} if fmt == "png" else {"Date": None, "Creator": None}
    with plt.rc_context(RC):
        fig.savefig(buf, format=fmt, metadata=meta)
    return buf.getvalue()


def embedded_png(fig: Figure, alt: str) -> str:
    """An ``<img>`` element holding the figure as a base64 PNG (a self-contained page), laid
    out once (:func:`figure_formats`); closes the figure."""
    data = base64.b64encode(render_and_close(fig, ("png",))["png"]).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


#: rcParams under which ``Figure.set_layout_engine(None)`` removes the engine (with either of
#: them true it would install tight or constrained layout again)
_NO_AUTO_LAYOUT: Any = {"figure.autolayout": False, "figure.constrained_layout.use": False}


def lay_out(fig: Figure) -> None:
    """Run the figure's layout engine once, as a PNG savefig would (at ``savefig.dpi``).

    The same positions as savefig's own layout, without its extra pass: with a layout engine,
    savefig first draws the whole figure with rendering disabled (the layout runs at the start
    of that draw), then draws it again to render. Running the layout alone at the PNG's dpi
    leaves every artist where that first draw would, so the outputs are byte-identical
    (tests/report/test_style.py), and each figure is drawn once per format, not once more.
    """
    engine = fig.get_layout_engine()
    if engine is None:
        return
    dpi = fig.dpi
    with plt.rc_context(RC):
        fig.dpi = RC["savefig.dpi"]
        try:
            engine.execute(fig)
        finally:
            fig.dpi = dpi


def figure_formats(fig: Figure, fmts: tuple[str, ...] = ("png", "svg")) -> dict[str, bytes]:
    """The figure rendered in each of ``fmts`` (as :func:`figure_bytes`), laid out once.

    A savefig of a figure with a layout engine (constrained layout, :func:`new_figure`) first
    runs the layout (two passes over every axis' tight bounding box) and a draw with rendering
    disabled, then draws; those two cost more than the draw itself. Here the layout runs once
    (:func:`lay_out`, at the PNG's ``savefig.dpi``) and every format's savefig runs with no
    layout engine, so it only draws, at the positions that layout left (matplotlib's
    ``Figure.set_layout_engine``): every format shows the same layout. The figure's layout
    engine is restored afterwards. Less CPU than a savefig per format, and than one savefig
    laying out for all formats (``make bench``, "figures"); the PNG is the bytes a PNG savefig
    of the fresh figure writes (tests/report/test_style.py).
    """
    engine = fig.get_layout_engine()
    out: dict[str, bytes] = {}
    thaw: Callable[[], None] | None = None
    try:
        if engine is not None:
            lay_out(fig)
            with plt.rc_context(_NO_AUTO_LAYOUT):
                fig.set_layout_engine(None)
        thaw = freeze_for_draws(fig)
        for fmt in fmts:
            out[fmt] = figure_bytes(fig, fmt)
    finally:
        if thaw is not None:
            thaw()
        if engine is not None:
            fig.set_layout_engine(engine)
    return out


def freeze_for_draws(fig: Figure) -> Callable[[], None]:
    """Fix what every draw of the laid-out figure would compute again the same way; returns
    the function that undoes it.

    Each draw (one per format) runs every axis' tick locator and every axes' automatic title
    placement, which measures the y axis' tick labels once more; the layout ran both already
    (twice). With the figure laid out, both are settled: the tick locations are the ones
    the locator gives now (a locator depends on the view limits and the axis length in points,
    neither of which a draw changes, at any dpi), so each axis gets a fixed locator of them
    (once per shared group: shared axes share their locator); and each title is placed once,
    at the PNG's ``savefig.dpi``, and its automatic placement switched off (matplotlib's
    ``Axes._autotitlepos``, as ``set_title(y=...)`` does). The outputs are the bytes the draws
    would write without it (tests/report/test_style.py: the PNG a plain savefig writes, the
    SVG a draw without layout writes), at less CPU (``make bench``, "figures").
    """
    undo: list[Callable[[], None]] = []
    seen: set[int] = set()
    dpi = fig.dpi
    with plt.rc_context(RC):
        fig.dpi = RC["savefig.dpi"]
        try:
            for ax in fig.axes:
                for axis in (ax.xaxis, ax.yaxis):
                    ticker = axis.major
                    old = ticker.locator
                    if (
                        old is None
                        or id(ticker) in seen
                        or isinstance(old, FixedLocator | NullLocator)
                    ):
                        continue
                    seen.add(id(ticker))
                    default = axis.isDefault_majloc
                    axis.set_major_locator(FixedLocator(axis.get_majorticklocs().tolist()))
                    undo.append(partial(_restore_locator, axis, old, default))
            renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
            axes: list[Any] = fig.axes  # the private title placement (see above)
            for ax in axes:
                auto = ax._autotitlepos
                if auto is not None and not auto:
                    continue
                ax._update_title_position(renderer)
                ax._autotitlepos = False
                undo.append(partial(setattr, ax, "_autotitlepos", auto))
        finally:
            fig.dpi = dpi

    def thaw() -> None:
        for step in reversed(undo):
            step()

    return thaw


def _restore_locator(axis: Axis, locator: Locator, default: bool) -> None:
    axis.major.locator = locator
    axis.isDefault_majloc = default
    axis.stale = True


def write_formats(rendered: dict[str, bytes], base: str | Path) -> list[Path]:
    """Write each rendered format (:func:`figure_formats`) to ``<base>.<format>`` atomically."""
    base = Path(base)
    return [write_bytes(base.with_suffix(f".{fmt}"), data) for fmt, data in rendered.items()]


def render_and_close(fig: Figure, fmts: tuple[str, ...] = ("png", "svg")) -> dict[str, bytes]:
    """The figure rendered in each of ``fmts`` (:func:`figure_formats`); closes the figure."""
    try:
        return figure_formats(fig, fmts)
    finally:
        plt.close(fig)


def save_figure(fig: Figure, base: str | Path) -> list[Path]:
    """Write ``<base>.png`` and ``<base>.svg`` atomically (laid out once,
    :func:`figure_formats`) and close the figure."""
    return write_formats(render_and_close(fig), base)


#: bins per pixel column of :func:`minmax_indices` (two: a bin edge never splits a column's
#: extremes between bins that both reach the column)
BINS_PER_PIXEL = 2


def pixel_columns(width_in: float) -> int:
    """Pixel columns of ``width_in`` [in] at the PNG's ``savefig.dpi`` (an upper bound of an
    axes' plotting width inside a panel of that width)."""
    return int(math.ceil(width_in * RC["savefig.dpi"]))


def minmax_indices(x: npt.ArrayLike, ys: Sequence[npt.ArrayLike], columns: int) -> IntArray:
    """Indices of the samples a line plot of ``ys`` against ``x`` needs at ``columns`` pixel
    columns: the picture of the decimated lines is that of the full ones.

    ``x`` ascending; the range of x is cut into ``BINS_PER_PIXEL * columns`` equal bins, and
    within each bin and each run of finite values every series keeps its first, last, lowest
    and highest sample (the line's vertical extent in the column and its joins to the next),
    and the first sample of every gap (NaN: the line's break). A series of at most four
    samples per bin is returned whole. Several series (a band's lower and upper edge) share
    the union of their indices.
    """
    xv = np.asarray(x, dtype=np.float64)
    n = xv.size
    bins = BINS_PER_PIXEL * max(1, int(columns))
    if n <= 4 * bins:
        return np.arange(n, dtype=np.int64)
    lo, hi = float(np.nanmin(xv)), float(np.nanmax(xv))
    span = hi - lo if hi > lo else 1.0
    b = np.clip(((xv - lo) / span * bins).astype(np.int64), 0, bins - 1)
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    for y_in in ys:
        y = np.asarray(y_in, dtype=np.float64)
        finite = np.isfinite(y)
        # a run of finite values starts after every gap: its number, then the group key
        run = np.cumsum(~finite)
        key = run * bins + b
        idx = np.flatnonzero(finite)
        if idx.size == 0:
            continue
        k = key[idx]
        start = np.r_[True, k[1:] != k[:-1]]
        end = np.r_[k[1:] != k[:-1], True]
        keep[idx[start]] = True
        keep[idx[end]] = True
        order = idx[np.lexsort((y[idx], k))]  # by group, then by value
        ko = key[order]
        keep[order[np.r_[True, ko[1:] != ko[:-1]]]] = True  # lowest of each group
        keep[order[np.r_[ko[1:] != ko[:-1], True]]] = True  # highest
        gap = ~finite
        keep[gap & np.r_[True, finite[:-1]]] = True  # the first NaN of every gap
    return np.flatnonzero(keep).astype(np.int64)


def change_indices(y: npt.ArrayLike) -> IntArray:
    """Indices of a step series (``where="post"``) that draw it whole: the first sample, every
    sample whose value differs from the one before (NaN included), and the last."""
    v = np.asarray(y, dtype=np.float64)
    if v.size == 0:
        return np.zeros(0, dtype=np.int64)
    same = (v[1:] == v[:-1]) | (np.isnan(v[1:]) & np.isnan(v[:-1]))
    keep = np.r_[True, ~same]
    keep[-1] = True
    return np.flatnonzero(keep).astype(np.int64)


def shade_window(ax: Axes, window_ns: tuple[int, int], t0_ns: int, label: str) -> None:
    """Shade a time window [ns] on an axis whose x is seconds from ``t0_ns``, behind the data."""
    ax.axvspan(
        (window_ns[0] - t0_ns) * 1e-9,
        (window_ns[1] - t0_ns) * 1e-9,
        color="0.85",
        zorder=0,
        label=label,
    )
