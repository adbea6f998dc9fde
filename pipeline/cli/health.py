"""``llpipe health``: the campaign health page (module validity, clock check, drift)."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, processed_option, reports_option, run, writes_inside


def _health(campaign: Path, processed: Path, reports: Path) -> list[Path]:
    from pipeline.config import load_campaign
    from pipeline.report.health_page import write_health_page

    return [write_health_page(load_campaign(campaign, check_logs=False), processed, reports)]


@click.command(name="health")
@campaign_option()
@processed_option(
    "PROCESSED folder; reads dynamic/<trial>.parquet, their .offsets.json sidecars and "
    "calibration/<name>.json."
)
@reports_option("REPORTS folder; writes health.html.")
def command(campaign: Path, processed: Path, reports: Path) -> None:
    """Write REPORTS/health.html: can every trial's sensors, clocks and calibration be trusted?

    Per ring, a module x time heat map of the valid fraction of every trial's samples with the
    module failures the dynamic stage recorded; per trial and ring, the trial's own clock-offset
    estimate with its standard error against the estimate of its calibration; every module's
    slope and each calibration's clock offset over the campaign (docs/reports.md).
    """
    with writes_inside(reports, campaign=campaign):
        paths = run(_health, campaign, processed, reports)
    for path in paths:
        click.echo(str(path))
