"""Supp. Fig. 4a-d of the control study: closed-loop sway trajectories y / D against time.

Draws what :func:`pipeline.sim.control_study.run_study` computed (first seed of the
configuration); computes nothing new.

- 4a-c: every controller for model form 29a, 29b, 29c, one row per noise level: left every
  controller on one scale (PID's error sets it), right the same without PID on the scale of
  the others, so they can be told apart (the source left PID out of 4b instead, which changed
  that figure's scale).
- 4d: LLFF against the adaptive lateral line S(37) at the highest noise level (30 %).
- ``supp_table1_control_sim``: Supp. Table 1 as a bar chart, the mean |y - y_d| / D of each
  controller per model form and noise level with its spread over the seeds as error bars
  (the population std of the table; PID's is 0: it uses no noisy sensor and no model, so every
  seed gives the same run, docs/control-sim.md).

Legends say what each controller is in words; the equation numbers of the supplement
(S(15), S(17), S(31), S(33)-S(36), S(37)) are in docs/control-sim.md.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from pipeline.report.style import CONTROLLER_COLOURS, OKABE_ITO, new_figure, save_figure
from pipeline.sim.control_study import CONTROLLERS, FORM_37, FORM_NONE, StudyResult
from pipeline.sim.sliding import FORM_NAMES

#: one colour and label per controller, the same in every panel
COLOURS = {
    "pid": CONTROLLER_COLOURS["pid"],
    "llff": CONTROLLER_COLOURS["llff"],
    "sliding": OKABE_ITO["bluish green"],
    "adaptive": OKABE_ITO["orange"],
    "adaptive_ll": OKABE_ITO["reddish purple"],
}
LABELS = {
    "pid": "PID",
    "llff": "lateral-line feedforward (LLFF)",
    "sliding": "sliding mode",
    "adaptive": "adaptive sliding mode",
    "adaptive_ll": "adaptive lateral line",
}

FIGURE_NAMES = (
    "supp_fig4a_control_29a",
    "supp_fig4b_control_29b",
    "supp_fig4c_control_29c",
    "supp_fig4d_llff_vs_adaptive_ll",
    "supp_table1_control_sim",
)


def _cell(result: StudyResult, controller: str, form: int, noise: float) -> int:
    c = result.cells
    seed = result.config.seeds[0]
    hit = np.flatnonzero(
        (c.controller == CONTROLLERS.index(controller))
        & (c.form == form)
        & np.isclose(c.noise, noise)
        & (c.seed == seed)
    )
    if hit.size != 1:
        raise ValueError(f"no unique cell for {controller}, form {form}, noise {noise}")
    return int(hit[0])


def _panel(
    ax: Axes, result: StudyResult, curves: list[tuple[str, int]], noise: float, legend: bool
) -> None:
    t = result.trajectories.t_s
    d = result.config.hull.diameter_m
    for controller, form in curves:
        i = _cell(result, controller, form, noise)
        ax.plot(
            t,
            result.trajectories.y_m[i] / d,
            color=COLOURS[controller],
            lw=1.0,
            label=LABELS[controller],
        )
    ax.set_xlabel("Time t [s]")
    ax.set_ylabel("Sway position y / D [-]")
    ax.set_title(f"{noise:.0%} sensor noise and model error", fontsize=9)
    ax.axhline(0.0, color="k", lw=0.5)
    if legend:
        ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.12), ncol=len(curves))


def _zoom_limit(result: StudyResult, curves: list[tuple[str, int]]) -> float:
    """Largest |y| / D of the given curves over every noise level: a zoom column's scale."""
    d = result.config.hull.diameter_m
    top = 0.0
    for noise in result.config.noise_levels:
        for controller, form in curves:
            i = _cell(result, controller, form, noise)
            top = max(top, float(np.nanmax(np.abs(result.trajectories.y_m[i]))) / d)
    return 1.1 * top if top > 0 else 1.0


#: short controller names for a title
SHORT = {
    "pid": "PID",
    "llff": "LLFF",
    "sliding": "sliding mode",
    "adaptive": "adaptive sliding",
    "adaptive_ll": "adaptive LL",
}


