"""The calibration report: one self-contained HTML page per calibration, plus its tables/figure.

Consumes a calibration JSON (docs/contracts.md "calibrate") and the ingest folder of its log;
computes no new fit: the points are the logged counts inside the stored holds, their abscissa
is the stored per-hold dP_s of each module, and the line is the stored slope and offset.

The page shows, top to bottom: an overall badge and summary (green = every module fine, amber =
something needs a look, red = a module failed); the flags in plain words; Supp. Tables 2 and 3
(gamma, slope, offset, R^2 per ring) with standard errors and residuals; every module's fit
(counts vs dP_s with the line and R^2, Supp. Fig. 5 style) and its residuals over time; the
attitude timeline with the holds shaded; Supp. Table 4 (hold orientations in degrees); the
drift of every coefficient against the previous calibration of the campaign, weighed by its
cost in newtons on the trials served (:func:`drift_needs_look`), and the previous calibration
drawn beside this one (:mod:`pipeline.report.calibration_compare`); provenance.

Files written besides the page (docs/calibration.md, REPORTS layout):
``REPORTS/tables/supp_table2_<name>`` (first ring), ``supp_table3_<name>`` (second ring, if
any), ``supp_table4_<name>`` (.csv, .md) and ``REPORTS/figures/supp_fig5_<name>`` (.png, .svg;
ring 1, sensor 4 as in the source, or the ring's last sensor if it has fewer).
"""

from __future__ import annotations

import base64
import html
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd
from matplotlib.figure import Figure

from pipeline.errors import StageError
from pipeline.io.atomic import write_text
from pipeline.io.calibration_json import read_calibration_doc
from pipeline.io.contracts import read_ingest_table
from pipeline.io.numbers import TABLE_CSS, column_scale, degrees, format_spec
from pipeline.io.provenance import file_sha256, versions
from pipeline.io.tables import write_table
from pipeline.physics.sensor import at_rail
from pipeline.report.calibration_compare import comparison_figure
from pipeline.report.calibration_cost import drift_costs, typical_pressures
from pipeline.report.style import (
    OKABE_ITO,
    embedded_png,
    minmax_indices,
    module_colour,
    new_figure,
    pixel_columns,
    render_and_close,
    write_formats,
)
from pipeline.report.units import COUNTS, in_unit, reading_word, ring_unit

FloatArray = npt.NDArray[np.float64]

#: Drift against the previous calibration that asks for a look: relative slope change [-].
DRIFT_SLOPE_REL = 0.02
#: ... and offset change [counts].
DRIFT_OFFSET_COUNTS = 10.0
#: A slope drift beyond the review limits whose cost in newtons on the trials the calibration
#: serves (:mod:`pipeline.report.calibration_cost`, an upper bound) is below this does not
#: need a look [N]: a third of the force standard error of the example campaign's trials
#: (about 0.3 N), a bias that moves a +-2 se interval's coverage from 95 % to no less than 94 %.
#: An offset drift costs 0 N (each trial's quiet window zeroes it) and never needs a look.
COST_LOOK_N = 0.1
#: Points drawn per hold and module in the fit plots (evenly spaced, deterministic).
POINTS_PER_HOLD = 120
#: Supp. Fig. 5 shows sensor 4 of ring 1.
FIG5_MODULE = 4

_NS = 1_000_000_000
_BADGE = {"ok": ("ok", "fine"), "flagged": ("warn", "needs a look"), "failed": ("bad", "failed")}
_CSS = (
    """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:1.5em auto;
max-width:1200px;color:#1f2328;line-height:1.4;padding:0 1em}
h1{margin-bottom:.2em} h2{border-bottom:1px solid #d0d7de;padding-bottom:.2em;margin-top:1.6em}
td.l,th.l{text-align:left} td code{white-space:normal;overflow-wrap:anywhere}
.badge{display:inline-block;border-radius:1em;padding:.05em .7em;font-weight:600;color:#fff;
font-size:.85em}
.ok{background:#1a7f37}.warn{background:#bf8700}.bad{background:#cf222e}.na{background:#6e7781}
.summary{font-size:1.05em;padding:.6em 1em;border-radius:.4em;background:#f6f8fa;
border-left:.5em solid #6e7781}
.summary.ok{border-color:#1a7f37;background:#dafbe1}.summary.warn{border-color:#bf8700;
background:#fff8c5}.summary.bad{border-color:#cf222e;background:#ffebe9}
.summary.ok,.summary.warn,.summary.bad{color:#1f2328}
img{max-width:100%;height:auto} code{font-size:.9em} .muted{color:#656d76}
"""
    + TABLE_CSS
)


@dataclass(frozen=True)
class ReportFiles:
    """Paths written by :func:`write_calibration_report`."""

    page: Path
    tables: tuple[Path, ...]
    figures: tuple[Path, ...]
    status: str


def _verdict_word(status: object) -> str:
    """The page's word for a verdict (``ok`` -> ``fine``, ``flagged`` -> ``needs a look``)."""
    return _BADGE.get(str(status), ("", str(status)))[1]


def _badge(status: str, text: str | None = None) -> str:
    cls, word = _BADGE.get(status, ("na", status))
    return f'<span class="badge {cls}">{html.escape(text or word)}</span>'


def gamma_label(gamma_rad: float) -> str:
    """gamma in units of pi/6 when it is a multiple (``"3π/6"``), else in degrees."""
    m = gamma_rad / (math.pi / 6)
    if abs(m - round(m)) < 1e-6:
        k = int(round(m))
        return "0" if k == 0 else ("π/6" if k == 1 else f"{k}π/6")
    return f"{math.degrees(gamma_rad):.1f}°"


def _num(x: Any, fmt: str, scale: float = 0.0) -> str:
    """``x`` for the page: ``fmt`` within the number rules (pipeline/io/numbers.py)."""
    return format_spec(x, fmt, scale)


def _load_json(path: Path, what: str) -> dict[str, Any]:
    """The calibration JSON (:func:`pipeline.io.calibration_json.read_calibration_doc`)."""
    doc = read_calibration_doc(path)
    if "holds" not in doc:
        raise StageError(f"{path}: {what} lacks 'holds' (not a calibration JSON)")
    return doc


def _ring_names(doc: dict[str, Any]) -> list[str]:
    names: list[str] = []
    for s in doc["sensors"]:
        if s["ring"] not in names:
            names.append(s["ring"])
    return names


# --------------------------------------------------------------------------------------------
# Tables (data frames; written as CSV + Markdown and rendered into the page)
# --------------------------------------------------------------------------------------------


