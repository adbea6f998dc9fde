"""The experimental comparison of the controllers: did LLFF beat PID, and by how much?

Two figures, drawn by ``llpipe trial-figures`` from the trials stage's table and the ingested
poses (docs/reports.md "Experimental comparison"):

- **Station keeping** per disturbance condition, ``figures/station_keeping_<disturbance>``:
  the sway error ``(y - y_d) / D`` over the disturbance window of every repeat of every
  controller (passive, PID, LLFF), time from the window start [s]. ``y_d`` follows the trials
  stage's rule (:func:`pipeline.estimation.trial_metrics.reference_position`).
- **Controller comparison**, ``figures/controller_comparison``: per condition, each repeat's
  mean ``|y - y_d| / D`` as a dot, the mean over repeats with its 95 % t interval
  (:func:`pipeline.estimation.repeat_stats.t_interval`), and in the panel title the improvement
  of LLFF over PID with its 95 % bootstrap interval
  (:func:`pipeline.estimation.repeat_stats.improvement_interval`). Trials with a module failure
  are drawn hollow and left out of the statistics, as in the comparison table.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from matplotlib.figure import Figure

from pipeline import layout
from pipeline.config import Campaign
from pipeline.errors import StageError
from pipeline.estimation.repeat_stats import LEVEL, improvement_interval, t_interval
from pipeline.estimation.trial_metrics import improvement_pct, reference_position
from pipeline.io.numbers import format_float
from pipeline.report.style import CONTROLLER_COLOURS, category_colour, new_figure, save_figure

FloatArray = npt.NDArray[np.float64]

#: The controllers in the order they are drawn; other labels follow in sorted order.
ORDER = ("passive", "pid", "llff")
#: Names on the figures.
NAMES = {"passive": "passive", "pid": "PID", "llff": "LLFF"}
#: Horizontal spread of the repeats' dots around their controller's position.
JITTER = 0.12


@dataclass(frozen=True)
class Trace:
    """One trial's sway error over its disturbance window.

    Attributes:
        trial, controller, disturbance: from the trials table.
        t_s: time from the window start [s].
        error_over_d: ``(y - y_d) / D`` [-] (NaN where the pose is invalid).
        failed: a module failed in this trial (``sensor_failures`` not empty).
    """

    trial: str
    controller: str
    disturbance: str
    t_s: FloatArray
    error_over_d: FloatArray
    failed: bool


def _key(label: str) -> tuple[int, str]:
    k = label.lower()
    return (ORDER.index(k) if k in ORDER else len(ORDER), k)


def _colour(label: str, others: list[str]) -> str:
    k = label.lower()
    return CONTROLLER_COLOURS.get(k) or category_colour(3 + others.index(label))


def _failed(row: Mapping[Hashable, Any]) -> bool:
    v = row.get("sensor_failures", "")
    return isinstance(v, str) and v.strip() != ""


def controller_comparison_figure(trials: pd.DataFrame) -> Figure:
    """Each repeat's mean tracking error per controller and condition, with intervals."""
    dists = sorted(trials["disturbance"].astype(str).unique())
    fig, axes = new_figure(
        1, max(1, len(dists)), width_in=4.0 * max(1, len(dists)) + 0.6, height_in=4.4
    )
    axes = list(np.atleast_1d(axes))
    labels = sorted(trials["controller"].astype(str).unique(), key=_key)
    others = [c for c in labels if c.lower() not in CONTROLLER_COLOURS]
    failed_handles: list[Any] = []
    for ax, dist in zip(axes, dists, strict=False):
        here = trials[trials["disturbance"].astype(str) == dist]
        vals: dict[str, FloatArray] = {}
        for x, ctrl in enumerate(labels):
            sel = here[here["controller"].astype(str) == ctrl]
            if sel.empty:
                continue
            ok = ~sel.apply(lambda r: _failed(r.to_dict()), axis=1).astype(bool)
            v = sel["mean_error_over_d"].to_numpy(dtype=np.float64)
            colour = _colour(ctrl, others)
            n = len(v)
            dx = np.linspace(-JITTER, JITTER, n) if n > 1 else np.zeros(1)
            ok_a = ok.to_numpy()
            ax.plot(x + dx[ok_a], v[ok_a], "o", color=colour, ms=6, zorder=3)
            if (~ok_a).any():
                ax.plot(
                    x + dx[~ok_a],
                    v[~ok_a],
                    "o",
                    mfc="none",
                    mec=colour,
                    ms=7,
                    zorder=3,
                    label="module failed (left out)",
                )
            good = v[ok_a & np.isfinite(v)]
            vals[ctrl.lower()] = good
            if good.size:
                m = float(np.mean(good))
                lo, hi = t_interval(good)
                ax.hlines(m, x - 0.3, x + 0.3, color=colour, lw=2.0, zorder=2)
                if np.isfinite(lo):
                    ax.errorbar(
                        x + 0.32,
                        m,
                        yerr=[[m - lo], [hi - m]],
                        color=colour,
                        capsize=4,
                        lw=1.2,
                        fmt="none",
                    )
        ax.set_xticks(range(len(labels)), [NAMES.get(c.lower(), c) for c in labels])
        ax.set_xlim(-0.6, len(labels) - 0.4)
        ax.set_ylim(bottom=0.0)
        ax.set_ylabel("mean |y − y_d| / D [-]")
        ax.set_xlabel("dots: repeats; bar: mean with its 95 % t interval")
        ax.set_title(f"{dist} disturbance\n{_answer(vals)}", fontsize=9)
        handles, names = ax.get_legend_handles_labels()
        if handles and not failed_handles:
            failed_handles.append(handles[0])
    if failed_handles:  # under the panels: inside one it touched the PID interval
        fig.legend(
            failed_handles, ["module failed (left out)"], loc="outside lower center", fontsize=7
        )
    fig.suptitle("Did lateral-line feedforward (LLFF) hold station better than PID?", fontsize=10)
    return fig


