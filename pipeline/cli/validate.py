"""``llpipe validate``: the stated uncertainties on an ensemble of drawn campaigns."""

from __future__ import annotations

import os
from pathlib import Path

import click

from pipeline.cli import run


def _seeds(text: str) -> list[int]:
    """``0-4`` or ``0,3,7`` (or a mix) as a list of seeds."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            out += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
        except ValueError as err:
            raise click.BadParameter(f"expected seeds like 0-4 or 0,3,7, got {text!r}") from err
    if not out:
        raise click.BadParameter("no seeds")
    return out


def _validate(seeds: list[int], output: Path, work: Path | None, jobs: int) -> list[Path]:
    import pandas as pd

    from pipeline.report.validation_figure import validation_figure
    from pipeline.validation.ensemble import run_validate

    written = run_validate(seeds, output, work or output / "members", click.echo, jobs)
    table = pd.read_csv(output / "coverage.csv", keep_default_na=False, na_values=[""])
    ranks = pd.read_csv(output / "validation_ranks.csv")
    return written + validation_figure(table, ranks, output / "validation")


def _seeds_option(ctx: click.Context, param: click.Parameter, value: str) -> list[int]:
    return _seeds(value)


@click.command(name="validate")
@click.option(
    "--seeds",
    default="0-3",
    show_default=True,
    callback=_seeds_option,
    help="Ensemble members: seeds like 0-4 or 0,3,7 (each seed is one drawn campaign).",
)
@click.option(
    "--output",
    "-o",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder for coverage.{csv,md}, validation.md, validation_ranks.*, validation_z.csv "
    "and validation.{png,svg}.",
)
@click.option(
    "--work",
    type=click.Path(file_okay=False, path_type=Path),
    default=None,
    help="Folder of the members' raw/processed/reports (default: OUTPUT/members); a member "
    "whose raw folder exists is not written again, and make rebuilds only stale outputs.",
)
@click.option(
    "--jobs",
    "-j",
    type=click.IntRange(min=1),
    default=None,
    help="Members run at once, each on its own process and sub-make (default: the number "
    "of cores).",
)
def command(seeds: list[int], output: Path, work: Path | None, jobs: int | None) -> None:
    """Draw short example campaigns from pipeline/data/validation_priors.toml (one per seed),
    run `make forces` on each, compare every stated standard error (clock offset, slope,
    offset, loop width, per-sample ring and vehicle F_y, a trial's mean and RMS F_y) with the
    member's truth/ and write the coverage of +-1 and +-2 sigma with Wilson intervals, pooled
    and per tercile or decile of each drawn parameter, and the rank histograms
    (docs/validation.md)."""
    for path in run(_validate, seeds, output, work, jobs or os.cpu_count() or 1):
        click.echo(str(path))
