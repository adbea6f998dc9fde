"""``llpipe buoyancy``: Supp. Fig. 2a/2b, static sway force against the dynamic one."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, run

_PATH = click.Path(path_type=Path)


@click.command(name="buoyancy")
@campaign_option()
@click.option(
    "--forces-dir",
    type=click.Path(path_type=Path, file_okay=False),
    default=Path("processed/forces"),
    show_default=True,
    help="Folder of every trial's forces table (<trial>.parquet).",
)
@click.option(
    "--output-dir",
    type=click.Path(path_type=Path, file_okay=False),
    default=Path("reports/figures"),
    show_default=True,
    help="Where the figures go.",
)
def command(campaign: Path, forces_dir: Path, output_dir: Path) -> None:
    """Static sway force over roll x pitch with the trials' operating region (Supp. Fig. 2a)
    and probability histograms of |static| and |dynamic| sway force over all trials (2b).

    Writes supp_fig2a_static_sway_contour.{png,svg} and supp_fig2b_force_histograms.{png,svg}.
    """
    from pipeline.report.buoyancy import write_buoyancy_figures

    paths, s = run(write_buoyancy_figures, campaign, forces_dir, output_dir)
    click.echo(
        f"{len(paths)} files in {output_dir}: median |static| {s.median_static_n:.1f} N, "
        f"|dynamic| {s.median_dynamic_n:.1f} N (static {s.ratio:.1f}x dynamic)"
    )
