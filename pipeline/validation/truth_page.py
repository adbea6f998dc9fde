"""The validation page: the pipeline's force estimates against the campaign's own truth.

An **accuracy check**, never a stage: it is the only page that reads ``RAW/truth/`` (which the
example campaign of ``llpipe synth`` carries), and only ``make validation-page`` writes it
(docs/reports.md "Validation page"); the stages and the ordinary report pages never read the
truth. A campaign without ``truth/`` gets no page (one line, exit 2).

Per trial, over the truth's disturbance window (``disturbance_start_ns`` to
``disturbance_end_ns`` of ``truth/<log>/summary.json``): the vehicle sway force ``fy_n`` of
``PROCESSED/forces/<trial>.parquet`` against the truth (the sum of the rings' ``fy_n`` of
``truth/<log>/<ring>.parquet``, interpolated onto the estimate's stamps), as

- NRMSE = RMS(estimate - truth) / RMS(truth) [-] (:func:`pipeline.metrics.nrmse`), for the
  vehicle and each ring;
- band coverage: the share of the window's samples whose truth lies inside the estimate's
  +-1 and +-2 standard-error band (``fy_se_n``), against the 68.3 % and 95.4 % a normal error
  gives (:mod:`pipeline.physics.coverage`). Neighbouring samples are correlated, so the share
  of one trial is not a binomial count: read it as a description, the ensemble validation
  (``make validate``, docs/validation.md) gives the tested coverage.
"""

from __future__ import annotations

import html
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import click
import numpy as np
import numpy.typing as npt
import pandas as pd

from pipeline import layout
from pipeline.config import Campaign, load_campaign
from pipeline.errors import PipelineError, StageError
from pipeline.io.atomic import write_text
from pipeline.io.contracts import read_json_object
from pipeline.io.numbers import TABLE_CSS, format_spec
from pipeline.metrics import nrmse
from pipeline.physics.coverage import NOMINAL, coverage, standardised
from pipeline.report.style import CONTROLLER_COLOURS, OKABE_ITO, embedded_png, new_figure

FloatArray = npt.NDArray[np.float64]
_NS = 1_000_000_000
#: The accuracy bar on the example campaign's vehicle sway force (README, tests).
NRMSE_BAR = 0.10


@dataclass(frozen=True)
class TrialTruth:
    """One trial's estimate and truth over the disturbance window."""

    name: str
    controller: str
    t_s: FloatArray  # from the window's start [s]
    estimate: FloatArray  # vehicle fy [N]
    se: FloatArray  # its standard error [N]
    truth: FloatArray  # true vehicle fy [N]
    ring_nrmse: dict[str, float]
    failed: bool


def truth_folder(campaign: Campaign) -> Path:
    """``RAW/truth``; StageError when the campaign carries none."""
    folder = campaign.raw_dir / "truth"
    if not folder.is_dir():
        raise StageError(
            f"{folder}: the campaign carries no truth (only a simulated campaign, "
            "`llpipe synth`, has one): no validation page"
        )
    return folder


def _parquet(path: Path, columns: list[str]) -> pd.DataFrame:
    try:
        return pd.read_parquet(path, columns=columns)
    except Exception as err:  # pyarrow raises several types for a missing or bad file
        raise StageError(f"{path}: cannot read {', '.join(columns)}: {err}") from err


def read_trial(campaign: Campaign, processed: Path, trial: str) -> TrialTruth:
    """The estimate and the truth of one trial over its disturbance window."""
    t_ = campaign.trial(trial)
    folder = truth_folder(campaign) / t_.log.stem
    summary = read_json_object(folder / "summary.json", "the truth's summary")
    rings = campaign.vehicle.ring_names
    cols = ["t_ns", "fy_n", "fy_se_n", *(f"{r}_fy_n" for r in rings)]
    f = _parquet(layout.forces_table(processed, trial), cols)
    t = f["t_ns"].to_numpy(dtype=np.int64)
    start = int(summary.get("disturbance_start_ns") or t[0])
    end = int(summary.get("disturbance_end_ns") or t[-1])
    win = (t >= start) & (t <= end)
    total = np.zeros(t.size)
    ring_nrmse = {}
    for r in rings:
        tr = _parquet(folder / f"{r}.parquet", ["t_ns", "fy_n"])
        fy = np.interp(t, tr["t_ns"].to_numpy(dtype=np.int64), tr["fy_n"].to_numpy(float))
        total += fy
        ring_nrmse[r] = nrmse(f[f"{r}_fy_n"], fy, win)
    return TrialTruth(
        trial,
        t_.controller,
        (t[win] - start) / _NS,
        f["fy_n"].to_numpy(float)[win],
        f["fy_se_n"].to_numpy(float)[win],
        total[win],
        ring_nrmse,
        bool(summary.get("failures")),
    )