def _answer(vals: Mapping[str, FloatArray]) -> str:
    """``LLFF 82 % better than PID (95 % CI 75 to 88 %)`` from the repeats' mean errors."""
    pid, llff = vals.get("pid"), vals.get("llff")
    if pid is None or llff is None or not (pid.size and llff.size):
        return "no PID and LLFF repeats to compare"
    imp = improvement_pct(float(np.mean(pid)), float(np.mean(llff)))
    lo, hi = improvement_interval(pid, llff)
    word = "better" if imp >= 0 else "worse"
    ci = (
        f"{100 * LEVEL:.0f} % CI {format_float(lo, sig=3)} to {format_float(hi, sig=3)} %"
        if np.isfinite(lo)
        else "too few repeats for an interval"
    )
    return f"LLFF {format_float(abs(imp), sig=3)} % {word} than PID\n({ci}, bootstrap)"


def station_keeping_figure(traces: Sequence[Trace], disturbance: str) -> Figure:
    """The sway error of every repeat of every controller under one disturbance condition."""
    fig, ax = new_figure(width_in=8.0, height_in=3.8)
    labels = sorted({t.controller for t in traces}, key=_key)
    others = [c for c in labels if c.lower() not in CONTROLLER_COLOURS]
    seen: set[str] = set()
    for tr in sorted(traces, key=lambda t: (_key(t.controller), t.trial)):
        name = NAMES.get(tr.controller.lower(), tr.controller)
        first = tr.controller not in seen
        seen.add(tr.controller)
        ax.plot(
            tr.t_s,
            tr.error_over_d,
            color=_colour(tr.controller, others),
            lw=0.9,
            alpha=0.85,
            ls=":" if tr.failed else "-",
            label=(f"{name} (each repeat)" if first else None),
        )
        if tr.failed:
            ax.plot(
                [],
                [],
                color=_colour(tr.controller, others),
                ls=":",
                label=f"{tr.trial}: module failed",
            )
    ax.axhline(0.0, color="0.3", lw=0.6)
    ax.set_xlabel("time from the start of the disturbance window [s]")
    ax.set_ylabel("sway error (y − y_d) / D [-]")
    means = []
    for c in labels:
        v = [
            float(np.nanmean(np.abs(t.error_over_d)))
            for t in traces
            if t.controller == c and not t.failed
        ]
        if v:
            means.append(f"{NAMES.get(c.lower(), c)} {format_float(float(np.mean(v)), sig=3)}")
    ax.set_title(
        f"Station keeping, {disturbance} disturbance: mean |y − y_d| / D " + ", ".join(means),
        fontsize=9,
    )
    # under the axes: inside, it covered the traces
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", fontsize=7, ncols=4)
    return fig


def load_trace(
    campaign: Campaign, processed: Path, row: Mapping[Hashable, Any], window_ns: tuple[int, int]
) -> Trace:
    """A trial's sway error over its window from its ingested poses and quiet window."""
    from pipeline.stages.trials import TrialInputs, read_quiet_window

    name = str(row["trial"])
    trial = campaign.trial(name)
    inputs = TrialInputs.locate(campaign, trial, processed)
    if not inputs.aligned.is_file():
        raise StageError(f"{inputs.aligned}: missing (run `llpipe ingest`)")
    try:
        cols = pd.read_parquet(inputs.aligned, columns=None).columns
        want = [c for c in ("ring", "t_ns", "pose_valid", "y_m", "setpoint_y_m") if c in cols]
        table = pd.read_parquet(inputs.aligned, columns=want)
    except Exception as err:  # pyarrow raises several types for a bad file
        raise StageError(f"{inputs.aligned}: cannot read Parquet: {err}") from err
    rows = table[table["ring"].astype(str) == campaign.vehicle.rings[0].name]
    t = rows["t_ns"].to_numpy(dtype=np.int64)
    y = rows["y_m"].to_numpy(dtype=np.float64).copy()
    y[~rows["pose_valid"].to_numpy(dtype=bool)] = np.nan
    sp = (
        rows["setpoint_y_m"].to_numpy(dtype=np.float64)
        if "setpoint_y_m" in rows
        else np.full(t.size, np.nan)
    )
    quiet = read_quiet_window(inputs.offsets)
    inside = (t >= window_ns[0]) & (t <= window_ns[1])
    ref = reference_position(y, sp, inside, quiet.mask(t))
    if ref is None:
        raise StageError(f"{inputs.aligned}: trial {name!r} has no reference position")
    y_d = ref[1]
    e = (y - y_d) / campaign.vehicle.diameter_m
    return Trace(
        name,
        str(row["controller"]),
        str(row["disturbance"]),
        (t[inside] - window_ns[0]) * 1e-9,
        e[inside],
        _failed(row),
    )


def write_comparison_figures(
    campaign: Campaign,
    processed: Path,
    reports: Path,
    table: pd.DataFrame,
    windows: Mapping[str, tuple[int, int]],
) -> list[Path]:
    """Both figures from the trials table (``table``) and each trial's window [ns]."""
    written = save_figure(controller_comparison_figure(table), layout.comparison_figure(reports))
    rows = table.to_dict("records")
    for dist in sorted(table["disturbance"].astype(str).unique()):
        traces = [
            load_trace(campaign, processed, r, windows[str(r["trial"])])
            for r in rows
            if str(r["disturbance"]) == dist
        ]
        written += save_figure(
            station_keeping_figure(traces, dist), layout.station_keeping_figure(reports, dist)
        )
    return written
