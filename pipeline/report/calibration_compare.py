"""The previous calibration drawn beside this one: slopes, offsets, loop widths and lag curve.

One figure for the calibration page (docs/calibration.md "The report page"): per ring a column
of three panels, the slope [counts/Pa], the offset [counts] (in the ring's unit for a ring
logged in a pressure unit, :mod:`pipeline.report.units`) and the hysteresis loop width [Pa]
of every module, this calibration as filled dots and the previous one as hollow dots beside
them, each with its +-2 standard-error bar (a 95 % interval); a width the calibration could not
identify is drawn as its upper bound, a down-pointing triangle. A last panel overlays the two
residual-against-lag curves of the latency estimates, each above its own minimum (their levels
differ; the curvature locates the lag), with their estimates. Computes no fit:
every number is a stored coefficient of the two calibration JSONs (docs/contracts.md).
"""

from __future__ import annotations

import math
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from pipeline.report.style import OKABE_ITO, RC
from pipeline.report.units import in_unit, ring_unit

#: (JSON key, standard-error key, axis label) of the coefficient panels, top to bottom.
PANELS = (
    ("slope_counts_per_pa", "slope_se_counts_per_pa", "slope [counts/Pa]"),
    ("offset_counts", "offset_se_counts", "offset [counts]"),
    ("hysteresis_width_pa", "hysteresis_width_se_pa", "loop width [Pa]"),
)
NOW_COLOUR = OKABE_ITO["blue"]
PREVIOUS_COLOUR = OKABE_ITO["vermillion"]
#: Horizontal shift of the two calibrations' dots of one module [module numbers].
SHIFT = 0.15


def _value(s: dict[str, Any], key: str) -> float:
    v = s.get(key)
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else math.nan


def coefficient_points(
    doc: dict[str, Any], ring: str, key: str, se_key: str
) -> tuple[list[int], list[float], list[float], list[bool]]:
    """(modules, values, standard errors, is-an-upper-bound) of one coefficient on one ring;
    for a width that is ``not identified`` the value is its bound and the flag is true."""
    mods, vals, ses, bound = [], [], [], []
    for s in doc["sensors"]:
        if s["ring"] != ring:
            continue
        v, se, ub = _value(s, key), _value(s, se_key), False
        if key == "hysteresis_width_pa" and s.get("hysteresis_width_status") == "not identified":
            v, se, ub = _value(s, "hysteresis_width_bound_pa"), math.nan, True
        mods.append(int(s["module"]))
        vals.append(v)
        ses.append(se)
        bound.append(ub)
    return mods, vals, ses, bound


def _draw(ax: Any, pts: tuple[list[int], list[float], list[float], list[bool]], **kw: Any) -> None:
    mods, vals, ses, bound = pts
    x = np.asarray(mods, dtype=np.float64) + kw.pop("dx")
    y, e = np.asarray(vals), 2.0 * np.nan_to_num(np.asarray(ses), nan=0.0)
    ub = np.asarray(bound, dtype=bool)
    colour, filled, label = kw["colour"], kw["filled"], kw["label"]
    face = colour if filled else "white"
    if (~ub).any():
        ax.errorbar(
            x[~ub],
            y[~ub],
            yerr=e[~ub],
            fmt="o",
            ms=5,
            mfc=face,
            mec=colour,
            color=colour,
            capsize=2,
            lw=1.0,
            label=label,
        )
    if ub.any():
        ax.plot(x[ub], y[ub], "v", ms=6, mfc=face, mec=colour, ls="none", label=f"{label}: bound")


def comparison_figure(
    doc: dict[str, Any], previous: dict[str, Any], lag: tuple[Any, Any] | None = None
) -> Figure:
    """This calibration (filled) against ``previous`` (hollow), per ring and coefficient, and
    with ``lag`` = (this, previous) residual-against-lag curves (``calibration_page.lag_curve``
    results or None) a panel overlaying them; in the house style (``style.RC``)."""
    with plt.rc_context(RC):
        return _comparison_figure(doc, previous, lag)


def _comparison_figure(
    doc: dict[str, Any], previous: dict[str, Any], lag: tuple[Any, Any] | None
) -> Figure:
    rings = list(dict.fromkeys(str(s["ring"]) for s in doc["sensors"]))
    panels = [p for p in PANELS if any(p[0] in s for s in doc["sensors"])]
    has_lag = lag is not None and any(c is not None for c in lag)
    nrows = len(panels) + (1 if has_lag else 0)
    fig = plt.figure(figsize=(max(6.4, 3.6 * len(rings)), 2.3 * nrows), layout="constrained")
    grid = fig.add_gridspec(nrows, len(rings))
    now, before = str(doc["calibration"]), str(previous["calibration"])
    for j, ring in enumerate(rings):
        for i, (key, se_key, label) in enumerate(panels):
            ylabel = in_unit(label, ring_unit(doc["sensors"], ring))
            ax = fig.add_subplot(grid[i, j])
            _draw(
                ax,
                coefficient_points(previous, ring, key, se_key),
                dx=-SHIFT,
                colour=PREVIOUS_COLOUR,
                filled=False,
                label=f"previous ({before})",
            )
            _draw(
                ax,
                coefficient_points(doc, ring, key, se_key),
                dx=SHIFT,
                colour=NOW_COLOUR,
                filled=True,
                label=f"this ({now})",
            )
            ax.set_ylabel(ylabel)
            ax.set_xlabel(f"{ring} module [-]")
            mods = coefficient_points(doc, ring, key, se_key)[0]
            ax.set_xticks(mods)
            if i == 0:
                ax.set_title(ring)
            if i == 0 and j == len(rings) - 1:
                ax.legend(loc="best", fontsize=7)
    if has_lag and lag is not None:
        ax = fig.add_subplot(grid[nrows - 1, :])
        for curve, doc_i, colour, ls, who in (
            (lag[1], previous, PREVIOUS_COLOUR, "--", f"previous ({before})"),
            (lag[0], doc, NOW_COLOUR, "-", f"this ({now})"),
        ):
            if curve is None:
                continue
            x, y, _ = curve
            y = np.asarray(y, dtype=np.float64)
            # above its own minimum: the two calibrations' residual levels differ, their
            # curvature (what locates the lag) is what is compared
            y = y - np.nanmin(y) if np.isfinite(y).any() else y
            ax.plot(1e3 * np.asarray(x), y, ls, color=colour, lw=1.5, label=who)
            c = doc_i.get("clock_offset_s")
            if isinstance(c, int | float):
                ax.axvline(1e3 * float(c), color=colour, ls=ls, lw=0.8)
        ax.set_xlabel("lag: pressure clock − mocap clock [ms]")
        key = next((c[2] for c in lag if c is not None), "residual_rms_counts")
        ax.set_ylabel(f"residual RMS − its minimum [{key.rsplit('_', 1)[-1]}]")
        ax.legend(loc="best", fontsize=7)
    fig.suptitle(f"{now} against the previous calibration {before} (error bars ±2 se)", fontsize=10)
    return fig
