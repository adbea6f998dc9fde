"""``llpipe report``: the report index (index.html, index.json) with provenance."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, reports_option, run, warn, writes_inside
from pipeline.config import load_campaign
from pipeline.errors import StageError


def _report(campaign: Path, reports: Path, processed: Path | None, strict: bool) -> list[Path]:
    from pipeline.report.index import build_report

    result = build_report(load_campaign(campaign), reports, processed)
    if result.missing:
        message = f"{reports}: missing report items: {', '.join(result.missing)}"
        if strict:
            raise StageError(message)
        warn(message)
    return list(result.written)


@click.command(name="report")
@campaign_option(
    help="campaign.toml (or the raw folder holding it); it and every log it names are hashed."
)
@reports_option("REPORTS folder to index; writes index.html, index.json, provenance.json.")
@click.option(
    "--processed",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="PROCESSED folder: also check that each log's ingest output was built from it.",
)
@click.option(
    "--strict",
    is_flag=True,
    help="Fail (exit 2) when an expected item is missing instead of warning.",
)
def command(campaign: Path, reports: Path, processed: Path | None, strict: bool) -> None:
    """Write REPORTS/index.html and REPORTS/index.json listing every figure and table.

    Finds the outputs by their agreed file names (docs/reports.md), maps them to ids
    (supp-fig-2a ... supp-table-4, trial-comparison, robustness-table,
    calibration-report-<name>, ...), lists expected items that are missing, and records the
    provenance (SHA-256 of the manifest and every log, versions, git commit) in the page and
    in REPORTS/provenance.json. Output is deterministic: no time stamps.
    """
    with writes_inside(reports, campaign=campaign):
        paths = run(_report, campaign, reports, processed, strict)
    for path in paths:
        click.echo(str(path))
