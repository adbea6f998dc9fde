"""``llpipe forces``: ring and vehicle forces from the dynamic pressures."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import run, warn

_PATH = click.Path(path_type=Path)


@click.command(name="forces")
@click.argument("dynamic", type=click.Path(path_type=Path, dir_okay=False))
@click.option(
    "--campaign",
    "campaign",
    type=_PATH,
    required=True,
    help="campaign.toml (or the raw folder holding it).",
)
@click.option(
    "--output", type=_PATH, required=True, help="PROCESSED/forces/<trial>.parquet to write."
)
def command(dynamic: Path, campaign: Path, output: Path) -> None:
    """Fourier-fit each ring per sample (S(23)) and write ring, vehicle and buoyancy forces.

    DYNAMIC is PROCESSED/dynamic/<trial>.parquet. Each ring uses its valid modules with
    min(processing.fourier_modes, floor(valid / 2)) modes; with fewer than
    processing.min_modules valid modules its force is NaN and a warning is printed.
    """
    from pipeline.stages.forces import run_forces

    result = run(run_forces, dynamic, campaign, output)
    for message in result.warnings:
        warn(message)
    click.echo(f"{output}: {len(result.table)} samples")