def coefficient_table(
    doc: dict[str, Any], ring: str, verdicts: dict[tuple[str, int], str] | None = None
) -> pd.DataFrame:
    """Supp. Table 2/3 for one ring: one row per sensor (the source's table, transposed).

    ``status`` is the module's verdict (:func:`module_verdicts`, drift included) when
    ``verdicts`` is given, else the calibration's own status."""
    rows = []
    for s in doc["sensors"]:
        if s["ring"] != ring:
            continue
        rows.append(
            {
                "sensor": s["module"],
                "gamma": gamma_label(s["gamma_rad"]),
                "gamma_deg": degrees(s["gamma_rad"]),
                "slope_counts_per_pa": s["slope_counts_per_pa"],
                "offset_counts": s["offset_counts"],
                **(
                    {"gain_pa_per_pa": s.get("slope_pa_per_pa"), "offset_pa": s.get("offset_pa")}
                    if s.get("unit", "counts") != "counts"
                    else {}
                ),
                "r2": s["r2"],
                "status": (verdicts or {}).get(
                    (str(s["ring"]), int(s["module"])),
                    s.get("status", "failed" if s.get("failed") else "ok"),
                ),
            }
        )
    df = pd.DataFrame(rows)
    floats = ("slope_counts_per_pa", "offset_counts", "gain_pa_per_pa", "offset_pa", "r2")
    return df.astype({c: float for c in floats if c in df.columns})


def hold_table(doc: dict[str, Any]) -> pd.DataFrame:
    """Supp. Table 4: the hold orientations in degrees, with durations and sample counts."""
    rows = []
    for i, h in enumerate(doc["holds"]):
        rows.append(
            {
                "hold": i + 1,
                "roll_deg": round(math.degrees(h["roll_rad"]), 2),
                "pitch_deg": round(math.degrees(h["pitch_rad"]), 2),
                "duration_s": round((h["t_end_ns"] - h["t_start_ns"]) / _NS, 2),
                "n_samples": h.get("n_samples", 0),
                "source": h.get("source", ""),
            }
        )
    return pd.DataFrame(rows)


def _combined_se(now: dict[str, Any], prev: dict[str, Any] | None, key: str) -> float:
    """sqrt(se_now^2 + se_prev^2) of one coefficient (0 for a missing standard error)."""
    se = [x.get(key) if x else None for x in (now, prev)]
    return math.sqrt(sum(float(v) ** 2 for v in se if isinstance(v, int | float)))


def drift_table(doc: dict[str, Any], previous: dict[str, Any]) -> pd.DataFrame:
    """Change of every coefficient against ``previous`` (matched by ring and module); flagged
    when a change exceeds its review limit (:data:`DRIFT_SLOPE_REL`, :data:`DRIFT_OFFSET_COUNTS`)
    and twice the combined standard error of the two calibrations."""
    prev = {(s["ring"], s["module"]): s for s in previous["sensors"]}
    rows = []
    for s in doc["sensors"]:
        p = prev.get((s["ring"], s["module"]))
        a = p["slope_counts_per_pa"] if p else None
        b = s["slope_counts_per_pa"]
        c = p["offset_counts"] if p else None
        d = s["offset_counts"]
        ds = (b / a - 1.0) if a and b is not None else math.nan
        do = (d - c) if c is not None and d is not None else math.nan
        # beyond the review limit and beyond what the two fits' uncertainties allow (2 sigma)
        se_s = _combined_se(s, p, "slope_se_counts_per_pa")
        se_o = _combined_se(s, p, "offset_se_counts")
        slope_big = math.isfinite(ds) and abs(ds) > DRIFT_SLOPE_REL and abs(b - a) > 2 * se_s
        big = slope_big or (
            math.isfinite(do) and abs(do) > DRIFT_OFFSET_COUNTS and abs(do) > 2 * se_o
        )
        status = "na" if not (math.isfinite(ds) and math.isfinite(do)) else "ok"
        rows.append(
            {
                "ring": s["ring"],
                "sensor": s["module"],
                "slope_prev": math.nan if a is None else float(a),
                "slope_now": math.nan if b is None else float(b),
                "slope_change_pct": 100.0 * ds,
                "offset_prev": math.nan if c is None else float(c),
                "offset_now": math.nan if d is None else float(d),
                "offset_change_counts": do,
                "r2_prev": math.nan if not p or p["r2"] is None else float(p["r2"]),
                "r2_now": math.nan if s["r2"] is None else float(s["r2"]),
                "status": "flagged" if big else status,
                "slope_beyond": bool(slope_big),
            }
        )
    return pd.DataFrame(rows)


def drift_needs_look(drift: pd.DataFrame) -> npt.NDArray[np.bool_]:
    """Which rows of a drift table need a look: the verdict's cost rule (docs/calibration.md).

    A row needs a look when its slope drifted beyond the review limits and the drift's cost
    in newtons on the trials served (column ``slope_cost_n``, when present) is not known to
    be below :data:`COST_LOOK_N`; an offset drift alone costs 0 N and never does."""
    beyond = drift["slope_beyond"].to_numpy(dtype=bool) if "slope_beyond" in drift else None
    if beyond is None:  # a table without the split (older callers): its own flag
        beyond = (drift["status"] == "flagged").to_numpy(dtype=bool)
    if "slope_cost_n" not in drift:
        return beyond
    cost = drift["slope_cost_n"].to_numpy(dtype=np.float64)
    cheap = np.isfinite(cost) & (cost < COST_LOOK_N)
    return np.asarray(beyond & ~cheap, dtype=bool)


def drift_words(drift: pd.DataFrame) -> list[str]:
    """The drift table's verdict column in words: within limits, or beyond them and whether
    that needs a look by the cost rule (:func:`drift_needs_look`)."""
    look = drift_needs_look(drift)
    out = []
    for st, slope, lk in zip(drift["status"], drift["slope_beyond"], look, strict=True):
        if st == "na":
            out.append("–")
        elif st != "flagged":
            out.append("within limits")
        elif lk:
            out.append("beyond limits: needs a look")
        elif not slope:
            out.append("offset beyond limits: costs 0 N")
        else:
            out.append(f"beyond limits, costs < {COST_LOOK_N:g} N")
    return out


def width_text(s: dict[str, Any]) -> str:
    """The module's play loop width as the page states it: ``w +- se``, or ``not identified
    (< B)`` for a width the calibration could not resolve (docs/calibration.md, W5), or an
    empty string where the JSON has no width."""
    w, se = s.get("hysteresis_width_pa"), s.get("hysteresis_width_se_pa")
    bound = s.get("hysteresis_width_bound_pa")
    if s.get("hysteresis_width_status") == "not identified":
        return (
            f"not identified (< {bound:.0f})"
            if isinstance(bound, int | float)
            else "not identified"
        )
    if isinstance(w, int | float) and w > 0:
        return f"{w:.1f} ± {se:.1f}" if isinstance(se, int | float) else f"{w:.1f}"
    return ""


#: Column headings of the HTML tables (the CSV files keep the column names).
HEADINGS = {
    "gamma": "γ",
    "gamma_deg": "γ [deg]",
    "slope_counts_per_pa": "slope [counts/Pa]",
    "offset_counts": "offset [counts]",
    "gain_pa_per_pa": "gain [Pa/Pa]",
    "offset_pa": "offset [Pa]",
    "r2": "R²",
    "slope_se": "se(slope) [counts/Pa]",
    "offset_se": "se(offset) [counts]",
    "slope_offset_corr": "corr(slope, offset)",
    "min_hold_weight": "lowest hold weight",
    "residual_rms_counts": "residual RMS [counts]",
    "residual_rms_pa": "residual RMS [Pa]",
    "n_samples": "samples",
    "n_holds": "holds",
    "dp_spread_pa": "dP_s spread [Pa]",
    "loop_width": "loop width [Pa]",
    "roll_deg": "roll φ [deg]",
    "pitch_deg": "pitch θ [deg]",
    "duration_s": "duration [s]",
    "slope_prev": "slope before",
    "slope_now": "slope now",
    "slope_change_pct": "Δ slope [%]",
    "offset_prev": "offset before",
    "offset_now": "offset now",
    "offset_change_counts": "Δ offset [counts]",
    "r2_prev": "R² before",
    "r2_now": "R² now",
    "slope_cost_n": "slope drift cost ≤ [N]",
    "width_pa": "loop width [Pa]",
    "width_se_pa": "se(width) [Pa]",
}