def trial_row(t: TrialTruth) -> dict[str, Any]:
    """The table row of one trial: NRMSE of the vehicle and each ring, band coverage."""
    z = standardised(t.estimate, t.truth, t.se)
    row: dict[str, Any] = {
        "trial": t.name,
        "controller": t.controller,
        "module failure": "yes" if t.failed else "no",
        "samples": int(np.isfinite(z).sum()),
        "vehicle NRMSE [-]": nrmse(t.estimate, t.truth),
    }
    row |= {f"{r} NRMSE [-]": v for r, v in t.ring_nrmse.items()}
    for k in (1, 2):
        inside, n = coverage(z, k)
        row[f"±{k} se coverage [%]"] = 100.0 * inside / n if n else math.nan
    return row


def overlay_figure(trials: list[TrialTruth]) -> Any:
    """Small multiples: each trial's estimate ±2 se against the truth over its window."""
    n = len(trials)
    cols = 3
    rows = max(1, math.ceil(n / cols))
    fig, axes = new_figure(
        rows, cols, width_in=11.0, height_in=1.9 * rows + 0.6, squeeze=False, sharex=True
    )
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    for ax, t in zip(axes.flat, trials, strict=False):
        colour = CONTROLLER_COLOURS.get(t.controller.lower(), OKABE_ITO["blue"])
        ax.fill_between(
            t.t_s, t.estimate - 2 * t.se, t.estimate + 2 * t.se, color=colour, alpha=0.3, lw=0
        )
        ax.plot(t.t_s, t.estimate, color=colour, lw=0.9, label="estimate ±2 se")
        ax.plot(t.t_s, t.truth, color="black", lw=0.7, ls="--", label="truth")
        ax.set_title(
            f"{t.name}: NRMSE {format_spec(nrmse(t.estimate, t.truth), '.3f')}"
            + (" (module failure)" if t.failed else ""),
            fontsize=8,
        )
        ax.set_ylabel("F_y [N]")
        ax.set_xlabel("time from disturbance start [s]")
    axes.flat[0].legend(loc="upper right", fontsize=7)
    fig.suptitle("Vehicle sway force: estimate (±2 se band) against the truth", fontsize=10)
    return fig


def summary_figure(table: pd.DataFrame) -> Any:
    """NRMSE per trial (bars, with the accuracy bar) and band coverage per trial (dots)."""
    fig, (a1, a2) = new_figure(1, 2, width_in=11.0, height_in=3.6)
    x = np.arange(len(table))
    colours = [CONTROLLER_COLOURS.get(c.lower(), OKABE_ITO["blue"]) for c in table["controller"]]
    a1.bar(x, table["vehicle NRMSE [-]"], color=colours)
    a1.axhline(NRMSE_BAR, color="black", ls="--", lw=0.8, label=f"bar {NRMSE_BAR:g}")
    a1.set_ylabel("vehicle F_y NRMSE [-]")
    a1.legend(loc="upper left")
    for k, marker in ((1, "o"), (2, "s")):
        a2.plot(
            x,
            table[f"±{k} se coverage [%]"],
            marker,
            color="black",
            mfc="white" if k == 1 else "black",
            ls="none",
            label=f"±{k} se",
        )
        a2.axhline(100 * NOMINAL[k], color="0.5", lw=0.8, ls=":" if k == 1 else "--")
    a2.set_ylim(0, 102)
    a2.set_ylabel("truth inside the band [%]")
    a2.legend(loc="lower left", fontsize=7, title="dotted/dashed: nominal", title_fontsize=7)
    for ax in (a1, a2):
        ax.set_xticks(x, table["trial"], rotation=45, ha="right", fontsize=7)
        ax.set_xlabel("trial [-]")
    return fig


