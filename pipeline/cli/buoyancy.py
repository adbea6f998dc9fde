"""``llpipe buoyancy``: Supp. Fig. 2a/2b, static sway force against the dynamic one."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, processed_option, reports_option, run, writes_inside


@click.command(name="buoyancy")
@campaign_option()
@processed_option("PROCESSED folder; reads every trial's forces/<trial>.parquet.")
@reports_option("REPORTS folder; writes figures/ under it.")
def command(campaign: Path, processed: Path, reports: Path) -> None:
    """Static sway force over roll x pitch with the trials' operating region (Supp. Fig. 2a)
    and probability histograms of |static| and |dynamic| sway force over all trials (2b).

    Writes REPORTS/figures/supp_fig2a_static_sway_contour.{png,svg} and
    REPORTS/figures/supp_fig2b_force_histograms.{png,svg}.
    """
    from pipeline.report.buoyancy import write_buoyancy_figures

    with writes_inside(reports, campaign=campaign):
        paths, s = run(write_buoyancy_figures, campaign, processed, reports)
    click.echo(
        f"{len(paths)} files in {reports}/figures: median |static| {s.median_static_n:.1f} N, "
        f"|dynamic| {s.median_dynamic_n:.1f} N (static {s.ratio:.1f}x dynamic)"
    )
