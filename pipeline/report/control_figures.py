"""Supp. Fig. 4a-d of the control study: closed-loop sway trajectories y / D against time.

Draws what :func:`pipeline.sim.control_study.run_study` computed (first seed of the
configuration); computes nothing new.

- 4a-c: every controller for model form 29a, 29b, 29c, one panel per noise level. 4b leaves
  PID out, as the source did, so the differences between the others can be seen.
- 4d: LLFF against the adaptive lateral line S(37) at the highest noise level (30 %).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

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
    "pid": "PID S(15)",
    "llff": "LLFF S(17)",
    "sliding": "sliding mode S(31)",
    "adaptive": "adaptive sliding S(33, 36)",
    "adaptive_ll": "adaptive lateral line S(37)",
}

FIGURE_NAMES = (
    "supp_fig4a_control_29a",
    "supp_fig4b_control_29b",
    "supp_fig4c_control_29c",
    "supp_fig4d_llff_vs_adaptive_ll",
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
    ax.set_title(f"noise and model error {noise:.0%} (seed {result.config.seeds[0]})")
    ax.axhline(0.0, color="k", lw=0.5)
    if legend:
        ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.12), ncol=len(curves))


def write_figures(result: StudyResult, figures_dir: str | Path) -> list[Path]:
    """Write Supp. Fig. 4a-d (PNG + SVG) into ``figures_dir``; returns the paths written."""
    out = Path(figures_dir)
    cfg = result.config
    fl = cfg.flow
    written: list[Path] = []
    for form, name in enumerate(FORM_NAMES):
        curves = [("pid", FORM_NONE), ("llff", FORM_NONE), ("sliding", form), ("adaptive", form)]
        if name == "29b":
            curves = curves[1:]
        levels = cfg.noise_levels
        fig, axes = new_figure(len(levels), 1, width_in=7.0, height_in=2.6 * len(levels))
        axes = np.atleast_1d(axes)
        for i, (ax, noise) in enumerate(zip(axes, levels, strict=True)):
            _panel(ax, result, curves, noise, legend=i == 0)
        fig.suptitle(
            f"Supp. Fig. 4{'abc'[form]}: station keeping, controllers modelling S({name})\n"
            f"oscillating flow {fl.amplitude_m_s:g} m/s at {fl.frequency_hz:g} Hz"
            + (" (PID left out)" if name == "29b" else "")
        )
        written += save_figure(fig, out / FIGURE_NAMES[form])
    noise = max(cfg.noise_levels)
    fig, ax = new_figure(1, 1, width_in=7.0, height_in=3.2)
    _panel(ax, result, [("llff", FORM_NONE), ("adaptive_ll", FORM_37)], noise, legend=True)
    fig.suptitle("Supp. Fig. 4d: lateral-line feedforward vs adaptive lateral line S(37)")
    written += save_figure(fig, out / FIGURE_NAMES[3])
    return written
