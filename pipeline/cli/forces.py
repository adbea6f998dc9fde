"""``llpipe forces``: ring and vehicle forces from the dynamic pressures."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, run, warn_all, writes_inside

_PATH = click.Path(path_type=Path)


@click.command(name="forces")
@click.argument("dynamic", type=click.Path(path_type=Path, dir_okay=False))
@campaign_option()
@click.option(
    "--output", type=_PATH, required=True, help="PROCESSED/forces/<trial>.parquet to write."
)
@click.option(
    "--calibration",
    type=click.Path(path_type=Path, dir_okay=False),
    default=None,
    help="The trial's PROCESSED/calibration/<name>.json: its slope and latency standard "
    "errors enter the force standard errors (left out without it).",
)
def command(dynamic: Path, campaign: Path, output: Path, calibration: Path | None) -> None:
    """Fourier-fit each ring per sample (S(23)) and write ring, vehicle and buoyancy forces.

    DYNAMIC is PROCESSED/dynamic/<trial>.parquet. Each ring uses its valid modules, with as
    many modes (up to processing.fourier_modes) as they still observe (processing.mode_rule,
    docs/dynamic-forces.md); with fewer than processing.min_modules valid modules its force is
    NaN and a warning is printed. Every force gets a standard error per sample (*_se_n),
    propagated from the quiet-window noise, the calibration and the latency; the error
    budget and the model-violation monitor go to <trial>.forces.json beside the output.
    """
    from pipeline.stages.forces import run_forces

    with writes_inside(output.parent, campaign=campaign):
        result = run(run_forces, dynamic, campaign, output, calibration)
    warn_all(result.warnings)
    click.echo(f"{output}: {result.rows} samples")
