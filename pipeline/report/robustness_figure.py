"""Supp. Fig. 3: a ring's sway force with all modules and with each module removed.

Left: the all-module force (thick line) and one dash-dotted line per removed module, coloured
by module (:func:`pipeline.report.style.module_colour`), over time [s] from the first sample.
Right: the ring seen from behind (looking forward along body +x): body +y (starboard) to the
right, +z (down) down, each module at its azimuth gamma (from +z towards +y), labelled with
its number, angle and verdict. If the flow direction is known it is drawn as an arrow.

Draws what :func:`pipeline.stages.robustness.analyse` returned; computes nothing new.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from pipeline.report.style import module_colour, new_figure, save_figure
from pipeline.stages.robustness import RobustnessResult, output_base


def _ring_panel(ax: Axes, result: RobustnessResult, flow_rad: float | None) -> None:
    th = np.linspace(0.0, 2.0 * math.pi, 361)
    ax.plot(np.sin(th), -np.cos(th), color="0.3", lw=1.5)
    for m in result.modules:
        y, z = math.sin(m.gamma_rad), math.cos(m.gamma_rad)
        c = module_colour(m.gamma_rad)
        ax.plot([y], [-z], "o", ms=9, color=c, mec="k", zorder=3)
        ax.text(
            1.55 * y,
            -1.55 * z,
            f"m{m.module}\n{math.degrees(m.gamma_rad):.0f}°\n{m.verdict}",
            ha="center",
            va="center",
            fontsize=7,
            color=c,
        )
    # body axes at the centre: gamma = 0 at +z (down), increasing towards +y (starboard)
    ax.annotate("", xy=(0.0, -0.5), xytext=(0.0, 0.0), arrowprops={"arrowstyle": "->"})
    ax.annotate("", xy=(0.5, 0.0), xytext=(0.0, 0.0), arrowprops={"arrowstyle": "->"})
    ax.text(0.05, -0.52, "+z", fontsize=7, va="top")
    ax.text(0.5, 0.05, "+y", fontsize=7, ha="center", va="bottom")
    arc = np.linspace(0.0, math.radians(60.0), 30)
    ax.plot(0.3 * np.sin(arc), -0.3 * np.cos(arc), color="0.4", lw=0.8)
    ax.text(0.2, -0.22, "γ", fontsize=8, color="0.3")
    ax.text(
        0.0,
        -2.35,
        "+y starboard, +z down;\nγ from +z towards +y",
        fontsize=7,
        ha="center",
        va="top",
        color="0.3",
    )
    if flow_rad is not None:
        uy, uz = math.sin(flow_rad), -math.cos(flow_rad)
        ax.annotate(
            "",
            xy=(-1.6 + 0.45 * uy, 2.0 + 0.45 * uz),
            xytext=(-1.6 - 0.45 * uy, 2.0 - 0.45 * uz),
            arrowprops={"arrowstyle": "-|>", "color": "tab:blue", "lw": 1.5},
        )
        ax.text(-0.95, 2.0, "flow", color="tab:blue", fontsize=7, va="center")
    ax.set_xlim(-2.3, 2.3)
    ax.set_ylim(-2.9, 2.5)
    ax.set_aspect("equal")
    ax.set_axis_off()
    ax.set_title(f"{result.ring}: module azimuth γ\n(seen from behind)", fontsize=8)


def _rms_text(x: float) -> str:
    return "0" if x < 1e-9 else f"{x:.2g}"


def draw(result: RobustnessResult, flow_rad: float | None = None) -> Figure:
    """The Supp. Fig. 3 figure of one ring and trial.

    Args:
        result: the leave-one-out analysis.
        flow_rad: direction the flow goes to in the ring plane, as an azimuth from +z
            towards +y [rad], if known; drawn as an arrow on the ring diagram.
    """
    fig, (ax, ring_ax) = new_figure(
        1, 2, width_in=9.5, height_in=4.8, gridspec_kw={"width_ratios": [3.0, 1.25]}
    )
    t_s = (result.t_ns - result.t_ns[0]) * 1e-9
    ax.plot(t_s, result.fy_all_n, color="k", lw=2.6, label=f"all {len(result.modules)} modules")
    for m, fy in zip(result.modules, result.fy_removed_n, strict=True):
        ax.plot(
            t_s,
            fy,
            ls="-.",
            lw=1.1,
            color=module_colour(m.gamma_rad),
            label=(
                f"without m{m.module} ({math.degrees(m.gamma_rad):.0f}°): "
                f"{m.verdict}, RMS dev. {_rms_text(m.rms_dev_n)} N"
            ),
        )
    ax.set_xlabel("Time t [s]")
    ax.set_ylabel(f"Sway force F_y on {result.ring} [N]")
    ax.set_title(
        f"{result.trial}, {result.ring}: all-module fit ({result.full_modes} modes) vs "
        f"leave-one-out fits ({result.modules[0].n_modes} modes)"
    )
    fig.legend(loc="outside lower center", fontsize=7, ncols=3)
    _ring_panel(ring_ax, result, flow_rad)
    return fig


def write_figure(
    result: RobustnessResult, reports: Path, flow_rad: float | None = None
) -> list[Path]:
    """Write ``REPORTS/figures/supp_fig3_robustness_<trial>_<ring>.{png,svg}``."""
    base = output_base(reports, "figure", result.trial, result.ring)
    return save_figure(draw(result, flow_rad), base)
