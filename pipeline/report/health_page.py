"""The campaign health page: can every trial's sensors, clocks and calibration be trusted?

One self-contained HTML page, ``REPORTS/health.html`` (docs/reports.md "Campaign health"),
from what the stages already wrote; it computes no new estimate:

- **module x time validity**, per ring: one heat map row per (trial, module), the fraction of
  the module's samples that are valid (``valid`` of ``PROCESSED/dynamic/<trial>.parquet``) in
  each time bin of :data:`BIN_S` seconds from the trial's first sample, with the module
  failures the dynamic stage recorded (its sidecar's ``failures``) listed under it, each
  analysed (:func:`failure_analysis`: what losing the module costs, and the stated F_y
  standard error before and after);
- **the clock check**, per trial and ring: the trial's own estimate of the pressure-minus-mocap
  clock offset with its standard error (``clock_offset_trial_rings`` of the dynamic sidecar,
  docs/dynamic-forces.md), against the estimate of the calibration the trial uses
  (``clock_offset_s`` +- ``clock_offset_se_s`` of the calibration JSON) and the offset the
  dynamic stage applied; trials whose attitude moves too slowly are not estimated, and said so;
- **calibration drift over the campaign**: every module's slope against the first calibration
  [%] and each calibration's clock offset, in manifest order, each calibration labelled with
  the number of trials it serves.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from matplotlib.colors import LinearSegmentedColormap
from matplotlib.figure import Figure

from pipeline import layout
from pipeline.config import Campaign
from pipeline.errors import StageError
from pipeline.io.atomic import write_text
from pipeline.io.calibration_json import read_calibration_doc
from pipeline.io.contracts import read_json_object
from pipeline.io.numbers import TABLE_CSS, format_spec
from pipeline.report.calibration_page import calibration_date
from pipeline.report.style import (
    CATEGORY_COLOURS,
    OKABE_ITO,
    embedded_png,
    module_colour,
    new_figure,
)

FloatArray = npt.NDArray[np.float64]

#: Width of a validity heat map's time bin [s].
BIN_S = 0.5
_NS = 1_000_000_000
#: Valid fraction 0 (vermillion, a failed module) to 1 (light blue-grey): lightness carries it,
#: so it reads under every colour-vision deficiency and in grey print.
VALID_CMAP = LinearSegmentedColormap.from_list(
    "validity", [OKABE_ITO["vermillion"], "#f2c48f", "#e8eef4"]
)
_CSS = (
    """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:1.5em auto;
