"""One figure style for every plot, and atomic PNG + SVG output.

Use :func:`new_figure` for a figure in the house style and :func:`save_figure` to write it as
``<base>.png`` and ``<base>.svg``. Axes always carry units: "Sway force F_y [N]".
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pipeline.io.atomic import write_bytes  # noqa: E402

#: Colour per module position (index k-1), reused by every figure that shows modules.
MODULE_COLOURS = (
    "#1b9e77",
    "#d95f02",
    "#7570b3",
    "#e7298a",
    "#66a61e",
    "#e6ab02",
    "#a6761d",
    "#666666",
    "#1f78b4",
    "#b2df8a",
    "#fb9a99",
    "#cab2d6",
)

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


def module_colour(index: int) -> str:
    """Colour of module ``index`` (0-based)."""
    return MODULE_COLOURS[index % len(MODULE_COLOURS)]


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


def save_figure(fig: Figure, base: str | Path) -> list[Path]:
    """Write ``<base>.png`` and ``<base>.svg`` atomically and close the figure."""
    base = Path(base)
    paths = []
    try:
        for fmt in ("png", "svg"):
            paths.append(write_bytes(base.with_suffix(f".{fmt}"), figure_bytes(fig, fmt)))
    finally:
        plt.close(fig)
    return paths


def shade_window(ax: Axes, window_ns: tuple[int, int], t0_ns: int, label: str) -> None:
    """Shade a time window [ns] on an axis whose x is seconds from ``t0_ns``, behind the data."""
    ax.axvspan(
        (window_ns[0] - t0_ns) * 1e-9,
        (window_ns[1] - t0_ns) * 1e-9,
        color="0.85",
        zorder=0,
        label=label,
    )
