"""``llpipe forces``: ring and vehicle forces from the dynamic pressures."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, run, warn

_PATH = click.Path(path_type=Path)


@click.command(name="forces")
@click.argument("dynamic", type=click.Path(path_type=Path, dir_okay=False))
@campaign_option()
@click.option(
    "--output", type=_PATH, required=True, help="PROCESSED/forces/<trial>.parquet to write."
)
def command(dynamic: Path, campaign: Path, output: Path) -> None:
    """Fourier-fit each ring per sample (S(23)) and write ring, vehicle and buoyancy forces.

    DYNAMIC is PROCESSED/dynamic/<trial>.parquet. Each ring uses its valid modules, with as
    many modes (up to processing.fourier_modes) as they still observe (processing.mode_rule,
    docs/dynamic-forces.md); with fewer than processing.min_modules valid modules its force is
    NaN and a warning is printed.
    """
    from pipeline.stages.forces import run_forces

    result = run(run_forces, dynamic, campaign, output)
    for message in result.warnings:
        warn(message)
    click.echo(f"{output}: {len(result.table)} samples")
