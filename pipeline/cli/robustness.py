"""``llpipe robustness``: leave-one-sensor-out refits, their prediction, Supp. Fig. 3 and table."""

from __future__ import annotations

import math
from pathlib import Path

import click

from pipeline.cli import run, warn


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
    from pipeline.errors import StageError
    from pipeline.report.robustness_figure import write_figure
    from pipeline.stages.robustness import default_trial, robustness, write_outputs

    campaign = load_campaign(campaign_path, check_logs=False)
    name = trial or default_trial(campaign)
    if trial is not None:
        campaign.trial(name)  # must be a trial of the manifest
    ring_name = ring or campaign.vehicle.ring_names[0]
    path = dynamic / f"{name}.parquet" if dynamic.is_dir() else dynamic
    if not path.is_file():
        raise StageError(f"{path}: dynamic table not found")
    if path.stem != name:
        warn(f"{path.name}: file name does not match trial {name!r}")
    result = robustness(path, campaign, name, ring_name, noise_pa)
    if result.n_excluded:
        warn(
            f"{path.name}: ring {ring_name}: {result.n_excluded} of "
            f"{result.n_excluded + result.n_samples} samples left out (a module not valid)"
        )
    flow = None if flow_deg is None else math.radians(flow_deg)
    written = write_outputs(result, reports, path)
    written += write_figure(result, reports, flow)
    click.echo(result.sentence)
    return written


@click.command(name="robustness")
@click.argument("dynamic", type=click.Path(path_type=Path))
@click.option(
    "--campaign",
    "campaign_path",
    required=True,
    type=click.Path(exists=True, path_type=Path),
    help="campaign.toml (or the raw folder holding it): ring geometry and fourier_modes.",
)
@click.option(
    "--trial",
    default=None,
    help="Trial name [default: first trial with controller 'llff' and disturbance 'low'].",
)
@click.option("--ring", default=None, help="Ring name [default: the manifest's first ring].")
@click.option(
    "--reports",
    default=Path("reports"),
    show_default=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Reports folder; writes figures/ and tables/ under it.",
)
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
    campaign_path: Path,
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
    paths = run(_run, dynamic, campaign_path, trial, ring, reports, noise_pa, flow_deg)
    for p in paths:
        click.echo(f"wrote {p}")