max-width:1200px;color:#1f2328;line-height:1.4;padding:0 1em}
h2{border-bottom:1px solid #d0d7de;padding-bottom:.2em;margin-top:1.6em}
.summary{font-size:1.05em;padding:.6em 1em;border-radius:.4em;background:#f6f8fa;
border-left:.5em solid #6e7781} img{max-width:100%;height:auto} .muted{color:#656d76}
td.l,th.l{text-align:left}
"""
    + TABLE_CSS
)


@dataclass(frozen=True)
class TrialHealth:
    """What the stages recorded about one trial's sensors and clock."""

    name: str
    calibration: str
    t0_ns: int
    validity: dict[str, FloatArray]  # ring -> (modules, bins) valid fraction, NaN past the end
    modules: dict[str, list[int]]
    failures: list[dict[str, Any]]
    sidecar: dict[str, Any]


def validity_bins(
    t_ns: npt.NDArray[np.int64], valid: npt.NDArray[np.bool_], t0_ns: int, n_bins: int
) -> FloatArray:
    """Fraction of valid samples per :data:`BIN_S` bin from ``t0_ns``; NaN for an empty bin."""
    k = np.clip(((t_ns - t0_ns) / (BIN_S * _NS)).astype(np.int64), 0, n_bins - 1)
    n = np.bincount(k, minlength=n_bins).astype(np.float64)
    v = np.bincount(k, weights=valid.astype(np.float64), minlength=n_bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / n, np.nan)


def read_trial(processed: Path, name: str, calibration: str) -> TrialHealth:
    """A trial's validity per (ring, module, bin), failures and dynamic sidecar."""
    path = layout.dynamic_table(processed, name)
    try:
        d = pd.read_parquet(path, columns=["t_ns", "ring", "module", "valid"])
    except Exception as err:  # pyarrow raises several types for a missing or bad file
        raise StageError(f"{path}: cannot read the dynamic table: {err}") from err
    side = read_json_object(layout.dynamic_sidecar(path), "dynamic sidecar")
    t = d["t_ns"].to_numpy(dtype=np.int64)
    t0 = int(t.min()) if t.size else 0
    n_bins = max(1, int(math.ceil((int(t.max()) - t0) / (BIN_S * _NS))) if t.size else 1)
    validity: dict[str, FloatArray] = {}
    modules: dict[str, list[int]] = {}
    for ring, g in d.groupby("ring", sort=False):
        mods = sorted(int(m) for m in g["module"].unique())
        modules[str(ring)] = mods
        rows = []
        for m in mods:
            sel = g[g["module"] == m]
            rows.append(
                validity_bins(
                    sel["t_ns"].to_numpy(dtype=np.int64),
                    sel["valid"].to_numpy(dtype=bool),
                    t0,
                    n_bins,
                )
            )
        validity[str(ring)] = np.vstack(rows)
    failures = [f for f in side.get("failures") or [] if isinstance(f, dict)]
    return TrialHealth(name, calibration, t0, validity, modules, failures, side)


def validity_figure(trials: list[TrialHealth], ring: str) -> Figure:
    """Module x time validity of one ring: a band of rows per trial, one row per module."""
    rows: list[FloatArray] = []
    labels: list[tuple[float, str]] = []
    n_bins = max((t.validity[ring].shape[1] for t in trials if ring in t.validity), default=1)
    for t in trials:
        v = t.validity.get(ring)
        if v is None:
            continue
        start = len(rows)
        for r in v:
            rows.append(np.concatenate([r, np.full(n_bins - r.size, np.nan)]))
        labels.append((0.5 * (start + len(rows) - 1), t.name))
        rows.append(np.full(n_bins, np.nan))  # a blank row between trials
    grid = np.vstack(rows) if rows else np.full((1, 1), np.nan)
    fig, ax = new_figure(width_in=9.0, height_in=max(3.0, 0.05 * grid.shape[0] + 1.2))
    im = ax.imshow(
        grid,
        aspect="auto",
        interpolation="nearest",
        cmap=VALID_CMAP,
        vmin=0.0,
        vmax=1.0,
        extent=(0.0, n_bins * BIN_S, grid.shape[0] - 0.5, -0.5),
    )
    ax.set_yticks([y for y, _ in labels], [name for _, name in labels], fontsize=7)
    ax.grid(False)
    ax.set_xlabel("time from the trial's first sample [s]")
    ax.set_ylabel("trial (one row per module) [-]")
    bar = fig.colorbar(im, ax=ax, shrink=0.8)
    bar.set_label("valid fraction of the module's samples [-]")
    n_bad = sum(1 for t in trials for f in t.failures if f.get("ring") == ring)
    ax.set_title(
        f"{ring}: "
        + (
            "every module valid throughout every trial"
            if n_bad == 0 and np.nanmin(grid, initial=1.0) >= 1.0
            else f"{n_bad} module failure{'s' if n_bad != 1 else ''} recorded (dark cells)"
        ),
        fontsize=9,
    )
    return fig


def _cal_clock(cal: dict[str, Any]) -> tuple[float, float]:
    c, se = cal.get("clock_offset_s"), cal.get("clock_offset_se_s")
    return (
        float(c) if isinstance(c, int | float) else math.nan,
        float(se) if isinstance(se, int | float) else math.nan,
    )


def clock_table(trials: list[TrialHealth], cals: dict[str, dict[str, Any]]) -> pd.DataFrame:
    """One row per (trial, ring): the trial's own clock-offset estimate ± se [ms], the
    calibration's ± se [ms], the offset applied [ms], their difference in combined standard
    errors, and the check's word (docs/dynamic-forces.md)."""
    rows = []
    for t in trials:
        c, c_se = _cal_clock(cals.get(t.calibration, {}))
        applied = t.sidecar.get("clock_offset_s")
        per_ring = t.sidecar.get("clock_offset_trial_rings") or {}
        for ring in t.validity:
            got = per_ring.get(ring) if isinstance(per_ring, dict) else None
            est: dict[str, Any] = got if isinstance(got, dict) else {}
            o, se = est.get("offset_s"), est.get("se_s")
            if not isinstance(o, int | float):
                word, o, se = "not estimated (attitude too slow)", math.nan, math.nan
            elif est.get("at_edge"):
                word = "bound only (minimum at the search edge)"
            elif est.get("disagrees"):
                word = "disagrees with the calibration"
            else:
                word = "agrees"
            se = float(se) if isinstance(se, int | float) else math.nan
            z = (float(o) - c) / math.hypot(se, c_se) if math.isfinite(se + c_se) else math.nan
            rows.append(
                {
                    "trial": t.name,
                    "ring": ring,
                    "calibration": t.calibration,
                    "trial_offset_ms": 1e3 * float(o),
                    "trial_se_ms": 1e3 * se,
                    "calibration_offset_ms": 1e3 * c,
                    "calibration_se_ms": 1e3 * c_se,
                    "applied_ms": 1e3 * float(applied)
                    if isinstance(applied, int | float)
                    else math.nan,
                    "difference_in_se": z,
                    "check": word,
                }
            )
    return pd.DataFrame(rows)


def clock_figure(tab: pd.DataFrame) -> Figure:
    """Each trial's clock-offset estimate ±2 se per ring against its calibration's band."""
    trials = list(dict.fromkeys(tab["trial"]))
    rings = list(dict.fromkeys(tab["ring"]))
    fig, ax = new_figure(width_in=9.0, height_in=3.6)
    x = {t: i for i, t in enumerate(trials)}
    for t in trials:
        row = tab[tab["trial"] == t].iloc[0]
        c, se = row["calibration_offset_ms"], row["calibration_se_ms"]
        if math.isfinite(c):
            i = x[t]
            ax.fill_between(
                [i - 0.4, i + 0.4],
                c - 2 * np.nan_to_num(se),
                c + 2 * np.nan_to_num(se),
                color="0.85",
                lw=0,
                label="calibration ±2 se" if i == 0 else None,
            )
            ax.plot([i - 0.4, i + 0.4], [c, c], color="0.4", lw=1.0)
        a = row["applied_ms"]
        if math.isfinite(a):
            ax.plot(
                [x[t]],
                [a],
                "x",
                color="black",
                ms=6,
                label="applied by the dynamic stage" if x[t] == 0 else None,
            )
    for k, ring in enumerate(rings):
        sub = tab[(tab["ring"] == ring) & np.isfinite(tab["trial_offset_ms"])]
        dx = (k - 0.5 * (len(rings) - 1)) * 0.18
        ax.errorbar(
            [x[t] + dx for t in sub["trial"]],
            sub["trial_offset_ms"],
            yerr=2 * sub["trial_se_ms"].fillna(0.0),
            fmt="o",
            ms=4,
            capsize=2,
            color=CATEGORY_COLOURS[k % len(CATEGORY_COLOURS)],
            label=f"{ring}: trial estimate ±2 se",
        )
    missing = [
        t for t in trials if not np.isfinite(tab[tab["trial"] == t]["trial_offset_ms"]).any()
    ]
    for t in missing:
        ax.annotate(
            "n/e",
            (x[t], 0.02),
            xycoords=("data", "axes fraction"),
            ha="center",
            fontsize=7,
            color="0.35",
        )
    ax.set_xticks(range(len(trials)), trials, rotation=45, ha="right", fontsize=7)
    ax.set_xlim(-0.6, len(trials) - 0.4)
    ax.set_ylabel("pressure clock − mocap clock [ms]")
    ax.set_xlabel("trial (n/e: not estimated, attitude too slow) [-]")
    from pipeline.estimation.latency import DISAGREE_EARLY_S, DISAGREE_MIN_S, DISAGREE_SIGMAS

    n_dis = int((tab["check"] == "disagrees with the calibration").sum())
    n_est = int(np.isfinite(tab["trial_offset_ms"]).sum())
    ax.set_title(
        f"Clock check: {n_est} trial estimates (trial x ring), {n_dis} disagree with the "
        f"calibration (more than {DISAGREE_SIGMAS:g} combined se and {1e3 * DISAGREE_MIN_S:g} ms "
        f"later or {1e3 * DISAGREE_EARLY_S:g} ms earlier)",
        fontsize=9,
    )
    ax.legend(loc="upper left", fontsize=7, ncols=len(rings) + 2)
    return fig


def drift_over_campaign(
    campaign: Campaign, cals: dict[str, dict[str, Any]]
) -> tuple[Figure, pd.DataFrame] | None:
    """Every module's slope against the first calibration [%] and each calibration's clock
    offset [ms], in manifest order; None with fewer than one calibration JSON."""
    names = [c.name for c in campaign.calibrations if c.name in cals]
    if not names:
        return None
    served = {n: sum(1 for t in campaign.trials if t.calibration == n) for n in names}
    first = {(s["ring"], int(s["module"])): s for s in cals[names[0]]["sensors"]}
    rings = list(dict.fromkeys(str(s["ring"]) for s in cals[names[0]]["sensors"]))
    fig, axes = new_figure(1, len(rings) + 1, width_in=3.4 * (len(rings) + 1), height_in=3.2)
    x = np.arange(len(names))
    ticks = [f"{n}\n({served[n]} trials)" for n in names]
    rows = []
    for ax, ring in zip(axes[: len(rings)], rings, strict=True):
        for key, s0 in first.items():
            if key[0] != ring:
                continue
            ys = []
            for n in names:
                s = next(
                    (
                        q
                        for q in cals[n]["sensors"]
                        if q["ring"] == ring and int(q["module"]) == key[1]
                    ),
                    None,
                )
                a0, a = s0.get("slope_counts_per_pa"), (s or {}).get("slope_counts_per_pa")
                ok = isinstance(a0, int | float) and isinstance(a, int | float) and a0
                ys.append(100.0 * (float(a) / float(a0) - 1.0) if ok else math.nan)  # type: ignore[arg-type]
                rows.append({"calibration": n, "ring": ring, "module": key[1], "slope_pct": ys[-1]})
            ax.plot(
                x,
                ys,
                "o-",
                ms=4,
                lw=1.0,
                color=module_colour(float(s0.get("gamma_rad", 0.0))),
                label=f"m{key[1]}",
            )
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_xticks(x, ticks, fontsize=7)
        ax.set_xlim(-0.3, len(names) - 0.7)
        ax.set_title(ring, fontsize=9)
        ax.set_ylabel(f"slope against {names[0]} [%]")
        ax.set_xlabel("calibration (trials it serves) [-]")
        ax.legend(loc="best", fontsize=6, ncols=2)
    ax = axes[len(rings)]
    c = np.array([_cal_clock(cals[n]) for n in names])
    ax.errorbar(
        x, 1e3 * c[:, 0], yerr=2e3 * np.nan_to_num(c[:, 1]), fmt="o", capsize=3, color="black"
    )
    ax.set_xticks(x, ticks, fontsize=7)
    ax.set_xlim(-0.3, len(names) - 0.7)
    ax.set_title("clock offset ±2 se", fontsize=9)
    ax.set_ylabel("pressure clock − mocap clock [ms]")
    ax.set_xlabel("calibration (trials it serves) [-]")
    fig.suptitle("Calibration drift over the campaign", fontsize=10)
    return fig, pd.DataFrame(rows)


def failure_analysis(
    campaign: Campaign, processed: Path, reports: Path, trials: list[TrialHealth]
) -> pd.DataFrame:
    """One row per recorded module failure: when, what losing that module costs by the
    leave-one-out analysis of the robustness trial (observed and predicted from the geometry,
    ``REPORTS/tables/robustness_<trial>_<ring>.csv``; NaN without it), and the vehicle F_y
    standard error of the failed trial (``fy_se_n`` of its forces table) before and after the
    failure's start [N]: the cost the pipeline states for itself."""
    rob = layout.default_robustness_trial(campaign)
    rows = []
    for t in trials:
        se: FloatArray | None = None
        tf: npt.NDArray[np.int64] | None = None
        if t.failures:
            path = layout.forces_table(processed, t.name)
            try:
                f = pd.read_parquet(path, columns=["t_ns", "fy_se_n"])
                se, tf = f["fy_se_n"].to_numpy(float), f["t_ns"].to_numpy(np.int64)
            except Exception:  # no forces table (yet) or none with standard errors: not shown
                se = tf = None
        for fl in t.failures:
            ring, module = str(fl.get("ring", "")), fl.get("module")
            obs = pred = math.nan
            if rob is not None and isinstance(module, int):
                csv = layout.robustness_base(reports, "table", rob, ring).with_suffix(".csv")
                if csv.is_file():
                    r = pd.read_csv(csv)
                    hit = r[r["module"] == module]
                    if len(hit):
                        obs = float(hit["rms_dev_n"].iloc[0])
                        pred = float(hit["pred_rms_n"].iloc[0])
            start = fl.get("t_start_ns")
            before = after = math.nan
            if se is not None and tf is not None and isinstance(start, int):
                b, a = se[tf < start], se[tf >= start]
                before = float(np.nanmedian(b)) if np.isfinite(b).any() else math.nan
                after = float(np.nanmedian(a)) if np.isfinite(a).any() else math.nan
            end = fl.get("t_end_ns")
            rows.append(
                {
                    "trial": t.name,
                    "ring": ring,
                    "module": str(module),
                    "kind": str(fl.get("kind", "")),
                    "from [s]": (start - t.t0_ns) / _NS if isinstance(start, int) else math.nan,
                    "to [s]": (end - t.t0_ns) / _NS if isinstance(end, int) else math.nan,
                    "samples": str(fl.get("n_samples", "")),
                    f"losing it costs, observed on {rob} [N]": obs,
                    "predicted from the geometry [N]": pred,
                    "F_y se before [N]": before,
                    "F_y se after [N]": after,
                }
            )
    return pd.DataFrame(rows)


def _table(df: pd.DataFrame, fmt: dict[str, str], left: tuple[str, ...]) -> str:
    head = "".join(
        f"<th class='{'l' if c in left else ''}'>{html.escape(str(c))}</th>" for c in df.columns
    )
    body = []
    for _, r in df.iterrows():
        cells = []
        for c in df.columns:
            v = r[c]
            text = format_spec(v, fmt[c]) if c in fmt else str(v)
            cells.append(f"<td class='{'l' if c in left else ''}'>{html.escape(text)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def render_health(campaign: Campaign, processed: Path, reports: Path) -> str:
    """The whole page (module docstring); a missing dynamic table or sidecar, or a missing
    calibration JSON a trial uses, stops with one line naming it."""
    cals: dict[str, dict[str, Any]] = {}
    for c in campaign.calibrations:
        p = layout.calibration_json(processed, c.name)
        if p.is_file() or any(t.calibration == c.name for t in campaign.trials):
            cals[c.name] = read_calibration_doc(p)
    trials = [read_trial(processed, t.name, t.calibration) for t in campaign.trials]
    rings = list(dict.fromkeys(r for t in trials for r in t.validity))
    n_fail = sum(len(t.failures) for t in trials)
    clock = clock_table(trials, cals)
    n_dis = int((clock["check"] == "disagrees with the calibration").sum()) if len(clock) else 0
    n_est = int(np.isfinite(clock["trial_offset_ms"]).sum()) if len(clock) else 0
    answer = (
        f"{len(trials)} trials, {len(cals)} calibrations: "
        + (
            "no module failed"
            if n_fail == 0
            else f"{n_fail} module failure{'s' if n_fail > 1 else ''} in "
            + ", ".join(sorted({t.name for t in trials if t.failures}))
        )
        + f"; {n_est} clock estimates (trial x ring), "
        + (
            "all agree with their calibration"
            if n_dis == 0
            else f"{n_dis} disagree{'s' if n_dis == 1 else ''} with their calibration"
        )
        + "."
    )
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>Campaign health: {html.escape(campaign.name)}</title><style>{_CSS}</style>",
        "</head><body><p><a href='index.html'>← all reports (index)</a></p>",
        f"<h1>Campaign health: <code>{html.escape(campaign.name)}</code></h1>",
        f"<div class='summary'><b>{html.escape(answer)}</b></div>",
        "<h2>Which modules were valid when</h2>",
        "<p class='muted'>Per ring, one row per module of every trial: the fraction of its "
        f"samples that are valid in each {BIN_S:g} s bin (dark: failed, silent or without a "
        "pose; white: after the trial's end).</p>",
    ]
    for ring in rings:
        parts.append(embedded_png(validity_figure(trials, ring), f"validity of {ring}"))
    fails = failure_analysis(campaign, processed, reports, trials)
    if len(fails):
        parts += [
            "<p>Module failures the dynamic stage recorded (times from the trial's first "
            "sample), what losing that module costs the ring's force by the leave-one-out "
            "analysis (observed RMS deviation and its prediction from the ring geometry, "
            "Supp. Fig. 3), and the median standard error the forces stage states for the "
            "vehicle F_y before and after the failure starts:</p>",
            _table(
                fails,
                {c: ".2f" if "[N]" in c else ".1f" for c in fails.columns if "[" in c},
                ("trial", "kind"),
            ),
        ]
    else:
        parts.append("<p>No module failure was recorded in any trial.</p>")
    parts += [
        "<h2>Clock check: each trial against its calibration</h2>",
        "<p class='muted'>The trial's own estimate of the pressure-minus-mocap clock offset "
        "per ring, ±2 standard errors, against the estimate of the calibration it uses (grey "
        "band, ±2 se); the trial estimate is biased by the motion it measures and is a check "
        "for gross clock faults of 40 ms or more (docs/dynamic-forces.md). <i>applied</i> is "
        "the offset the dynamic stage used (0 when the calibration's is within 2 se of 0).</p>",
    ]
    if len(clock):
        parts.append(embedded_png(clock_figure(clock), "clock check"))
        parts.append(
            _table(
                clock.rename(
                    columns={
                        "trial_offset_ms": "trial [ms]",
                        "trial_se_ms": "se [ms]",
                        "calibration_offset_ms": "calibration [ms]",
                        "calibration_se_ms": "cal. se [ms]",
                        "applied_ms": "applied [ms]",
                        "difference_in_se": "difference [combined se]",
                    }
                ),
                {
                    "trial [ms]": ".1f",
                    "se [ms]": ".1f",
                    "calibration [ms]": ".1f",
                    "cal. se [ms]": ".1f",
                    "applied [ms]": ".1f",
                    "difference [combined se]": "+.1f",
                },
                ("trial", "ring", "calibration", "check"),
            )
        )
    parts.append("<h2>Calibration drift over the campaign</h2>")
    drift = drift_over_campaign(campaign, cals)
    if drift is None:
        parts.append("<p>No calibration JSON found.</p>")
    else:
        dates = ", ".join(
            f"{html.escape(n)} {html.escape(calibration_date(cals[n]))}"
            f" (<a href='calibration/{html.escape(n)}.html'>page</a>)"
            for n in cals
        )
        parts += [
            "<p class='muted'>Every module's slope against the first calibration [%] and each "
            "calibration's clock offset (±2 se), in manifest order; under each calibration the "
            f"number of trials it serves. Recorded: {dates}. Each calibration's page weighs "
            "its drift by its cost in newtons.</p>",
            embedded_png(drift[0], "calibration drift over the campaign"),
        ]
    parts.append("</body></html>\n")
    return "".join(parts)


def write_health_page(campaign: Campaign, processed: Path, reports: Path) -> Path:
    """Write ``REPORTS/health.html`` (atomically) and return its path."""
    out = layout.health_page(reports)
    write_text(out, render_health(campaign, processed, reports))
    return out
