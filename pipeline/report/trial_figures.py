"""Figures of the trial analysis: Supp. Fig. 7 (plate frequency vs amplitude) and, per trial,
the vehicle force with its uncertainty band.

Draws what the trials stage wrote (``REPORTS/tables/trials.csv`` and
``supp_fig7_plate_frequency_amplitude.csv``, docs/reports.md "llpipe trials") over the forces
stage's tables; computes nothing new. :func:`write_trial_figures` is ``llpipe trial-figures``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pipeline import layout
from pipeline.config import Campaign
from pipeline.errors import StageError
from pipeline.estimation.trial_metrics import parse_iso_utc
from pipeline.io.numbers import format_float, format_spec, with_se
from pipeline.report.comparison_figures import write_comparison_figures
from pipeline.report.style import (
    CONTROLLER_COLOURS,
    OKABE_ITO,
    category_colour,
    change_indices,
    minmax_indices,
    new_figure,
    pixel_columns,
    save_figure,
    shade_window,
)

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
    return category_colour(3 + others.index(label) if label in others else 3)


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
    controllers = sorted(groups["controller"].astype(str).unique()) if len(groups) else []
    others = [c for c in controllers if c.lower() not in CONTROLLER_COLOURS]
    disturbances = sorted(groups["disturbance"].astype(str).unique()) if len(groups) else []
    resting: list[str] = []
    records = sorted(
        groups.to_dict("records"),
        key=lambda r: (str(r["disturbance"]), _order(str(r["controller"])), str(r["controller"])),
    )
    moving = [
        d
        for d in disturbances
        if any(
            str(r["disturbance"]) == d
            and math.isfinite(float(r["frequency_hz_mean"]))
            and math.isfinite(float(r["amplitude_m_mean"]))
            for r in records
        )
    ]
    # one panel per disturbance condition, each on its own scale: the controllers' points of
    # one condition lie close together and their error bars must be seen, not the gap between
    # the conditions
    fig, axes = new_figure(
        1,
        max(1, len(moving)),
        width_in=4.2 * max(1, len(moving)) + 0.8,
        height_in=4.2,
        squeeze=False,
    )
    panels = {d: axes[0][k] for k, d in enumerate(moving)}
    for row in records:
        c, d = str(row["controller"]), str(row["disturbance"])
        f, a = float(row["frequency_hz_mean"]), float(row["amplitude_m_mean"])
        if not (math.isfinite(f) and math.isfinite(a)):
            resting.append(f"{c}/{d}")
            continue
        fs = float(row["frequency_hz_std"])
        as_ = float(row["amplitude_m_std"])
        panels[d].errorbar(
            f,
            a,
            xerr=fs if math.isfinite(fs) else None,
            yerr=as_ if math.isfinite(as_) else None,
            fmt=DISTURBANCE_MARKERS[disturbances.index(d) % len(DISTURBANCE_MARKERS)],
            color=controller_colour(c, others),
            markerfacecolor="none",
            markeredgewidth=1.2,
            markersize=MARKER_SIZES[min(_order(c), len(MARKER_SIZES) - 1)],
            elinewidth=1.6,
            capsize=4,
            zorder=3,
            label=f"{c}, {d} disturbance (n = {int(row['n_cycles'])} cycles)",
        )
    for d, ax in panels.items():
        ax.set_xlabel("Mean plate frequency [Hz]")
        ax.set_ylabel("Mean plate root amplitude [m]")
        ax.set_title(f"disturbance {d!r}", fontsize=9)
        ax.margins(0.25)
        ax.legend(loc="best", fontsize=7)
    if not panels:
        ax = axes[0][0]
        ax.set_xlabel("Mean plate frequency [Hz]")
        ax.set_ylabel("Mean plate root amplitude [m]")
        ax.text(0.5, 0.5, "no plate oscillation found", ha="center", transform=ax.transAxes)
    fig.suptitle(
        "Wave generator plate per condition: frequency vs amplitude\n(mean ± 1 std over "
        "the cycles of the repeats; the controllers of one condition should coincide)",
        fontsize=9,
    )
    if resting:
        fig.text(0.01, 0.005, "plate at rest: " + ", ".join(resting), fontsize=7, color="#666666")
    return save_figure(fig, base)


@dataclass(frozen=True)
class FailureSpan:
    """A module failure the dynamic stage recorded (``failures`` of ``<trial>.offsets.json``).

    Attributes:
        ring: ring name. module: module number (1-based). kind: the failure kind (``rail``,
        ``silent``, ...). t_start_ns, t_end_ns: its first and last sample [ns].
    """

    ring: str
    module: int
    kind: str
    t_start_ns: int
    t_end_ns: int

    @property
    def label(self) -> str:
        """``ring1 m3 failed (rail)``."""
        return f"{self.ring} m{self.module} failed ({self.kind})"


def read_failure_spans(path: Path) -> list[FailureSpan]:
    """The failure intervals of a dynamic-stage sidecar (docs/contracts.md "dynamic")."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise StageError(f"{path}: cannot read JSON: {err}") from err
    spans = []
    for i, f in enumerate(doc.get("failures", []) if isinstance(doc, dict) else []):
        try:
            spans.append(
                FailureSpan(
                    str(f["ring"]),
                    int(f["module"]),
                    str(f.get("kind", "failed")),
                    int(f["t_start_ns"]),
                    int(f["t_end_ns"]),
                )
            )
        except (KeyError, TypeError, ValueError) as err:
            raise StageError(f"{path}: failures[{i}]: bad entry: {err}") from err
    return spans


