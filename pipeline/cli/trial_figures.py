"""``llpipe trial-figures``: Supp. Fig. 7 and each trial's force figure, from the trial tables."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, processed_option, reports_option, run, writes_inside


def _figures(campaign: Path, processed: Path, reports: Path, trial: tuple[str, ...]) -> list[Path]:
    from pipeline.config import load_campaign
    from pipeline.report.trial_figures import write_trial_figures

    return write_trial_figures(
        load_campaign(campaign, check_logs=False), processed, reports, list(trial) or None
    )


@click.command(name="trial-figures")
@campaign_option()
@processed_option("PROCESSED folder; reads forces/<trial>.parquet.")
@reports_option("REPORTS folder; reads tables/trials.csv, writes figures/.")
@click.option(
    "--trial",
    multiple=True,
    help="Draw only this trial's force figure (repeatable); default: every trial in the table.",
)
def command(campaign: Path, processed: Path, reports: Path, trial: tuple[str, ...]) -> None:
    """Draw the figures of the trial analysis from the tables `llpipe trials` wrote.

    Writes Supp. Fig. 7 (plate frequency vs amplitude per controller and disturbance) as
    REPORTS/figures/supp_fig7_plate_frequency_amplitude.{png,svg} and, per trial, the dynamic
    vehicle force with its +-2 standard-error band and the disturbance window shaded, as
    REPORTS/figures/trial_forces_<trial>.{png,svg}.
    """
    with writes_inside(reports, campaign=campaign):
        paths = run(_figures, campaign, processed, reports, trial)
    for path in paths:
        click.echo(str(path))
