"""``llpipe calibration-report``: the reviewable HTML page of one calibration."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from pipeline.cli import campaign_option, run, writes_inside

if TYPE_CHECKING:
    from pipeline.report.calibration_page import ReportFiles


def _report(
    cal: Path,
    ingest: Path,
    output: Path,
    reports: Path | None,
    campaign_path: Path | None,
    previous: Path | None,
) -> ReportFiles:
    from pipeline.config import load_campaign
    from pipeline.report.calibration_page import write_calibration_report

    order = None
    served: dict[str, list[str]] | None = None
    geometry: dict[str, tuple[float, float]] | None = None
    if campaign_path is not None:
        camp = load_campaign(campaign_path, check_logs=False)
        order = [c.name for c in camp.calibrations]
        served = {c: [t.name for t in camp.trials if t.calibration == c] for c in order}
        geometry = {r.name: (r.radius_m, r.segment_length_m) for r in camp.vehicle.rings}
    return write_calibration_report(cal, ingest, output, reports, order, previous, served, geometry)


@click.command()
@click.argument("cal", type=click.Path(dir_okay=False, path_type=Path), metavar="CAL.json")
@click.option(
    "--ingest",
    required=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Ingest folder of the calibration log (PROCESSED/ingest/<log>/).",
)
@click.option(
    "--output",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="HTML page to write, e.g. REPORTS/calibration/NAME.html.",
)
@click.option(
    "--reports",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="REPORTS folder for tables/ and figures/ [default: the output's parent's parent].",
)
@campaign_option(
    required=False,
    help="campaign.toml (or its raw folder); finds the previous calibration (manifest order) "
    "beside CAL.json.",
)
@click.option(
    "--previous",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Previous calibration JSON for the drift table (overrides --campaign's choice).",
)
def command(
    cal: Path,
    ingest: Path,
    output: Path,
    reports: Path | None,
    campaign: Path | None,
    previous: Path | None,
) -> None:
    """Write the calibration report of CAL.json: one self-contained HTML page.

    The page shows every module's fit and residuals, Supp. Tables 2-4, R^2 mean +- std, the
    flags in plain words, drift against the previous calibration and provenance, with
    green/amber/red badges. Also writes REPORTS/tables/supp_table{2,3,4}_<name>.{csv,md} and
    REPORTS/figures/supp_fig5_<name>.{png,svg}.
    """
    with writes_inside(output.parent, reports or output.parent.parent, campaign=campaign):
        files = run(_report, cal, ingest, output, reports, campaign, previous)
    words = {"ok": "all fine", "flagged": "needs a look", "failed": "a module failed"}
    click.echo(f"{files.page}: {words.get(files.status, files.status)}")