def _corr(s: dict[str, Any]) -> float:
    """Correlation of slope and offset from the stored covariance (NaN when absent)."""
    c, a, b = s.get("slope_offset_cov"), s.get("slope_se_counts_per_pa"), s.get("offset_se_counts")
    if all(isinstance(x, int | float) for x in (c, a, b)) and a and b:
        return float(c) / (float(a) * float(b))  # type: ignore[arg-type]
    return math.nan


def _min_weight(s: dict[str, Any]) -> float:
    w = [x for x in s.get("hold_weight") or [] if isinstance(x, int | float)]
    return float(min(w)) if w else math.nan


def _html_table(
    df: pd.DataFrame, formats: dict[str, str], left: tuple[str, ...] = (), unit: str = COUNTS
) -> str:
    """An HTML table of ``df``, headed by :data:`HEADINGS` in the readings' ``unit``."""

    def heading(c: object) -> str:
        return html.escape(in_unit(HEADINGS.get(str(c), str(c)), unit))

    head = "".join(f'<th class="{"l" if c in left else ""}">{heading(c)}</th>' for c in df.columns)
    body = []
    scales = {c: column_scale(df[c].tolist()) for c in formats if c in df}
    for row in df.itertuples(index=False):
        cells = []
        for c, v in zip(df.columns, row, strict=True):
            if c == "status":
                cells.append(f'<td class="l">{_badge(str(v))}</td>')
                continue
            text = _num(v, formats[c], scales[c]) if c in formats else html.escape(str(v))
            cells.append(f'<td class="{"l" if c in left else ""}">{text}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


# --------------------------------------------------------------------------------------------
# Data for the figures: logged counts in the stored holds, the stored lines
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModulePoints:
    """Logged samples of one module inside the holds (no fit is made here).

    Attributes:
        t_s: time since the first sample of the ring [s].
        dp_s_pa: stored per-hold dP_s of the module at each sample [Pa].
        counts: logged ADC counts (rail codes and missing values removed).
        hold: hold index of each sample.
    """

    t_s: FloatArray
    dp_s_pa: FloatArray
    counts: FloatArray
    hold: npt.NDArray[np.int64]


def ring_points(
    doc: dict[str, Any], ingest_dir: Path, ring: str
) -> tuple[dict[int, ModulePoints], int]:
    """Per module of ``ring`` the samples inside the stored holds; also the ring's first t_ns."""
    path = ingest_dir / f"{ring}.parquet"
    df = read_ingest_table(ingest_dir, ring).to_frame()
    t = df["t_ns"].to_numpy(np.int64)
    t0 = int(t[0]) if t.size else 0
    idx = np.full(t.size, -1, dtype=np.int64)
    for h, hold in enumerate(doc["holds"]):
        idx[(t >= int(hold["t_start_ns"])) & (t <= int(hold["t_end_ns"]))] = h
    settings = doc.get("settings", {})
    bits = int(settings.get("adc_bits_by_ring", {}).get(ring, settings.get("adc_bits", 12)))
    out: dict[int, ModulePoints] = {}
    for s in doc["sensors"]:
        if s["ring"] != ring:
            continue
        col = f"m{s['module']}_counts"
        if col not in df.columns:
            raise StageError(f"{path}: no column {col!r} for {ring} module {s['module']}")
        c = df[col].to_numpy(np.float64)
        dp_h = np.asarray(s.get("hold_dp_s_pa") or [math.nan] * len(doc["holds"]), dtype=float)
        rail = at_rail(np.nan_to_num(c, nan=1.0), bits) & (s.get("unit", "counts") == "counts")
        keep = (idx >= 0) & np.isfinite(c) & ~rail
        # thin deterministically to POINTS_PER_HOLD per hold
        sel = np.zeros(t.size, dtype=bool)
        for h in range(len(doc["holds"])):
            ii = np.flatnonzero(keep & (idx == h))
            if ii.size:
                sel[ii[np.unique(np.linspace(0, ii.size - 1, POINTS_PER_HOLD).astype(int))]] = True
        out[int(s["module"])] = ModulePoints(
            t_s=(t[sel] - t0) / _NS,
            dp_s_pa=dp_h[idx[sel]] if dp_h.size else np.zeros(0),
            counts=c[sel],
            hold=idx[sel],
        )
    return out, t0


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


def reading_label(s: dict[str, Any]) -> str:
    """Axis label of a module's raw reading: ADC counts, or the pressure unit it was logged in
    (``unit`` of the calibration JSON, docs/contracts.md)."""
    unit = s.get("unit", "counts")
    return "ADC reading [counts]" if unit == "counts" else f"Reading [{unit}]"


def _line(s: dict[str, Any], x: FloatArray) -> FloatArray:
    return np.asarray(s["offset_counts"] + s["slope_counts_per_pa"] * x, dtype=np.float64)


def _fit_axes(ax: Any, s: dict[str, Any], p: ModulePoints, colour: str, big: bool) -> None:
    ax.plot(
        p.dp_s_pa,
        p.counts,
        "o",
        ms=3 if big else 2,
        alpha=0.35,
        color=colour,
        mec="none",
        label="hold samples",
    )
    fitted = s["slope_counts_per_pa"] is not None and s["offset_counts"] is not None
    if fitted and p.dp_s_pa.size:
        x = np.linspace(float(np.min(p.dp_s_pa)), float(np.max(p.dp_s_pa)), 2)
        r2 = s["r2"]
        ax.plot(
            x,
            _line(s, x),
            "-",
            color="black",
            lw=1.2,
            label=f"fit: {s['offset_counts']:.1f} + {s['slope_counts_per_pa']:.4f} dP"
            + (f", R² = {r2:.4f}" if r2 is not None else ""),
        )
    ax.set_xlabel("Static pressure difference dP_s [Pa]")
    ax.set_ylabel(reading_label(s))
    ax.legend(loc="upper left")


def module_grid_figure(
    doc: dict[str, Any],
    ring: str,
    points: dict[int, ModulePoints],
    verdicts: dict[tuple[str, int], str] | None = None,
    t0_ns: int | None = None,
) -> Figure:
    """Every module of a ring: fit (top row, Supp. Fig. 5 style) and residuals over time;
    a module's title carries its verdict (:func:`module_verdicts`) when it is not fine. The
    residual panels share one y-scale, and with ``t0_ns`` (the ring's first sample, the
    origin of the points' times) each hold's number is written over its samples."""
    sensors = [s for s in doc["sensors"] if s["ring"] == ring]
    k = len(sensors)
    fig, axes = new_figure(2, k, width_in=max(4.0, 2.6 * k), height_in=5.6, squeeze=False)
    for j, s in enumerate(sensors):
        p = points[int(s["module"])]
        colour = module_colour(float(s["gamma_rad"]))
        top, bottom = axes[0][j], axes[1][j]
        top.plot(
            p.dp_s_pa, p.counts, "o", ms=2, alpha=0.35, color=colour, mec="none", label="samples"
        )
        fitted = s["slope_counts_per_pa"] is not None and s["offset_counts"] is not None
        status = (verdicts or {}).get((str(ring), int(s["module"])), s.get("status", "ok"))
        r2 = s["r2"]
        title = f"m{s['module']}  γ = {gamma_label(s['gamma_rad'])}\n" + (
            f"R² = {r2:.4f}" if r2 is not None else "no fit"
        )
        if status != "ok":
            title += f"  [{_BADGE.get(status, ('', status))[1]}]"
        top.set_title(title, color={"failed": "#cf222e", "flagged": "#9a6700"}.get(status, "black"))
        top.set_xlabel("dP_s [Pa]")
        bottom.set_xlabel("Time [s]")
        if j == 0:
            top.set_ylabel(reading_label(s))
            bottom.set_ylabel(f"Residual [{s.get('unit', 'counts')}]")
        if fitted and p.dp_s_pa.size:
            x = np.linspace(float(np.min(p.dp_s_pa)), float(np.max(p.dp_s_pa)), 2)
            top.plot(x, _line(s, x), "-", color="black", lw=1.0, label="fit")
            res = p.counts - _line(s, p.dp_s_pa)
            bottom.plot(p.t_s, res, ".", ms=2, color=colour, alpha=0.5, label="residual")
            rms = s.get("residual_rms_counts")
            if rms is not None:
                for sign in (-2.0, 2.0):
                    bottom.axhline(sign * rms, color="0.4", lw=0.8, ls="--")
                bottom.plot([], [], ls="--", color="0.4", lw=0.8, label="±2 RMS")
            bottom.axhline(0.0, color="black", lw=0.6)
            if j == 0:
                top.legend(loc="upper left")
                bottom.legend(loc="lower left", fontsize=7)
        else:
            bottom.text(0.5, 0.5, "no fit", ha="center", va="center", transform=bottom.transAxes)
    bottoms = list(axes[1])
    lims = [abs(v) for ax in bottoms for v in ax.get_ylim() if math.isfinite(v)]
    lim = max(lims, default=1.0)
    for ax, s in zip(bottoms, sensors, strict=True):
        ax.set_ylim(-lim, lim)
        if t0_ns is not None and points[int(s["module"])].t_s.size:
            for h, hold in enumerate(doc["holds"]):
                mid = 0.5 * (int(hold["t_start_ns"]) + int(hold["t_end_ns"])) - t0_ns
                ax.text(
                    mid / _NS,
                    0.97 * lim,
                    str(h + 1),
                    ha="center",
                    va="top",
                    fontsize=7,
                    color="0.25",
                )
    if t0_ns is not None:
        bottoms[0].set_title("hold numbers over the residuals", fontsize=7, loc="left")
    word = reading_word(ring_unit(doc["sensors"], ring))
    fig.suptitle(f"{doc['calibration']}: {ring}, {word} vs static dP and residuals")
    return fig


def residuals_pa(s: dict[str, Any], p: ModulePoints) -> FloatArray:
    """A module's hold-sample residuals about its stored line in pascals (counts residual
    divided by the slope [counts/Pa]); empty when the module has no fit."""
    slope = s.get("slope_counts_per_pa")
    if not isinstance(slope, int | float) or slope == 0 or s.get("offset_counts") is None:
        return np.empty(0)
    r = (p.counts - _line(s, p.dp_s_pa)) / float(slope)
    return np.asarray(r[np.isfinite(r)], dtype=np.float64)


def residual_histogram_figure(
    doc: dict[str, Any], ring: str, points: dict[int, ModulePoints]
) -> Figure:
    """Histogram of every module's hold residuals [Pa] of a ring, as a probability density
    [1/Pa] (independent of the bin width), one outline per module in its azimuth colour."""
    fig, ax = new_figure(width_in=6.4, height_in=3.0)
    sensors = [s for s in doc["sensors"] if s["ring"] == ring]
    res = {int(s["module"]): residuals_pa(s, points[int(s["module"])]) for s in sensors}
    pooled = np.concatenate([r for r in res.values() if r.size] or [np.empty(0)])
    if pooled.size:
        lim = float(np.quantile(np.abs(pooled), 0.995)) or 1.0
        bins = np.linspace(-lim, lim, 41)
        for s in sensors:
            r = res[int(s["module"])]
            if r.size:
                ax.hist(
                    np.clip(r, -lim, lim),
                    bins=bins,
                    density=True,
                    histtype="step",
                    lw=1.2,
                    color=module_colour(float(s["gamma_rad"])),
                    label=f"m{s['module']}",
                )
        ax.legend(loc="upper right", ncols=3, fontsize=7)
        ax.set_title(
            f"{doc['calibration']}: {ring} hold residuals, RMS of all modules "
            f"{format_spec(float(np.sqrt(np.mean(pooled**2))), '.2f')} Pa",
            fontsize=9,
        )
    else:
        ax.text(0.5, 0.5, "no fitted module", ha="center", transform=ax.transAxes)
    ax.set_xlabel("residual about the fitted line [Pa] (outer 0.5 % at the edges)")
    ax.set_ylabel("probability density [1/Pa]")
    return fig


def fig5_figure(doc: dict[str, Any], ring: str, s: dict[str, Any], p: ModulePoints) -> Figure:
    """Supp. Fig. 5: one module's counts against dP_s with the fitted line."""
    fig, ax = new_figure(1, 1, width_in=5.0, height_in=3.8)
    _fit_axes(ax, s, p, module_colour(float(s["gamma_rad"])), big=True)
    ax.set_title(
        f"{doc['calibration']}: {ring} sensor {s['module']} (γ = {gamma_label(s['gamma_rad'])})"
    )
    return fig


#: width of the calibration's attitude timeline [in]
TIMELINE_WIDTH_IN = 11.0


def timeline_figure(doc: dict[str, Any], ingest_dir: Path, ring: str, t0: int) -> Figure | None:
    """Roll and pitch over the log with the holds shaded; None without aligned data."""
    path = ingest_dir / "aligned.parquet"
    try:
        a = pd.read_parquet(path, columns=["ring", "t_ns", "roll_rad", "pitch_rad"])
    except (OSError, ValueError, KeyError):
        return None
    a = a[a["ring"] == ring]
    if a.empty:
        return None
    ts = (a["t_ns"].to_numpy(np.int64) - t0) / _NS
    roll, pitch = (
        np.degrees(a["roll_rad"].to_numpy(float)),
        np.degrees(a["pitch_rad"].to_numpy(float)),
    )
    # the samples the pixel columns show (each column's first, last, lowest and highest), not
    # a stride, which skipped what fell between
    keep = minmax_indices(ts, [roll, pitch], pixel_columns(TIMELINE_WIDTH_IN))
    fig, ax = new_figure(1, 1, width_in=TIMELINE_WIDTH_IN, height_in=3.0)
    ax.plot(ts[keep], roll[keep], lw=0.8, label="roll φ")
    ax.plot(ts[keep], pitch[keep], lw=0.8, label="pitch θ")
    for i, h in enumerate(doc["holds"]):
        s0 = (int(h.get("still_start_ns", h["t_start_ns"])) - t0) / _NS
        s1 = (int(h["t_start_ns"]) - t0) / _NS
        s2 = (int(h["t_end_ns"]) - t0) / _NS
        ax.axvspan(s0, s1, color="0.85", lw=0, label="settle (trimmed)" if i == 0 else None)
        ax.axvspan(s1, s2, color="#9be9a8", alpha=0.6, lw=0, label="hold used" if i == 0 else None)
        ax.text(
            (s1 + s2) / 2,
            1.0,
            str(i + 1),
            transform=ax.get_xaxis_transform(),
            ha="center",
            va="bottom",
            fontsize=8,
        )
    ax.set_xlabel("Time since first sample [s]")
    ax.set_ylabel("Angle [deg]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


_img = embedded_png


# --------------------------------------------------------------------------------------------
# The page
# --------------------------------------------------------------------------------------------


def module_verdicts(doc: dict[str, Any], drift: pd.DataFrame | None) -> dict[tuple[str, int], str]:
    """One verdict per module, ``ok`` | ``flagged`` | ``failed``: the calibration's own status
    raised to ``flagged`` when the module's drift since the previous calibration needs a look
    by the cost rule (:func:`drift_needs_look`: a slope drift beyond the review limits that
    costs :data:`COST_LOOK_N` or more on the trials served, or whose cost is not known).
    Banner, badge, the tables on the page and the CSV files all use this."""
    drifted: set[tuple[str, int]] = set()
    if drift is not None:
        rows = drift[drift_needs_look(drift)]
        drifted = {(str(a), int(b)) for a, b in zip(rows["ring"], rows["sensor"], strict=True)}
    out: dict[tuple[str, int], str] = {}
    for s in doc["sensors"]:
        key = (str(s["ring"]), int(s["module"]))
        st = "failed" if s.get("failed") else str(s.get("status", "ok"))
        if st == "ok" and key in drifted:
            st = "flagged"
        out[key] = st
    return out


def overall_status(doc: dict[str, Any], drift: pd.DataFrame | None) -> str:
    """The worst module verdict (:func:`module_verdicts`); a hold-search warning needs a look."""
    st = set(module_verdicts(doc, drift).values())
    if "failed" in st:
        return "failed"
    if "flagged" in st or doc.get("warnings"):
        return "flagged"
    return "ok"


def module_reasons(
    doc: dict[str, Any], drift: pd.DataFrame | None
) -> dict[tuple[str, int], list[str]]:
    """Plain-word reasons behind each module's verdict: its flags, then a drift that needs a
    look (:func:`drift_needs_look`; the others are in the drift table)."""
    out: dict[tuple[str, int], list[str]] = {
        (str(s["ring"]), int(s["module"])): [str(f) for f in s.get("flags", [])]
        for s in doc["sensors"]
    }
    if drift is not None:
        rows = drift[drift_needs_look(drift)]
        for ring, sensor, ds, do in zip(
            rows["ring"],
            rows["sensor"],
            rows["slope_change_pct"],
            rows["offset_change_counts"],
            strict=True,
        ):
            unit = ring_unit(doc["sensors"], str(ring))
            out.setdefault((str(ring), int(sensor)), []).append(
                f"changed since the previous calibration by {float(ds):+.2f} % in "
                f"slope and {float(do):+.1f} {unit} in offset"
            )
    return out


def _flag_list(doc: dict[str, Any], drift: pd.DataFrame | None) -> str:
    """One line per module that is not fine (its verdict and every reason), then warnings."""
    verdicts = module_verdicts(doc, drift)
    reasons = module_reasons(doc, drift)
    items = []
    for key, why in reasons.items():
        if not why:
            continue
        ring, module = key
        items.append(
            f"<li>{_badge(verdicts.get(key, 'flagged'))} <b>{html.escape(ring)} sensor "
            f"{module}</b>: {html.escape('; '.join(why))}</li>"
        )
    for w in doc.get("warnings", []):
        items.append(f"<li>{_badge('flagged')} hold search: {html.escape(w)}</li>")
    if not items:
        return f"<p>{_badge('ok')} No flags: every module fitted well within its limits.</p>"
    return "<ul>" + "".join(items) + "</ul>"


def trust_line(doc: dict[str, Any], drift: pd.DataFrame | None) -> str:
    """One sentence: can the day's data (the trials that use this calibration) be trusted?"""
    verdicts = module_verdicts(doc, drift)
    n_fail = sum(1 for v in verdicts.values() if v == "failed")
    n_flag = sum(1 for v in verdicts.values() if v == "flagged")
    n_warn = len(doc.get("warnings", []))
    if n_fail == 0 and n_flag == 0 and n_warn == 0:
        return "Yes: every module is fine" + (
            " and agrees with the previous calibration." if drift is not None else "."
        )
    parts = []
    if n_flag:
        parts.append(
            f"{n_flag} module{'s' if n_flag > 1 else ''} need{'' if n_flag > 1 else 's'} a look"
        )
    if n_warn:
        parts.append(f"{n_warn} hold-search warning{'s' if n_warn > 1 else ''}")
    if n_fail and not parts:
        return (
            f"Yes, for the {len(verdicts) - n_fail} working modules: {n_fail} failed and "
            f"{'are' if n_fail > 1 else 'is'} excluded by later stages."
        )
    tail = f"; {n_fail} failed and excluded by later stages" if n_fail else ""
    return f"Not before a look: {', '.join(parts)}{tail} (flags below)."


def calibration_date(doc: dict[str, Any]) -> str:
    """When the calibration was recorded: its first hold's start, ISO 8601 UTC to the second
    (``"2019-03-01 10:04:25 UTC"``), or ``"–"`` when it has no holds."""
    starts = [h["t_start_ns"] for h in doc.get("holds", []) if isinstance(h.get("t_start_ns"), int)]
    if not starts:
        return "–"
    return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(min(starts) // _NS))


def cost_sentence(drift: pd.DataFrame | None, served: list[str] | None) -> str:
    """The banner's sentence on what the drifts cost in newtons on the trials served."""
    if drift is None or "slope_cost_n" not in drift or not served:
        return ""
    c = drift["slope_cost_n"].to_numpy(dtype=np.float64)
    if not np.isfinite(c).any():
        return ""
    i = int(np.nanargmax(c))
    row = drift.iloc[i]
    return (
        f" <b>Cost in newtons:</b> the largest slope drift, {html.escape(str(row['ring']))} "
        f"sensor {int(row['sensor'])} ({format_spec(float(row['slope_change_pct']), '+.2f')} %), "
        f"biases the force of the {len(served)} trial{'s' if len(served) > 1 else ''} it "
        f"serves by at most <b>{format_spec(float(c[i]), '.2f')} N</b>; offset drifts cost "
        "0 N (each trial's quiet window zeroes them)."
    )


def drift_sentence(drift: pd.DataFrame | None) -> str:
    """The banner's sentence on the drift since the previous calibration: how many modules
    drifted beyond the review limits and how many of those need a look by the cost rule."""
    if drift is None or not (drift["status"] == "flagged").any():
        return ""
    n = int((drift["status"] == "flagged").sum())
    look = int(drift_needs_look(drift).sum())
    return (
        f" <b>{n} module{'s' if n > 1 else ''} drifted</b> beyond the review limits since the "
        f"previous calibration; {look} of them need{'s' if look == 1 else ''} a look (a slope "
        f"drift that costs {COST_LOOK_N:g} N or more on the trials served, or of unknown cost; "
        "an offset drift costs 0 N)."
    )


def served_line(served: list[str] | None) -> str:
    """The sentence naming the trials that use the calibration."""
    if served is None:
        return "Which trials use it is not known here (no --campaign given)."
    if not served:
        return "No trial of the campaign uses it."
    return f"Used by {len(served)} trial{'s' if len(served) > 1 else ''}: {', '.join(served)}."


def hysteresis_table(doc: dict[str, Any], ring: str) -> pd.DataFrame:
    """Each module's fitted hysteresis loop width [Pa] with its standard error, ``not
    identified`` where the calibration could not separate it (``hysteresis_width_status``,
    with its upper bound ``hysteresis_width_bound_pa``, docs/calibration.md W5; or null)."""
    rows = []
    for s in doc["sensors"]:
        if s["ring"] != ring:
            continue
        w, se = s.get("hysteresis_width_pa"), s.get("hysteresis_width_se_pa")
        ok = isinstance(w, int | float) and math.isfinite(w)
        ok = ok and s.get("hysteresis_width_status") != "not identified"
        bound = s.get("hysteresis_width_bound_pa")
        rows.append(
            {
                "sensor": s["module"],
                "gamma": gamma_label(s["gamma_rad"]),
                "width_pa": float(w) if ok else math.nan,
                "width_se_pa": float(se) if ok and isinstance(se, int | float) else math.nan,
                "identified": "yes"
                if ok
                else "not identified"
                + (f" (< {bound:.0f} Pa)" if isinstance(bound, int | float) else ""),
            }
        )
    return pd.DataFrame(rows)


def latency_text(doc: dict[str, Any]) -> str | None:
    """``clock_offset_s`` +- ``clock_offset_se_s`` in ms, or None when the JSON has none."""
    c = doc.get("clock_offset_s")
    if not isinstance(c, int | float):
        return None
    se = doc.get("clock_offset_se_s")
    se_txt = f" ± {1e3 * float(se):.2f}" if isinstance(se, int | float) else ""
    return f"{1e3 * float(c):.2f}{se_txt} ms"


def lag_curve(doc: dict[str, Any]) -> tuple[FloatArray, FloatArray, str] | None:
    """The residual-against-lag curve of the latency estimate, when the JSON has one.

    Read from ``clock_offset_curve`` (``lag_curve`` also accepted): a mapping with a list of
    lags ``lag_s`` [s] and one list of residuals of the same length (its key names the unit,
    e.g. ``residual_rms_counts``); returns (lags [s], residuals, residual key).
    """
    for key in ("clock_offset_curve", "lag_curve"):
        c = doc.get(key)
        if not isinstance(c, dict) or not isinstance(c.get("lag_s"), list):
            continue
        lag = np.asarray(c["lag_s"], dtype=np.float64)
        for k, v in c.items():
            if k != "lag_s" and isinstance(v, list) and len(v) == lag.size and lag.size:
                try:
                    return lag, np.asarray(v, dtype=np.float64), str(k)
                except (TypeError, ValueError):
                    continue
    return None


def lag_figure(doc: dict[str, Any]) -> Figure | None:
    """The residual against the trial lag, with the estimate and its +-2 se band."""
    curve = lag_curve(doc)
    if curve is None:
        return None
    lag, res, label = curve
    fig, ax = new_figure(1, 1, width_in=6.4, height_in=3.0)
    ax.plot(1e3 * lag, res, color=OKABE_ITO["blue"], lw=1.5)
    c, se = doc.get("clock_offset_s"), doc.get("clock_offset_se_s")
    if isinstance(c, int | float):
        ax.axvline(
            1e3 * c, color=OKABE_ITO["vermillion"], lw=1.2, label=f"estimate {1e3 * c:.2f} ms"
        )
        if isinstance(se, int | float):
            ax.axvspan(
                1e3 * (c - 2 * se),
                1e3 * (c + 2 * se),
                color=OKABE_ITO["vermillion"],
                alpha=0.15,
                label="±2 se",
            )
        ax.legend(loc="best", fontsize=8)
    ax.set_xlabel("lag: pressure clock − mocap clock [ms]")
    unit = label.rsplit("_", 1)[-1] if "_" in label else "-"
    ax.set_ylabel(f"residual RMS [{unit}]" if "rms" in label else f"{label} [{unit}]")
    return fig


def costed_drift(
    doc: dict[str, Any],
    previous: dict[str, Any] | None,
    cost: tuple[dict[tuple[str, int], float], dict[str, tuple[float, float]]] | None,
) -> pd.DataFrame | None:
    """The drift table against ``previous`` with each slope drift's cost in newtons
    (``slope_cost_n``) when ``cost`` (pressures, geometry) is known; None without a previous."""
    if previous is None:
        return None
    drift = drift_table(doc, previous)
    return drift if cost is None else drift.assign(slope_cost_n=drift_costs(drift, *cost))


def render_page(
    doc: dict[str, Any],
    ingest_dir: Path,
    cal_path: Path,
    previous: dict[str, Any] | None,
    previous_note: str,
    served: list[str] | None = None,
    cost: tuple[dict[tuple[str, int], float], dict[str, tuple[float, float]]] | None = None,
) -> tuple[str, dict[str, pd.DataFrame], dict[str, dict[str, bytes]]]:
    """The HTML page, its tables by file stem and the Supp. Fig. 5 figure rendered as PNG and
    SVG (:func:`~pipeline.report.style.figure_formats`; not yet saved: the page embeds the
    same PNG bytes, rendered once).

    ``served`` lists the trials that use this calibration (None: not known, no campaign);
    ``cost`` is (RMS dynamic pressure per module on those trials [Pa], ring geometry (R, l)
    [m]) for the drifts' cost in newtons (None: not shown)."""
    name = str(doc["calibration"])
    rings = _ring_names(doc)
    drift = costed_drift(doc, previous, cost)
    status = overall_status(doc, drift)
    verdicts = module_verdicts(doc, drift)
    n = len(doc["sensors"])
    counts = {k: sum(1 for v in verdicts.values() if v == k) for k in _BADGE}
    r2m, r2s = doc.get("r2_mean"), doc.get("r2_std")
    summary_cls = _BADGE[status][0]
    verdict = {
        "ok": "All modules fine: this calibration can be used.",
        "flagged": "Usable, but some items need a look before trusting the day's data.",
        "failed": "At least one module failed and is excluded by later stages.",
    }[status]
    lat = latency_text(doc)
    n_warn = len(doc.get("warnings", []))
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>Calibration {html.escape(name)}</title><style>{_CSS}</style></head><body>",
        "<p><a href='../index.html'>← all reports (index)</a></p>",
        f"<h1>Calibration <code>{html.escape(name)}</code> {_badge(status)}</h1>",
        f"<p class='muted'>log <code>{html.escape(str(doc.get('log', '')))}</code>, campaign "
        f"<code>{html.escape(str(doc.get('campaign', '')))}</code>, recorded "
        f"<b>{html.escape(calibration_date(doc))}</b>. {html.escape(served_line(served))}</p>",
        f"<div class='summary {summary_cls}'><b>{verdict}</b><br>"
        f"<b>Can the day's data be trusted?</b> {html.escape(trust_line(doc, drift))}<br>"
        f"{n} modules: {counts['ok']} fine, {counts['flagged']} "
        f"need{'s' if counts['flagged'] == 1 else ''} a look, "
        f"{counts['failed']} failed (drift since the previous calibration included)"
        + (f"; {n_warn} hold-search warning{'s' if n_warn > 1 else ''}" if n_warn else "")
        + ". "
        f"R² across usable modules: <b>{_num(r2m, '.4f')} ± {_num(r2s, '.4f')}</b> "
        f"(mean ± std; threshold {doc.get('settings', {}).get('r2_threshold', '–')}). "
        f"{len(doc['holds'])} holds ({html.escape(str(doc.get('hold_source', '')))}), "
        f"{doc.get('n_distinct_holds', '–')} distinct orientations."
        + (f" Latency (pressure clock − mocap clock): <b>{lat}</b>." if lat else "")
        + drift_sentence(drift)
        + cost_sentence(drift, served)
        + "</div>",
        "<h2>Flags</h2>",
        _flag_list(doc, drift),
    ]
    tables: dict[str, pd.DataFrame] = {}
    fmt = {
        "gamma_deg": ".1f",
        "slope_counts_per_pa": ".4f",
        "offset_counts": ".1f",
        "gain_pa_per_pa": ".4f",
        "offset_pa": ".1f",
        "r2": ".4f",
    }
    for i, ring in enumerate(rings):
        unit = ring_unit(doc["sensors"], ring)
        tab = coefficient_table(doc, ring, verdicts)
        label = {0: "Supplementary Table 2", 1: "Supplementary Table 3"}.get(i, "Table")
        if i < 2:  # the CSV says what the page says: the verdict in the same words
            tables[f"supp_table{2 + i}_{name}"] = tab.assign(
                status=tab["status"].map(_verdict_word)
            )
        detail = pd.DataFrame(
            [
                {
                    "sensor": s["module"],
                    "slope_se": s.get("slope_se_counts_per_pa", s.get("slope_se")),
                    "offset_se": s.get("offset_se_counts", s.get("offset_se")),
                    "slope_offset_corr": _corr(s),
                    "min_hold_weight": _min_weight(s),
                    "residual_rms_counts": s.get("residual_rms_counts"),
                    "residual_rms_pa": s.get("residual_rms_pa"),
                    "n_samples": s.get("n_samples"),
                    "n_holds": s.get("n_holds"),
                    "dp_spread_pa": s.get("dp_spread_pa"),
                    "loop_width": width_text(s),
                }
                for s in doc["sensors"]
                if s["ring"] == ring
            ]
        )
        parts += [
            f"<h2>{label}: {html.escape(ring)} coefficients</h2>",
            f"<p class='muted'>{html.escape(reading_word(unit))} = offset + slope · dP; "
            "γ from body +z towards +y.</p>",
            _html_table(tab, fmt, left=("gamma",), unit=unit),
            "<p class='muted'>Uncertainty (the hold is the unit: Huber line through the hold "
            "means, delete-one-hold jackknife, ±2 se is a 95 % interval), residuals and "
            "sample counts; a hold weight below 1 marks a hold the fit down-weighted:</p>",
            _html_table(
                detail,
                {
                    "slope_se": ".2e",
                    "offset_se": ".3f",
                    "slope_offset_corr": "+.2f",
                    "min_hold_weight": ".2f",
                    "residual_rms_counts": ".2f",
                    "residual_rms_pa": ".2f",
                    "dp_spread_pa": ".0f",
                },
                unit=unit,
            ),
        ]
    if any("hysteresis_width_pa" in s for s in doc["sensors"]):
        for ring in rings:
            parts += [
                f"<h2>Hysteresis loop widths: {html.escape(ring)}</h2>",
                "<p class='muted'>The width of each module's hysteresis loop fitted from the "
                "holds approached from above and from below [Pa], ± its standard error; the "
                "dynamic stage removes the play of this width (docs/calibration.md).</p>",
                _html_table(
                    hysteresis_table(doc, ring),
                    {"width_pa": ".1f", "width_se_pa": ".1f"},
                    left=("gamma", "identified"),
                ),
            ]
    figures: dict[str, dict[str, bytes]] = {}
    t0 = 0
    for i, ring in enumerate(rings):
        pts, t_ring = ring_points(doc, ingest_dir, ring)
        if i == 0:
            t0 = t_ring
            fig5_s = next(
                (s for s in doc["sensors"] if s["ring"] == ring and s["module"] == FIG5_MODULE),
                [s for s in doc["sensors"] if s["ring"] == ring][-1],
            )
            fig5 = fig5_figure(doc, ring, fig5_s, pts[fig5_s["module"]])
            figures[f"supp_fig5_{name}"] = render_and_close(fig5)
        parts += [
            f"<h2>Fits: {html.escape(ring)}</h2>",
            f"<p class='muted'>Top: logged {reading_word(ring_unit(doc['sensors'], ring))} "
            "of every hold sample against the static "
            "pressure difference of its hold, with the stored line. Bottom: residuals over "
            "time on one scale for every module (dashed: ±2 residual RMS; the numbers are the "
            "holds of Supplementary Table 4); a slope at the start of a hold means the fluid "
            "had not settled.</p>",
            _img(module_grid_figure(doc, ring, pts, verdicts, t_ring), f"fits of {ring}"),
            _img(residual_histogram_figure(doc, ring, pts), f"residual histogram of {ring}"),
        ]
    fig5_png = figures[f"supp_fig5_{name}"]["png"]
    parts += [
        "<h2>Supplementary Figure 5</h2>",
        f'<img alt="Supp. Fig. 5" src="data:image/png;base64,'
        f'{base64.b64encode(fig5_png).decode("ascii")}">',
    ]
    parts.append("<h2>Temporal calibration: latency</h2>")
    lf = lag_figure(doc)
    if lat is None:
        parts.append(
            f"<p>{_badge('na', 'n/a')} This calibration JSON carries no latency estimate "
            "(<code>clock_offset_s</code>): the pressure and motion-capture clocks are taken "
            "as one.</p>"
        )
    else:
        parts.append(
            f"<p>Pressure electronics' timestamp minus the motion-capture timestamp of the same "
            f"instant: <b>{lat}</b> (estimate ± standard error). A pressure sample stamped t is "
            "aligned with the pose stamped t − offset.</p>"
        )
    if lf is not None:
        parts.append(_img(lf, "residual against lag"))
    holds = hold_table(doc)
    tables[f"supp_table4_{name}"] = holds
    tl = timeline_figure(doc, ingest_dir, rings[0], t0) if rings else None
    parts += ["<h2>Supplementary Table 4: hold orientations</h2>"]
    if tl is not None:
        parts.append(_img(tl, "attitude timeline"))
    parts.append(
        _html_table(
            holds, {"roll_deg": ".1f", "pitch_deg": ".1f", "duration_s": ".1f"}, left=("source",)
        )
    )
    parts.append("<h2>Drift against the previous calibration</h2>")
    if drift is None or previous is None:
        parts.append(f"<p>{_badge('na', 'n/a')} {html.escape(previous_note)}</p>")
    else:
        parts.append(
            f"<p>Against <code>{html.escape(previous_note)}</code>; flagged when the slope "
            f"changes by more than {100 * DRIFT_SLOPE_REL:g} % or the offset by more than "
            f"{DRIFT_OFFSET_COUNTS:g} {ring_unit(doc['sensors'])}, and by more than twice the "
            "two calibrations' "
            "combined standard error. An offset drift alone does not bias the forces (the "
            "quiet window of each trial zeroes it: it costs 0 N); a slope drift does, and "
            f"needs a look when its cost on the trials served is {COST_LOOK_N:g} N or more "
            "or not known (<i>the cost rule</i>, docs/calibration.md).</p>"
        )
        # the drift table says only whether the drift is within the limits (the module's
        # verdict, which also counts its other flags, is in the coefficient tables)
        shown = drift.assign(drift=drift_words(drift)).drop(columns=["status", "slope_beyond"])
        parts.append(
            _html_table(
                shown,
                {
                    "slope_prev": ".4f",
                    "slope_now": ".4f",
                    "slope_change_pct": "+.2f",
                    "offset_prev": ".1f",
                    "offset_now": ".1f",
                    "offset_change_counts": "+.1f",
                    "r2_prev": ".4f",
                    "r2_now": ".4f",
                    "slope_cost_n": ".2f",
                },
                left=("ring",),
                unit=ring_unit(doc["sensors"]),
            )
        )
        parts += [
            "<p class='muted'>This calibration (filled) and the previous one (hollow) side by "
            "side, ±2 standard errors; a triangle is the upper bound of a width that could not "
            "be identified; the last panel overlays the two latency estimates' residual "
            "against lag.</p>",
            _img(
                comparison_figure(doc, previous, (lag_curve(doc), lag_curve(previous))),
                "this calibration against the previous one",
            ),
        ]
    ver = versions()
    prov = [
        ("calibration JSON", f"{cal_path.name} (sha256 {file_sha256(cal_path)})"),
        ("log input sha256", str(doc.get("input_sha256") or "–")),
        ("ingest folder", str(ingest_dir)),
        ("calibrated with llpipe", str(doc.get("llpipe_version", "–"))),
        ("report by", ", ".join(f"{k} {v}" for k, v in ver.items())),
        ("settings", json.dumps(doc.get("settings", {}), sort_keys=True)),
    ]
    parts.append("<h2>Provenance</h2><table>")
    parts += [
        f"<tr><th class='l'>{html.escape(k)}</th><td class='l'><code>{html.escape(v)}</code>"
        "</td></tr>"
        for k, v in prov
    ]
    parts.append("</table></body></html>\n")
    return "".join(parts), tables, figures


def previous_calibration(
    doc: dict[str, Any], cal_path: Path, order: list[str] | None, explicit: Path | None
) -> tuple[dict[str, Any] | None, str]:
    """The previous calibration document and a note saying which it is (or why there is none).

    ``explicit`` (``--previous``) wins; otherwise the calibration before this one in the
    manifest order ``order`` is looked up beside ``cal_path`` as ``<name>.json``.
    """
    if explicit is not None:
        return _load_json(explicit, "previous calibration"), str(explicit)
    name = str(doc["calibration"])
    if order is None:
        return None, "no campaign given (--campaign), so no previous calibration was looked up"
    if name not in order:
        return None, f"calibration {name!r} is not in the campaign manifest"
    i = order.index(name)
    if i == 0:
        return None, "this is the first calibration of the campaign"
    prev = cal_path.parent / f"{order[i - 1]}.json"
    if not prev.is_file():
        return None, f"previous calibration {order[i - 1]!r} has no JSON at {prev}"
    return _load_json(prev, "previous calibration"), str(prev)


def write_calibration_report(
    cal_path: str | Path,
    ingest_dir: str | Path,
    output: str | Path,
    reports_dir: str | Path | None = None,
    calibration_order: list[str] | None = None,
    previous_path: str | Path | None = None,
    served: dict[str, list[str]] | None = None,
    geometry: dict[str, tuple[float, float]] | None = None,
) -> ReportFiles:
    """Write the calibration page and its Supp. Tables 2-4 and Supp. Fig. 5 files.

    Args:
        cal_path: calibration JSON (``PROCESSED/calibration/<name>.json``).
        ingest_dir: ingest folder of the calibration log.
        output: the HTML page (``REPORTS/calibration/<name>.html``).
        reports_dir: REPORTS folder for tables/ and figures/ (default: output's grandparent).
        calibration_order: calibration names in manifest order (finds the previous one).
        previous_path: explicit previous calibration JSON (overrides the order).
        served: the trials of the campaign that use each calibration, by name (from the
            manifest); the page lists this calibration's.
        geometry: ``(R, l)`` [m] of each ring (hull radius, segment length): with ``served``,
            the drift table gives each slope drift's cost in newtons on those trials
            (:mod:`pipeline.report.calibration_cost`).
    """
    cal_path, ingest_dir, output = Path(cal_path), Path(ingest_dir), Path(output)
    if not ingest_dir.is_dir():
        raise StageError(f"{ingest_dir}: ingest folder not found")
    reports = Path(reports_dir) if reports_dir is not None else output.parent.parent
    doc = _load_json(cal_path, "calibration")
    prev, note = previous_calibration(
        doc, cal_path, calibration_order, Path(previous_path) if previous_path else None
    )
    trials = None if served is None else served.get(str(doc["calibration"]), [])
    pressures = typical_pressures(ingest_dir.parent.parent, trials) if trials and geometry else None
    cost = None if pressures is None or geometry is None else (pressures, geometry)
    page, tables, figures = render_page(doc, ingest_dir, cal_path, prev, note, trials, cost)
    table_paths: list[Path] = []
    for stem, df in tables.items():
        table_paths += write_table(df, reports / "tables" / stem)
    fig_paths: list[Path] = []
    for stem, rendered in figures.items():
        fig_paths += write_formats(rendered, reports / "figures" / stem)
    write_text(output, page)
    status = overall_status(doc, costed_drift(doc, prev, cost))
    return ReportFiles(output, tuple(table_paths), tuple(fig_paths), status)
