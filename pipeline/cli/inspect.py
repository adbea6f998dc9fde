"""``llpipe inspect LOG [--campaign CAMPAIGN.toml] [--json]``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import click

from pipeline.cli import campaign_option, run


def _inspect(log: Path, campaign_path: Path | None, as_json: bool) -> None:
    from pipeline.config import load_campaign
    from pipeline.errors import IngestError
    from pipeline.stages.ingest.inspect import format_report, inspect_log

    campaign = load_campaign(campaign_path, check_logs=False) if campaign_path else None
    report: dict[str, Any] = inspect_log(log, campaign)
    if as_json:
        click.echo(json.dumps(report, indent=2, sort_keys=True))
    else:
        click.echo(format_report(report))
    if report["damage"] is not None:
        d = report["damage"]
        raise IngestError(f"{log.name}: damaged: {d['what']} at byte {d['offset_bytes']}")


@click.command(name="inspect")
@click.argument("log", type=click.Path(path_type=Path))
@campaign_option(
    required=False,
    help="campaign.toml (or its raw folder): adds per-stream checks, failed modules and "
    "ingest's problems.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
def command(log: Path, campaign: Path | None, as_json: bool) -> None:
    """Summarise an MCAP log (a file, or a rosbag2 directory of split files): topics,
    schemas, counts, rates, span, gaps and problems, and suggest the manifest's
    [topics.fields] for the messages found (docs/manifest.md, docs/ingest.md).

    Run it first on a log from the tank. Exit status 0 for a readable log (problems are
    listed), 2 for a damaged or unreadable one (the report still shows what is readable).
    """
    run(_inspect, log, campaign, as_json)
