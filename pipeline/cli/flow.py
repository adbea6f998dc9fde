"""``llpipe flow``: the relative and ambient flow at each ring from its Fourier modes."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, run, warn_all, writes_inside
from pipeline.physics.flow_inversion import ACCEL_LOWPASS_HZ, CROSSOVER_HZ

_PATH = click.Path(path_type=Path)
_FILE = click.Path(path_type=Path, dir_okay=False)


@click.command(name="flow")
@click.argument("dynamic", type=_FILE)
@click.option("--forces", type=_FILE, required=True, help="PROCESSED/forces/<trial>.parquet.")
@click.option(
    "--ingest",
    type=click.Path(path_type=Path, file_okay=False),
    required=True,
    help="PROCESSED/ingest/<log>/ of the trial (pose and attitude).",
)
@campaign_option()
@click.option("--output", type=_PATH, required=True, help="PROCESSED/flow/<trial>.parquet.")
@click.option(
    "--hydrodynamics",
    type=click.Choice(["measured", "source"]),
    default="measured",
    show_default=True,
    help="The hull-flow model inverted (docs/synth.md 'Hydrodynamics').",
)
@click.option(
    "--crossover-hz",
    type=float,
    default=CROSSOVER_HZ,
    show_default=True,
    help="Velocity filter crossover: the integrated acceleration is kept above it [Hz].",
)
@click.option(
    "--lowpass-hz",
    type=float,
    default=ACCEL_LOWPASS_HZ,
    show_default=True,
    help="Zero-phase low-pass of the ring's mode 1 before the inversion [Hz]; 0: none "
    "(docs/flow.md F1).",
)
@click.option(
    "--mode2/--no-mode2",
    default=False,
    show_default=True,
    help="Take the velocity below the crossover from the mode-2 speed (a steady current) "
    "instead of leaving it out (docs/flow.md).",
)
def command(
    dynamic: Path,
    forces: Path,
    ingest: Path,
    campaign: Path,
    output: Path,
    hydrodynamics: str,
    crossover_hz: float,
    lowpass_hz: float,
    mode2: bool,
) -> None:
    """Invert the hull-flow model for the flow at each ring (docs/flow.md).

    DYNAMIC is PROCESSED/dynamic/<trial>.parquet. Per ring and sample: the relative-flow
    acceleration (mode 1 and the inertia model, the hull's own acceleration from the mocap
    removed), the relative-flow velocity (the integrated acceleration above the crossover;
    with --mode2 the mode-2 speed below it), the ambient flow's acceleration and velocity in
    the world frame,
    each with a standard error from the forces table's and a flag where it is observable
    (else NaN). A summary per ring (amplitude, dominant frequency, direction, KC) goes to
    <trial>.flow.json beside the output.
    """
    from pipeline.stages.flow import run_flow

    with writes_inside(output.parent, campaign=campaign):
        result = run(
            run_flow, dynamic, forces, ingest, campaign, output, hydrodynamics, crossover_hz,
            mode2, lowpass_hz or None,
        )  # fmt: skip
    warn_all(result.warnings)
    click.echo(f"{output}: {len(result.table)} samples")