def table1_answer(table: Any) -> str:
    """The chart's answer in one line: per model form, the controller with the lowest mean
    |y - y_d| / D averaged over the noise levels, and whether one controller is the highest in
    every group (model form and noise level) that has more than one controller."""
    best = []
    for m in dict.fromkeys(table["model"]):
        sub = table[table["model"] == m]
        means = sub.groupby("controller")["mean_error_over_d"].mean()
        if len(means) > 1:
            best.append(f"S({m}) {SHORT.get(str(means.idxmin()), str(means.idxmin()))}")
    worst = set()
    for _, g in table.groupby(["model", "noise"]):
        if len(g) > 1:
            worst.add(str(g.loc[g["mean_error_over_d"].idxmax(), "controller"]))
    text = "lowest error: " + ", ".join(best)
    if len(worst) == 1:
        text += f"; {SHORT.get(next(iter(worst)), next(iter(worst)))} highest in every group"
    return text


def table1_figure(table: Any) -> Figure:
    """Supp. Table 1 as grouped bars: mean |y - y_d| / D [-] per controller (bars) for each
    model form and noise level (groups), error bars the spread over the seeds; log scale, so
    PID's tenfold larger error does not flatten the others. The title opens with
    :func:`table1_answer`."""
    groups = [(m, n) for m, n in dict.fromkeys(zip(table["model"], table["noise"], strict=True))]
    ctrls = [c for c in CONTROLLERS if c in set(table["controller"])]
    fig, ax = new_figure(width_in=9.0, height_in=3.8)
    w = 0.8 / max(len(ctrls), 1)
    for k, ctrl in enumerate(ctrls):
        xs, ys, es = [], [], []
        for g, (m, n) in enumerate(groups):
            hit = table[
                (table["model"] == m)
                & np.isclose(table["noise"], n)
                & (table["controller"] == ctrl)
            ]
            if len(hit):
                xs.append(g + (k - (len(ctrls) - 1) / 2) * w)
                ys.append(float(hit["mean_error_over_d"].iloc[0]))
                es.append(float(hit["mean_error_over_d_std"].iloc[0]))
        ax.bar(
            xs,
            ys,
            width=w,
            yerr=es,
            capsize=2,
            color=COLOURS[ctrl],
            label=LABELS[ctrl],
            error_kw={"lw": 0.8},
        )
    ax.set_yscale("log")
    ax.set_xticks(range(len(groups)), [f"S({m})\n{n:.0%} noise" for m, n in groups], fontsize=8)
    ax.set_xlabel("model form the controllers assume, and sensor noise and model error [-]")
    ax.set_ylabel("mean |y − y_d| / D [-] (log)")
    fig.legend(loc="outside lower center", ncols=5, fontsize=7)
    n = int(table["seeds"].max()) if "seeds" in table else 0
    ax.set_title(
        f"Supp. Table 1: {table1_answer(table)}\n"
        f"(error bars: the spread over {n} seeds; PID's is 0, no noisy sensor)",
        fontsize=9,
    )
    return fig


def write_figures(result: StudyResult, figures_dir: str | Path) -> list[Path]:
    """Write Supp. Fig. 4a-d and the Table 1 chart (PNG + SVG) into ``figures_dir``; returns
    the paths written."""
    out = Path(figures_dir)
    cfg = result.config
    fl = cfg.flow
    written: list[Path] = []
    for form, name in enumerate(FORM_NAMES):
        curves = [("pid", FORM_NONE), ("llff", FORM_NONE), ("sliding", form), ("adaptive", form)]
        levels = cfg.noise_levels
        fig, axes = new_figure(
            len(levels), 2, width_in=11.0, height_in=2.6 * len(levels) + 0.4, squeeze=False
        )
        zoom = _zoom_limit(result, curves[1:])
        for i, noise in enumerate(levels):
            _panel(axes[i][0], result, curves, noise, legend=False)
            _panel(axes[i][1], result, curves[1:], noise, legend=False)
            axes[i][1].set_ylim(-zoom, zoom)
            axes[i][1].set_title(f"{noise:.0%} noise, without PID (zoom)", fontsize=9)
        handles, labels = axes[0][0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=len(curves), fontsize=8)
        fig.suptitle(
            f"Supp. Fig. {4}{'abc'[form]}: station keeping with controllers that model "
            f"S({name}); oscillating flow {fl.amplitude_m_s:g} m/s at {fl.frequency_hz:g} Hz",
            fontsize=10,
        )
        written += save_figure(fig, out / FIGURE_NAMES[form])
    noise = max(cfg.noise_levels)
    fig, ax = new_figure(1, 1, width_in=7.0, height_in=3.2)
    _panel(ax, result, [("llff", FORM_NONE), ("adaptive_ll", FORM_37)], noise, legend=True)
    fig.suptitle("Supp. Fig. 4d: lateral-line feedforward against the adaptive lateral line")
    written += save_figure(fig, out / FIGURE_NAMES[3])
    written += save_figure(table1_figure(result.table), out / FIGURE_NAMES[4])
    return written
