"""Supp. Fig. 6: module pressures of a (passive) trial at each processing step.

(a) ``supp_fig6a_total_pressure_<trial>``: calibrated total pressure dP_k (``dp_pa``);
(b) ``supp_fig6b_static_removed_<trial>``: after static removal, dP_k - dP_s,k;
(c) ``supp_fig6c_hysteresis_removed_<trial>``: after hysteresis removal (``dynamic_dp_pa``).

Small multiples: one panel per module of every ring (rows: modules, columns: rings), on one
pressure scale, in the module's azimuth colour (:func:`pipeline.report.style.module_colour`),
ring 1 solid, ring 2 dashed (further rings dotted, dash-dotted); in (b) and (c) each panel
also gives the module's quiet-window mean, the hysteresis offset (b) that (c) removes.
Samples that are not valid (a failed module, no pose) are left out, and the quiet window of
the offsets sidecar, if present, is shaded. A long series is drawn through the samples its
pixel columns show (:func:`pipeline.report.style.minmax_indices`: each column's first, last,
lowest and highest), the picture of the whole series.
Input: one dynamic table (docs/contracts.md "dynamic"); nothing is recomputed.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from pipeline import layout
from pipeline.config import load_campaign
from pipeline.errors import StageError
from pipeline.io.contracts import read_dynamic
from pipeline.report.style import (
    minmax_indices,
    module_colour,
    new_figure,
    pixel_columns,
    save_figure,
    shade_window,
)
from pipeline.stages.dynamic import offsets_path

FloatArray = npt.NDArray[np.float64]

LINESTYLES: tuple[Literal["-", "--", ":", "-."], ...] = ("-", "--", ":", "-.")
#: Width of one ring's column of panels [in]
PANEL_WIDTH_IN = 4.6

PANELS = (
    ("supp_fig6a_total_pressure", "total", "(a) Calibrated total pressure"),
    ("supp_fig6b_static_removed", "static_removed", "(b) After static (hydrostatic) removal"),
    ("supp_fig6c_hysteresis_removed", "dynamic", "(c) After hysteresis-offset removal"),
)


def _series(rows: pd.DataFrame, kind: str) -> FloatArray:
    if kind == "total":
        x = rows["dp_pa"].to_numpy(dtype=np.float64)
    elif kind == "static_removed":
        x = (rows["dp_pa"] - rows["static_dp_pa"]).to_numpy(dtype=np.float64)
    else:
        x = rows["dynamic_dp_pa"].to_numpy(dtype=np.float64)
    return np.where(rows["valid"].to_numpy(dtype=bool), x, np.nan)


def _ring_inset(ax: Axes, gammas: dict[int, float]) -> None:
    inset = ax.inset_axes((1.04, 0.0, 0.24, 0.42))  # right of the axes, under the legend
    circle = np.linspace(0, 2 * np.pi, 100)
    inset.plot(np.sin(circle), np.cos(circle), color="0.5", linewidth=0.8)
    for module, g in sorted(gammas.items()):
        # seen from behind: y (starboard) right, z (down) down -> plot (sin g, -cos g)
        inset.plot(np.sin(g), -np.cos(g), "o", color=module_colour(g), markersize=5)
        inset.annotate(
            str(module),
            (1.35 * np.sin(g), -1.35 * np.cos(g)),
            ha="center",
            va="center",
            fontsize=6,
        )
    inset.set_xlim(-1.7, 1.7)
    inset.set_ylim(-1.7, 1.7)
    inset.set_aspect("equal")
    inset.set_xticks([])
    inset.set_yticks([])
    inset.grid(False)
    inset.set_title("modules\n(from behind)", fontsize=6)
    for spine in inset.spines.values():
        spine.set_visible(False)


def _quiet_mean(t_ns: npt.NDArray[np.int64], y: FloatArray, quiet_ns: tuple[int, int]) -> float:
    sel = (t_ns >= quiet_ns[0]) & (t_ns <= quiet_ns[1]) & np.isfinite(y)
    return float(np.mean(y[sel])) if sel.any() else float("nan")


def build_figures(
    table: pd.DataFrame, trial: str, quiet_ns: tuple[int, int] | None = None
) -> dict[str, Figure]:
    """The three figures keyed by their file base name (``supp_fig6a_total_pressure_<trial>``).

    Small multiples: one panel per module (rows, by module number) and ring (columns), all on
    one pressure scale, each module in its azimuth colour; with the quiet window, each panel of
    (b) and (c) also draws the module's quiet-window mean as a dashed line with its value [Pa]
    (in (b) those are the hysteresis offsets the next step removes; in (c) they are zero)."""
    need = ("t_ns", "ring", "module", "gamma_rad", "dp_pa", "static_dp_pa", "dynamic_dp_pa")
    missing = [c for c in (*need, "valid") if c not in table.columns]
    if missing:
        raise StageError(f"dynamic table of {trial!r}: missing column(s) {', '.join(missing)}")
    if table.empty:
        raise StageError(f"dynamic table of {trial!r}: no rows")
    rings = list(dict.fromkeys(table["ring"].astype(str)))
    t0 = int(table["t_ns"].min())
    modules = sorted(int(m) for m in table["module"].unique())
    figures: dict[str, Figure] = {}
    for base, kind, title in PANELS:
        fig, axes = new_figure(
            len(modules),
            len(rings),
            width_in=PANEL_WIDTH_IN * len(rings) + 0.6,
            height_in=1.05 * len(modules) + 1.2,
            squeeze=False,
            sharex=True,
            sharey=True,
        )
        for c, ring in enumerate(rings):
            rows_r = table[table["ring"] == ring]
            for r, module in enumerate(modules):
                ax = axes[r][c]
                rows = rows_r[rows_r["module"] == module].sort_values("t_ns")
                if quiet_ns is not None:
                    shade_window(ax, quiet_ns, t0, "quiet window (offsets)")
                if rows.empty:
                    ax.text(0.5, 0.5, "no samples", ha="center", transform=ax.transAxes)
                    continue
                g = float(rows["gamma_rad"].iloc[0])
                t_ns = rows["t_ns"].to_numpy(dtype=np.int64)
                y = _series(rows, kind)
                t_s = (t_ns - t0) * 1e-9
                # the samples the panel's pixel columns show (the same picture)
                keep = minmax_indices(t_s, [y], pixel_columns(PANEL_WIDTH_IN))
                ax.plot(
                    t_s[keep],
                    y[keep],
                    linestyle=LINESTYLES[c % len(LINESTYLES)],
                    color=module_colour(g),
                    linewidth=0.7,
                    label=f"{ring} m{module}",
                )
                if quiet_ns is not None and kind != "total":
                    q = _quiet_mean(t_ns, y, quiet_ns)
                    if np.isfinite(q):
                        ax.axhline(q, color="black", ls="--", lw=0.8, label="quiet-window mean")
                        ax.text(
                            0.99,
                            0.95,
                            f"quiet mean {int(round(q)):+d} Pa" if round(q) else "quiet mean 0 Pa",
                            ha="right",
                            va="top",
                            fontsize=7,
                            transform=ax.transAxes,
                        )
                ax.set_title(
                    f"{ring} m{module} (γ {np.rad2deg(g):.0f}°)", fontsize=7, loc="left", pad=2
                )
                ax.set_ylabel("dP [Pa]", fontsize=7)
                if r == len(modules) - 1:
                    ax.set_xlabel("Time from first sample [s]")
        handles: list[Line2D | Patch] = []
        if quiet_ns is not None:
            handles.append(Patch(color="0.85", label="quiet window (offsets)"))
            if kind != "total":
                handles.append(Line2D([], [], color="black", ls="--", label="quiet-window mean"))
        if handles:
            fig.legend(handles=handles, loc="outside lower center", ncols=2, fontsize=7)
        fig.suptitle(f"{title}: trial {trial}, every module on one scale", fontsize=10)
        figures[f"{base}_{trial}"] = fig
    return figures


def write_pressure_figures(
    dynamic_path: str | Path,
    reports: str | Path,
    trial: str | None = None,
    campaign_path: str | Path | None = None,
) -> list[Path]:
    """Write Supp. Fig. 6a/b/c (PNG + SVG) of one dynamic table under ``REPORTS/figures``.

    With ``campaign_path``, every ring of the table must be a ring of the manifest.
    """
    dynamic_path = Path(dynamic_path)
    table = read_dynamic(dynamic_path, need=()).to_frame()
    name = trial or dynamic_path.stem
    if campaign_path is not None:
        known = load_campaign(campaign_path, check_logs=False).vehicle.ring_names
        extra = sorted(set(table["ring"].astype(str)) - set(known))
        if extra:
            raise StageError(f"{dynamic_path}: ring(s) {', '.join(extra)} not in the manifest")
    quiet: tuple[int, int] | None = None
    side = offsets_path(dynamic_path)
    if side.is_file():
        try:
            w = json.loads(side.read_text(encoding="utf-8"))["quiet_window"]
            quiet = (int(w["t_start_ns"]), int(w["t_end_ns"]))
        except (ValueError, KeyError, TypeError) as err:
            raise StageError(f"{side}: bad quiet_window: {err}") from err
    paths: list[Path] = []
    for base, fig in build_figures(table, name, quiet).items():
        paths += save_figure(fig, layout.figures_dir(Path(reports)) / base)
    return paths
