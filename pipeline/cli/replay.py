"""``llpipe replay``: drive the online estimator from a log, as a robot would have run it."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import campaign_option, run

_PATH = click.Path(path_type=Path)


@click.command(name="replay")
@click.argument("log", type=click.Path(path_type=Path, dir_okay=False, exists=True))
@campaign_option()
@click.option(
    "--calibration",
    type=click.Path(path_type=Path, dir_okay=False),
    required=True,
    help="The trial's PROCESSED/calibration/<name>.json (the manifest names which).",
)
@click.option(
    "--output",
    type=_PATH,
    default=None,
    help="An .mcap to write: one /llpipe/online/forces message per pressure sample, with the "
    "update's wall time.",
)
@click.option(
    "--realtime",
    is_flag=True,
    help="Pace the samples by their stamps (default: as fast as it can).",
)
def command(
    log: Path, campaign: Path, calibration: Path, output: Path | None, realtime: bool
) -> None:
    """Replay LOG, one trial's MCAP log, through pipeline.online, sample by sample.

    Prints how many samples had a valid vehicle force and the wall time of each update
    (median, p99, max) against the 10 ms budget of a 100 Hz control loop; with --output, writes
    what the robot would have had. docs/online.md.
    """
    from pipeline.config import load_campaign
    from pipeline.stages.ingest.replay import BUDGET_NS, replay_log

    camp = run(load_campaign, campaign, False)
    s = run(replay_log, log, camp, calibration, output, realtime)
    click.echo(
        f"{s.trial}: {s.samples} samples, {s.valid} with a valid vehicle force; update "
        f"median {s.update_median_us:.0f} us, p99 {s.update_p99_us:.0f} us, max "
        f"{s.update_max_us:.0f} us ({s.over_budget} over the {BUDGET_NS / 1e3:.0f} us budget "
        f"of a 100 Hz loop); {s.wall_s:.1f} s wall"
    )
    if s.output is not None:
        click.echo(f"{s.output}: written")
