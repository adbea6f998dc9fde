"""``llpipe export-mcap``: a trial's pose, dynamic pressures and forces for Foxglove replay."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import run, writes_inside


def _export(
    ingest: Path, dynamic: Path, forces: Path, output: Path, trial: str | None
) -> tuple[Path, dict[str, int]]:
    from pipeline.stages.export_mcap import export_mcap

    result = export_mcap(ingest, dynamic, forces, output, trial)
    return result.output, result.counts


@click.command(name="export-mcap")
@click.option(
    "--ingest",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="The trial log's ingest folder (PROCESSED/ingest/<log>) with pose.parquet.",
)
@click.option(
    "--dynamic",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The dynamic stage's table (PROCESSED/dynamic/<trial>.parquet).",
)
@click.option(
    "--forces",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The forces stage's table (PROCESSED/forces/<trial>.parquet).",
)
@click.option(
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The .mcap file to write.",
)
@click.option("--trial", default=None, help="Trial name recorded in the file's metadata.")
def command(ingest: Path, dynamic: Path, forces: Path, output: Path, trial: str | None) -> None:
    """Write one trial as an MCAP file to scrub through in Foxglove.

    Topics (JSON, Foxglove-compatible schemas): /mocap/pose (foxglove.PoseInFrame), /tf
    (foxglove.FrameTransform, mocap frame -> vehicle), /llpipe/<ring>/dynamic_pressure (per
    module [Pa]), /llpipe/<ring>/force and /llpipe/forces (fy_n, fz_n, static_fy_n,
    static_fz_n [N]) and /llpipe/plate when the log has a plate stream. Chunked, zstd, CRCs.
    Also writes the Foxglove layout <output stem>.layout.json next to it (import it in
    Foxglove: Layouts, Import from file).
    """
    with writes_inside(output.parent):
        path, counts = run(_export, ingest, dynamic, forces, output, trial)
    total = sum(counts.values())
    click.echo(f"{path}: {total} messages on {len(counts)} topics")
