"""``llpipe pressure-figure``: Supp. Fig. 6a/b/c, module pressures at each processing step."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, reports_option, run, writes_inside


@click.command(name="pressure-figure")
@click.argument("dynamic", type=click.Path(path_type=Path, dir_okay=False))
@campaign_option(
    required=False,
    help="campaign.toml (or its raw folder): checks the table's rings against the manifest.",
)
@reports_option("REPORTS folder; writes figures/ under it.")
@click.option("--trial", default=None, help="Trial name in the file names; default: stem.")
def command(dynamic: Path, campaign: Path | None, reports: Path, trial: str | None) -> None:
    """Total pressure of every module of every ring, after static removal and after hysteresis
    removal, for one trial (pick a passive one): Supp. Fig. 6a/b/c.

    DYNAMIC is PROCESSED/dynamic/<trial>.parquet (its <trial>.offsets.json, if present, shades
    the quiet window). Writes REPORTS/figures/supp_fig6a_total_pressure_<trial>,
    supp_fig6b_static_removed_<trial> and supp_fig6c_hysteresis_removed_<trial> (.png, .svg).
    """
    from pipeline.report.pressure_figure import write_pressure_figures

    with writes_inside(reports, campaign=campaign):
        paths = run(write_pressure_figures, dynamic, reports, trial, campaign)
    click.echo(f"{len(paths)} files in {reports}/figures")
