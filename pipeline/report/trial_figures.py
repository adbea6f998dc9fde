"""Figures of the trial analysis: Supp. Fig. 7 (plate frequency vs amplitude).

Draws what :mod:`pipeline.stages.trials` computed; computes nothing new.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.report.style import module_colour, new_figure, save_figure

#: Fixed colours for the usual controller labels; others take the module palette in order.
CONTROLLER_COLOURS = {"passive": "#666666", "pid": "#d95f02", "llff": "#1b9e77"}
#: Marker per disturbance condition, in sorted label order.
DISTURBANCE_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
#: Marker size per controller (points): hollow markers of different sizes stay visible when
#: the groups of one disturbance coincide, as they should (same disturbance for every
#: controller).
CONTROLLER_ORDER = ("passive", "pid", "llff")
MARKER_SIZES = (12.0, 9.0, 6.0, 4.0)


def _order(label: str) -> int:
    key = label.lower()
    return CONTROLLER_ORDER.index(key) if key in CONTROLLER_ORDER else len(CONTROLLER_ORDER)


def controller_colour(label: str, others: list[str]) -> str:
    """Colour of a controller label: a fixed one for passive/PID/LLFF, else by position."""
    key = label.lower()
    if key in CONTROLLER_COLOURS:
        return CONTROLLER_COLOURS[key]
    return module_colour(2 + others.index(label) if label in others else 0)


def plot_plate_frequency_amplitude(groups: pd.DataFrame, base: str | Path) -> list[Path]:
    """Supp. Fig. 7: mean plate frequency vs mean amplitude per controller and disturbance.

    One point per (controller, disturbance) group with error bars of one standard deviation
    over the group's plate cycles in both frequency and amplitude. Groups without any cycle
    (plate at rest) are listed in the caption line under the axes instead of being drawn.

    Args:
        groups: table with ``controller``, ``disturbance``, ``n_cycles``,
            ``frequency_hz_mean``, ``frequency_hz_std``, ``amplitude_m_mean``,
            ``amplitude_m_std`` (as written by the trials stage).
        base: output path without suffix; writes ``<base>.png`` and ``<base>.svg``.

    Returns:
        The written paths.
    """
    fig, ax = new_figure(width_in=6.4, height_in=4.2)
    controllers = sorted(groups["controller"].astype(str).unique()) if len(groups) else []
    others = [c for c in controllers if c.lower() not in CONTROLLER_COLOURS]
    disturbances = sorted(groups["disturbance"].astype(str).unique()) if len(groups) else []
    resting: list[str] = []
    records = sorted(
        groups.to_dict("records"),
        key=lambda r: (str(r["disturbance"]), _order(str(r["controller"])), str(r["controller"])),
    )
    for row in records:
        c, d = str(row["controller"]), str(row["disturbance"])
        f, a = float(row["frequency_hz_mean"]), float(row["amplitude_m_mean"])
        if not (math.isfinite(f) and math.isfinite(a)):
            resting.append(f"{c}/{d}")
            continue
        fs = float(row["frequency_hz_std"])
        as_ = float(row["amplitude_m_std"])
        ax.errorbar(
            f,
            a * 1e3,
            xerr=fs if math.isfinite(fs) else None,
            yerr=as_ * 1e3 if math.isfinite(as_) else None,
            fmt=DISTURBANCE_MARKERS[disturbances.index(d) % len(DISTURBANCE_MARKERS)],
            color=controller_colour(c, others),
            markerfacecolor="none",
            markeredgewidth=1.6,
            markersize=MARKER_SIZES[min(_order(c), len(MARKER_SIZES) - 1)],
            capsize=3,
            label=f"{c}, {d} disturbance (n = {int(row['n_cycles'])} cycles)",
        )
    ax.set_xlabel("Mean plate frequency [Hz]")
    ax.set_ylabel("Mean plate root amplitude [mm]")
    ax.set_title("Wave generator plate: frequency vs amplitude (mean ± 1 std)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower left")
    else:
        ax.text(0.5, 0.5, "no plate oscillation found", ha="center", transform=ax.transAxes)
    if resting:
        ax.annotate(
            "plate at rest: " + ", ".join(resting),
            xy=(0.0, -0.16),
            xycoords="axes fraction",
            fontsize=7,
            color="#666666",
        )
    lo, hi = ax.get_ylim()
    ax.set_ylim(min(0.0, lo), hi)
    ax.set_xlim(left=min(0.0, float(np.min(ax.get_xlim()))))
    return save_figure(fig, base)