#: Opacity of the +-2 se band: the band must be seen against its line (issue: 0.25 under a
#: 1.5 px line vanished).
BAND_ALPHA = 0.45
#: Width of a trial's force figure [in]
TRIAL_WIDTH_IN = 9.0
#: Colour and opacity of a failure interval, shaded on every panel.
FAILURE_COLOUR = OKABE_ITO["vermillion"]
FAILURE_ALPHA = 0.12


def _rings_of(forces: pd.DataFrame) -> list[str]:
    return [c[: -len("_n_valid")] for c in forces.columns if c.endswith("_n_valid")]


def trial_forces_figure(
    forces: pd.DataFrame,
    trial: str,
    window_ns: tuple[int, int] | None = None,
    failures: Sequence[FailureSpan] = (),
    ring_modules: Mapping[str, int] | None = None,
    rms_stated: tuple[float, float] | None = None,
) -> Figure:
    """The force figure of one trial (docs/reports.md "llpipe trial-figures").

    Panels, sharing the time axis [s from the first sample]: the dynamic vehicle F_y and F_z
    [N] with their +-2 standard-error bands; the band's half-width 2 se [N] of both on its own
    scale, so the uncertainty can be read; and the number of valid modules per ring [count],
    from the forces table's ``<ring>_n_valid``. The disturbance window is shaded grey and each
    recorded module failure in vermillion on every panel. The title opens with the answer:
    how large the force is, how uncertain, and what failed.

    Args:
        forces: the forces table (``t_ns``, ``fy_n``, ``fz_n``, optionally ``fy_se_n``,
            ``fz_se_n`` and ``<ring>_n_valid``; docs/contracts.md "forces").
        trial: trial name for the title.
        window_ns: the disturbance window [ns], shaded when given.
        failures: module failures to hatch (:func:`read_failure_spans`).
        ring_modules: modules per ring (the strip's full scale); default the largest count seen.
        rms_stated: the RMS of F_y over the disturbed part and its standard error [N] (the
            forces stage's ``trial_summary``): the title gives it rounded to its standard
            error; without it, the RMS over the whole trial to 2 significant figures.
    """
    rings = _rings_of(forces)
    has_se = "fy_se_n" in forces or "fz_se_n" in forces
    heights = [3.0, 3.0] + ([1.6] if has_se else []) + ([1.2] if rings else [])
    fig, axes = new_figure(
        len(heights),
        1,
        width_in=TRIAL_WIDTH_IN,
        height_in=0.8 * sum(heights) + 1.0,
        sharex=True,
        gridspec_kw={"height_ratios": heights},
    )
    axes = list(np.atleast_1d(axes))
    t = forces["t_ns"].to_numpy(dtype=np.int64)
    t0 = int(t[0]) if t.size else 0
    ts = (t - t0) * 1e-9
    # long series are drawn through the samples the pixel columns show (the same picture:
    # each column's first, last, lowest and highest; a step series at its changes)
    columns = pixel_columns(TRIAL_WIDTH_IN)
    colours = {"fy": OKABE_ITO["blue"], "fz": OKABE_ITO["bluish green"]}
    names = {"fy": "sway F_y", "fz": "heave F_z"}
    summary: list[str] = []
    for ax, comp in zip(axes[:2], ("fy", "fz"), strict=True):
        label = names[comp]
        if f"{comp}_n" not in forces:
            ax.text(
                0.5, 0.5, f"no {comp}_n in the forces table", ha="center", transform=ax.transAxes
            )
            ax.set_ylabel(f"{label} [N]")
            continue
        f = forces[f"{comp}_n"].to_numpy(dtype=np.float64)
        se_col = f"{comp}_se_n"
        if se_col in forces:
            se = forces[se_col].to_numpy(dtype=np.float64)
            lo, hi = f - 2 * se, f + 2 * se
            band = minmax_indices(ts, [lo, hi], columns)
            ax.fill_between(
                ts[band],
                lo[band],
                hi[band],
                color=colours[comp],
                alpha=BAND_ALPHA,
                lw=0,
                label="±2 se",
            )
        keep = minmax_indices(ts, [f], columns)
        ax.plot(ts[keep], f[keep], color=colours[comp], lw=0.6, label=label)
        rms = float(np.sqrt(np.nanmean(f**2))) if np.isfinite(f).any() else math.nan
        ax.set_ylabel(f"{label} [N]")
        ax.legend(loc="upper right", fontsize=7, ncols=2)
        if comp == "fy":
            summary.append(
                f"F_y RMS {with_se(*rms_stated)} N over the disturbed part"
                if rms_stated is not None
                else f"F_y RMS {format_float(rms, sig=2)} N"
            )
    if has_se:
        ax = axes[2]
        for comp in ("fy", "fz"):
            col = f"{comp}_se_n"
            if col not in forces:
                continue
            se = forces[col].to_numpy(dtype=np.float64)
            finite = se[np.isfinite(se)]
            med = float(np.median(finite)) if finite.size else math.nan
            keep = minmax_indices(ts, [se], columns)
            ax.plot(
                ts[keep],
                2 * se[keep],
                color=colours[comp],
                lw=0.9,
                label=f"{names[comp]}: median 2 se {format_float(2 * med, sig=2)} N",
            )
            if comp == "fy":
                summary.append(f"±2 se median {format_float(2 * med, sig=2)} N")
        # headroom above the traces for the legend (it covered the fy trace)
        top = max(
            (
                float(np.nanmax(2 * forces[c]))
                for c in ("fy_se_n", "fz_se_n")
                if c in forces and np.isfinite(forces[c]).any()
            ),
            default=1.0,
        )
        ax.set_ylim(0.0, 1.8 * top)
        ax.set_ylabel("2 se [N]")
        ax.set_title("Half-width of the bands above (2 standard errors)", fontsize=8, loc="left")
        ax.legend(loc="upper right", fontsize=7, ncols=2)
    if rings:
        ax = axes[-1]
        full = dict(ring_modules or {})
        top = 0
        for i, ring in enumerate(rings):
            n = forces[f"{ring}_n_valid"].to_numpy(dtype=np.float64)
            k = full.get(ring, int(np.nanmax(n)) if np.isfinite(n).any() else 0)
            top = max(top, k)
            steps = change_indices(n)
            ax.step(
                ts[steps],
                n[steps],
                where="post",
                color=category_colour(4 + i),
                lw=1.2,
                label=f"{ring} (of {k})",
                ls=("-", "--", ":")[i % 3],
            )
        ax.set_ylim(-0.3, top + 0.5)
        ax.set_yticks(range(0, top + 1, max(1, top // 3)))
        ax.set_ylabel("valid modules\n[count]")
        ax.legend(loc="lower right", fontsize=7, ncols=len(rings))
    for ax in axes:
        if window_ns is not None:
            shade_window(ax, window_ns, t0, "disturbance window")
        for fs in failures:
            ax.axvspan(
                (fs.t_start_ns - t0) * 1e-9,
                (fs.t_end_ns - t0) * 1e-9,
                facecolor=FAILURE_COLOUR,
                alpha=FAILURE_ALPHA,
                edgecolor=FAILURE_COLOUR,
                lw=1.0,
                zorder=0.5,
                label=fs.label if ax is axes[0] else None,
            )
    if failures:
        axes[0].legend(loc="upper right", fontsize=7, ncols=2)
        summary.append(
            "; ".join(
                f"{fs.label} {format_spec((fs.t_start_ns - t0) * 1e-9, '.1f')}–"
                f"{format_spec((fs.t_end_ns - t0) * 1e-9, '.1f')} s"
                for fs in failures
            )
        )
    else:
        summary.append("no module failed")
    axes[-1].set_xlabel("time from the first sample [s]")
    fig.suptitle(f"Trial {trial}: " + ", ".join(summary), fontsize=10)
    return fig


def plot_trial_forces(
    forces: pd.DataFrame,
    trial: str,
    base: str | Path,
    window_ns: tuple[int, int] | None = None,
    failures: Sequence[FailureSpan] = (),
    ring_modules: Mapping[str, int] | None = None,
    rms_stated: tuple[float, float] | None = None,
) -> list[Path]:
    """Write :func:`trial_forces_figure` as ``<base>.png`` and ``<base>.svg``; the paths."""
    fig = trial_forces_figure(forces, trial, window_ns, failures, ring_modules, rms_stated)
    return save_figure(fig, base)


def stated_rms(forces_table: Path) -> tuple[float, float] | None:
    """(RMS of F_y, its standard error) [N] over the disturbed part, from the forces stage's
    sidecar ``trial_summary.fy`` (docs/dynamic-forces.md); None when it has none."""
    side = layout.forces_sidecar(forces_table)
    try:
        fy = json.loads(side.read_text(encoding="utf-8"))["trial_summary"]["fy"]
        rms, se = float(fy["rms_n"]), float(fy["rms_se_n"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return (rms, se) if math.isfinite(rms) and math.isfinite(se) else None


def _read_csv(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    if not path.is_file():
        raise StageError(f"{path}: missing (run `llpipe trials` first)")
    try:
        df = pd.read_csv(path, keep_default_na=False, na_values=[""])
    except (OSError, ValueError) as err:
        raise StageError(f"{path}: cannot read CSV: {err}") from err
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise StageError(f"{path}: missing column {missing[0]!r}")
    return df


def _read_forces(path: Path, trial: str) -> pd.DataFrame:
    if not path.is_file():
        raise StageError(f"{path}: missing forces table of trial {trial!r} (run `llpipe forces`)")
    try:
        return pd.read_parquet(path)
    except Exception as err:  # pyarrow raises several types for a bad file
        raise StageError(f"{path}: cannot read Parquet: {err}") from err


def disturbance_window_ns(row: Mapping[Hashable, Any], path: Path) -> tuple[int, int]:
    """A trials-table row's disturbance window as epoch times [ns]: ``log_start_utc`` plus
    ``window_start_s`` / ``window_end_s`` (seconds from the log's first sample)."""
    try:
        t0 = parse_iso_utc(str(row["log_start_utc"]))
        a, b = float(str(row["window_start_s"])), float(str(row["window_end_s"]))
    except (KeyError, ValueError) as err:
        raise StageError(f"{path}: trial {row.get('trial')!r}: bad window: {err}") from err
    return t0 + round(a * 1e9), t0 + round(b * 1e9)


def write_trial_figures(
    campaign: Campaign, processed: Path, reports: Path, trial_names: list[str] | None = None
) -> list[Path]:
    """Draw Supp. Fig. 7 and every trial's force figure from the trials stage's tables.

    Args:
        campaign: the loaded manifest (which trials, where their forces are).
        processed: the PROCESSED folder; reads ``forces/<trial>.parquet``.
        reports: the REPORTS folder; reads ``tables/``, writes ``figures/`` (pipeline/layout.py).
        trial_names: draw only these trials' force figures (default: every trial of the
            trials table).

    Returns:
        The written paths.

    Raises:
        StageError: when a table is missing or malformed, or a trial is not in the trials
            table (names the file).
    """
    plate_base = layout.TRIAL_TABLES[2]
    plate_csv = layout.table_files(layout.trial_table(reports, plate_base))[0]
    plate = _read_csv(
        plate_csv,
        ("controller", "disturbance", "n_cycles", "frequency_hz_mean", "amplitude_m_mean"),
    )
    trials_csv = layout.table_files(layout.trial_table(reports, layout.TRIAL_TABLES[0]))[0]
    table = _read_csv(trials_csv, ("trial", "log_start_utc", "window_start_s", "window_end_s"))
    rows = {str(r["trial"]): r for r in table.to_dict("records")}
    names = trial_names or list(rows)
    written = plot_plate_frequency_amplitude(plate, reports / "figures" / layout.TRIAL_FIGURES[0])
    windows = {n: disturbance_window_ns(r, trials_csv) for n, r in rows.items()}
    if trial_names is None:  # the comparison needs every trial
        written += write_comparison_figures(campaign, processed, reports, table, windows)
    for name in names:
        if name not in rows:
            raise StageError(f"{trials_csv}: no row for trial {name!r} (rerun `llpipe trials`)")
        campaign.trial(name)  # must be a trial of the manifest
        forces = _read_forces(layout.forces_table(processed, name), name)
        sidecar = layout.dynamic_sidecar(layout.dynamic_table(processed, name))
        failures = read_failure_spans(sidecar) if sidecar.is_file() else []
        written += plot_trial_forces(
            forces,
            name,
            layout.trial_forces_figure(reports, name),
            windows[name],
            failures,
            {r.name: r.n_modules for r in campaign.vehicle.rings},
            stated_rms(layout.forces_table(processed, name)),
        )
    return written
