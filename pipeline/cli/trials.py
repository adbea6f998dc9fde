"""``llpipe trials``: tracking error, plate cycles and force statistics per trial; Supp. Fig. 7."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import run, warn
from pipeline.config import load_campaign


def _trials(campaign: Path, processed: Path, reports: Path, trial: tuple[str, ...]) -> list[Path]:
    from pipeline.stages.trials import run_trials

    result = run_trials(load_campaign(campaign), processed, reports, list(trial) or None)
    for m in result.metrics:
        for message in m.warnings:
            warn(message)
    return list(result.written)


@click.command(name="trials")
@click.option(
    "--campaign",
    "campaign",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The campaign manifest (RAW/campaign.toml).",
)
@click.option(
    "--processed",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("processed"),
    show_default=True,
    help="PROCESSED folder with the ingest, dynamic and forces outputs.",
)
@click.option(
    "--reports",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("reports"),
    show_default=True,
    help="REPORTS folder; writes tables/ and figures/ there.",
)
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
    and Supp. Fig. 7 as REPORTS/figures/supp_fig7_plate_frequency_amplitude.{png,svg} with
    its data in REPORTS/tables/supp_fig7_plate_frequency_amplitude.{csv,md}.
    """
    for path in run(_trials, campaign, processed, reports, trial):
        click.echo(str(path))
