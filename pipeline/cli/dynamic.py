"""``llpipe dynamic``: calibrated, static-removed, hysteresis-zeroed pressure per module."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, run, warn_all, writes_inside

_PATH = click.Path(path_type=Path)


@click.command(name="dynamic")
@click.argument("ingest_dir", type=click.Path(path_type=Path, file_okay=False))
@campaign_option()
@click.option("--calibration", type=_PATH, required=True, help="PROCESSED/calibration/<name>.json.")
@click.option(
    "--output", type=_PATH, required=True, help="PROCESSED/dynamic/<trial>.parquet to write."
)
@click.option(
    "--trial",
    default=None,
    help="Trial name in the manifest (for its quiet_window_s); default: the output's stem.",
)
def command(
    ingest_dir: Path, campaign: Path, calibration: Path, output: Path, trial: str | None
) -> None:
    """Counts -> Pa -> minus static (from attitude) -> minus hysteresis offsets.

    Reads INGEST_DIR (PROCESSED/ingest/<log>/) and the calibration; writes the long table
    OUTPUT (one row per sample and module: dp_pa, static_dp_pa, offset_pa, dynamic_dp_pa,
    valid, failure) and the sidecar <trial>.offsets.json (quiet window and offsets). The quiet
    window comes from the manifest's quiet_window_s, else the log's events, else the data.
    """
    from pipeline.stages.dynamic import offsets_path, run_dynamic

    with writes_inside(output.parent, campaign=campaign):
        result = run(run_dynamic, ingest_dir, campaign, calibration, output, trial)
    warn_all(result.warnings)
    w = result.window
    click.echo(
        f"{output}: {result.rows} rows; quiet window {w.duration_s:.2f} s from "
        f"{w.source}; {len(result.failures)} failure interval(s); offsets in "
        f"{offsets_path(output)}"
    )
