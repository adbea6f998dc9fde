"""``llpipe robustness``: leave-one-sensor-out refits, their prediction, Supp. Fig. 3 and table."""

from __future__ import annotations

import math
from pathlib import Path

import click

from pipeline.cli import campaign_option, reports_option, run, warn_all, writes_inside


def _run(
    dynamic: Path,
    campaign_path: Path,
    trial: str | None,
    ring: str | None,
    reports: Path,
    noise_pa: float | None,
    flow_deg: float | None,
) -> list[Path]:
    from pipeline.config import load_campaign
    from pipeline.report.robustness_figure import write_figure
    from pipeline.stages.robustness import run_robustness

    campaign = load_campaign(campaign_path, check_logs=False)
    done = run_robustness(dynamic, campaign, reports, trial, ring, noise_pa)
    warn_all(done.warnings)
    flow = None if flow_deg is None else math.radians(flow_deg)
    written = [*done.written, *write_figure(done.result, reports, flow)]
    click.echo(done.result.sentence)
    return written


@click.command(name="robustness")
@click.argument("dynamic", type=click.Path(path_type=Path))
@campaign_option(
    help="campaign.toml (or the raw folder holding it): ring geometry and fourier_modes."
)
@click.option(
    "--trial",
    default=None,
    help="Trial name [default: first trial with controller 'llff' and disturbance 'low'].",
)
@click.option("--ring", default=None, help="Ring name [default: the manifest's first ring].")
@reports_option("REPORTS folder; writes figures/ and tables/ under it.")
@click.option(
    "--noise-pa",
    type=click.FloatRange(min=0.0),
    default=None,
    help="Module noise sigma [Pa] for the predicted noise term "
    "[default: estimated from the all-module fit's residuals].",
)
@click.option(
    "--flow-deg",
    type=float,
    default=None,
    help="Flow direction in the ring plane as an azimuth from +z towards +y [deg], drawn on "
    "the ring diagram if given.",
)
def command(
    dynamic: Path,
    campaign: Path,
    trial: str | None,
    ring: str | None,
    reports: Path,
    noise_pa: float | None,
    flow_deg: float | None,
) -> None:
    """Leave-one-sensor-out robustness of a ring's sway force (Supp. Fig. 3).

    DYNAMIC is PROCESSED/dynamic/<trial>.parquet (or the PROCESSED/dynamic folder, then
    <trial>.parquet in it). For every module, refits the ring without it with one mode fewer
    and compares with the all-module force; predicts each deviation from the geometry.

    Writes REPORTS/figures/supp_fig3_robustness_<trial>_<ring>.{png,svg} and
    REPORTS/tables/robustness_<trial>_<ring>.{csv,md,json}.
    """
    with writes_inside(reports, campaign=campaign):
        paths = run(_run, dynamic, campaign, trial, ring, reports, noise_pa, flow_deg)
    for p in paths:
        click.echo(f"wrote {p}")