def _cell(column: str, v: object) -> str:
    """A table cell by the number rules: NRMSE to 3 decimals, other floats to 1."""
    if isinstance(v, float):
        return format_spec(v, ".3f" if "NRMSE" in column else ".1f")
    return str(v)


def render_page(campaign: Campaign, processed: Path) -> str:
    """The whole page (module docstring)."""
    truth_folder(campaign)
    trials = [read_trial(campaign, processed, t.name) for t in campaign.trials]
    table = pd.DataFrame([trial_row(t) for t in trials])
    ok = table[table["module failure"] == "no"]
    worst = ok.iloc[int(np.argmax(ok["vehicle NRMSE [-]"].to_numpy(float)))] if len(ok) else None
    cover2 = float(np.nanmedian(table["±2 se coverage [%]"])) if len(table) else math.nan
    answer = (
        f"{len(trials)} trials against the truth: "
        + (
            f"the vehicle sway force's NRMSE is at most "
            f"{format_spec(float(worst['vehicle NRMSE [-]']), '.3f')} ({worst['trial']}) "
            f"without a module failure (bar {NRMSE_BAR:g}); "
            if worst is not None
            else ""
        )
        + f"the ±2 se band holds the truth for a median {format_spec(cover2, '.1f')} % of the "
        f"samples (nominal {format_spec(100 * NOMINAL[2], '.1f')} %)."
    )
    css = (
        "body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1200px;"
        "padding:0 1em;color:#1f2328}.summary{padding:.6em 1em;background:#f6f8fa;"
        "border-left:.5em solid #6e7781}img{max-width:100%}.muted{color:#656d76}" + TABLE_CSS
    )
    head = "".join(f"<th>{html.escape(c)}</th>" for c in table.columns)
    body = "".join(
        "<tr>"
        + "".join(f"<td>{html.escape(_cell(str(c), v))}</td>" for c, v in r.items())
        + "</tr>"
        for _, r in table.iterrows()
    )
    return "".join(
        [
            "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
            f"<title>Validation: {html.escape(campaign.name)}</title><style>{css}</style>",
            "</head><body><p><a href='index.html'>← all reports (index)</a></p>",
            f"<h1>Validation against the truth: <code>{html.escape(campaign.name)}</code></h1>",
            f"<div class='summary'><b>{html.escape(answer)}</b></div>",
            "<p class='muted'>An accuracy check (<code>make validation-page</code>): the only "
            "page that reads the simulated campaign's <code>truth/</code>; no stage and no "
            "other page does. Over each trial's disturbance window; coverage is the share of "
            "samples, which are correlated: the ensemble validation (<code>make "
            "validate</code>) tests the stated uncertainties.</p>",
            "<h2>Per trial</h2>",
            f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>",
            embedded_png(summary_figure(table), "NRMSE and coverage per trial"),
            "<h2>Estimate against truth</h2>",
            embedded_png(overlay_figure(trials), "estimate against truth per trial"),
            "</body></html>\n",
        ]
    )


@click.command()
@click.option("--campaign", type=click.Path(path_type=Path), required=True, help="campaign.toml")
@click.option(
    "--processed",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="PROCESSED folder (reads forces/<trial>.parquet).",
)
@click.option(
    "--reports",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="REPORTS folder; writes validation.html.",
)
def main(campaign: Path, processed: Path, reports: Path) -> None:
    """Write REPORTS/validation.html: each trial's force estimate against the campaign's truth
    (an accuracy check; `make validation-page`)."""
    try:
        camp = load_campaign(campaign, check_logs=False)
        out = reports / "validation.html"
        write_text(out, render_page(camp, processed))
    except PipelineError as err:
        click.echo(f"error: {err}", err=True)
        sys.exit(2)
    click.echo(str(out))


if __name__ == "__main__":
    main()
