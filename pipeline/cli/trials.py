"""``llpipe trials``: tracking error, plate cycles and force statistics per trial (the tables)."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import (
    campaign_option,
    processed_option,
    reports_option,
    run,
    warn_all,
    writes_inside,
)
from pipeline.config import load_campaign


def _trials(campaign: Path, processed: Path, reports: Path, trial: tuple[str, ...]) -> list[Path]:
    from pipeline.stages.trials import run_trials

    result = run_trials(load_campaign(campaign), processed, reports, list(trial) or None)
    warn_all(w for m in result.metrics for w in m.warnings)
    return list(result.written)


@click.command(name="trials")
@campaign_option()
@processed_option("PROCESSED folder with the ingest, dynamic and forces outputs.")
@reports_option("REPORTS folder; writes tables/ there.")
@click.option(
    "--trial",
    multiple=True,
    help="Analyse only this trial (repeatable); default: every trial of the campaign.",
)
def command(campaign: Path, processed: Path, reports: Path, trial: tuple[str, ...]) -> None:
    """Per-trial sway tracking error, plate frequency/amplitude and force statistics.

    Writes REPORTS/tables/trials.{csv,md} (one row per trial: mean and RMS of |y - y_d| / D over
    the disturbance window, plate frequency and amplitude per cycle as mean and std, dynamic
    and static sway force statistics), REPORTS/tables/trial_comparison.{csv,md} (per
    disturbance: PID vs LLFF averaged over repeats, improvement in %, passive for reference)
    and the data of Supp. Fig. 7 in REPORTS/tables/supp_fig7_plate_frequency_amplitude.{csv,md}.
    `llpipe trial-figures` draws the figures from these tables.
    """
    with writes_inside(reports, campaign=campaign):
        paths = run(_trials, campaign, processed, reports, trial)
    for path in paths:
        click.echo(str(path))
