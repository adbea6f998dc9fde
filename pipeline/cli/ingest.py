"""``llpipe ingest LOG --campaign CAMPAIGN.toml --output DIR [--recover]``."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, run, warn, warn_all, writes_inside


def _ingest(log: Path, campaign_path: Path, output: Path, recover: bool) -> None:
    from pipeline.config import load_campaign
    from pipeline.stages.ingest import ingest_log

    campaign = load_campaign(campaign_path, check_logs=False)
    result = ingest_log(log, campaign, output, recover=recover)
    rec = result.summary.get("recovered")
    problems = [
        p
        for p in result.summary["problems"]
        if not (rec and p.startswith("damaged log:"))  # said below, with the byte counts
    ]
    warn_all([*problems, *result.summary["warnings"]], prefix=f"{log.name}: ")
    if rec:
        where = (
            f" at byte {rec['damage_offset_bytes']}"
            if rec["damage_offset_bytes"] is not None
            else ""
        )
        total = rec["messages_in_summary"]
        of = f" of {total}" if total else ""
        by_topic = rec.get("messages_lost_by_topic") or {}
        per = "; lost per topic: " + ", ".join(f"{t} {n}" for t, n in by_topic.items())
        warn(
            f"{log.name}: recovered {rec['messages_salvaged']}{of} messages "
            f"({rec['damage']}{where}; {100 * rec['bytes_lost_fraction']:.1f} % of the file "
            f"lost, {rec['chunks_dropped_crc']} damaged chunks dropped"
            f"{per if by_topic else ''})"
        )


@click.command(name="ingest")
@click.argument("log", type=click.Path(path_type=Path))
@campaign_option(
    help="campaign.toml (or the raw folder holding it): topics, rings, world_up, max_gap_s."
)
@click.option(
    "--output",
    required=True,
    type=click.Path(path_type=Path, file_okay=False),
    help="Output folder (created or replaced atomically), e.g. processed/ingest/<log>.",
)
@click.option(
    "--recover",
    is_flag=True,
    help="Salvage every complete message before damage instead of failing; says what was lost.",
)
def command(log: Path, campaign: Path, output: Path, recover: bool) -> None:
    """Convert one MCAP log (JSON or ROS 2; a file or a rosbag2 directory) into Parquet
    tables per stream.

    Writes <ring>.parquet, pose.parquet, plate.parquet, controller.parquet, events.parquet,
    aligned.parquet (pose, g_b, roll/pitch, plate and controller state on each ring's pressure
    sample times) and ingest.json (per-stream statistics, failures, problems, the input hash).
    Every problem found (disorder, duplicates, gaps, invalid poses, failed modules) is also
    printed as a warning on stderr.
    """
    with writes_inside(output, campaign=campaign):
        run(_ingest, log, campaign, output, recover)
