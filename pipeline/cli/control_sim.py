"""``llpipe control-sim``: the closed-loop control study (Supp. Table 1, Fig. 4)."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import reports_option, run, writes_inside
from pipeline.sim.sensing import SENSING_MODES


def control_sim(
    config: Path | None, reports: Path, quick: bool, sensing: str | None = None
) -> list[Path]:
    """Run the study and write the table and figures under ``reports``; returns the paths.

    ``sensing`` overrides the configuration's ``[sensing] mode`` (None: keep it).
    """
    from dataclasses import replace

    from pipeline.io.tables import write_table
    from pipeline.report.control_figures import write_figures
    from pipeline.sim.control_config import load_config
    from pipeline.sim.control_study import run_study

    cfg = load_config(config)
    if quick:
        cfg = cfg.quick()
    if sensing is not None:
        cfg = replace(cfg, sensing=replace(cfg.sensing, mode=sensing))
    result = run_study(cfg)
    paths = write_table(result.table, reports / "tables" / "supp_table1_control_sim")
    paths += write_figures(result, reports / "figures")
    return paths


@click.command(name="control-sim")
@click.option(
    "--config",
    "config",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Study configuration TOML (default: the packaged pipeline/data/control_sim.toml).",
)
@reports_option(
    "REPORTS folder; writes tables/supp_table1_control_sim.{csv,md} and "
    "figures/supp_fig4{a,b,c,d}_*.{png,svg} under it."
)
@click.option(
    "--quick", is_flag=True, help="Shorter run with fewer seeds (the config's quick_* keys)."
)
@click.option(
    "--sensing",
    type=click.Choice(SENSING_MODES),
    default=None,
    help="What LLFF and the adaptive lateral line feed forward: the online estimator's force "
    "from simulated counts, or the ideal fit of the readings (default: the config's "
    "[sensing] mode, estimator in the packaged one).",
)
def command(config: Path | None, reports: Path, quick: bool, sensing: str | None) -> None:
    """1-DOF closed-loop simulation: PID, LLFF, sliding mode, adaptive sliding mode and the
    adaptive lateral line, for the model forms S(29a-c) and two noise levels (docs/control-sim.md).

    Deterministic for the configuration's seeds.
    """
    with writes_inside(reports):
        paths = run(control_sim, config, reports, quick, sensing)
    click.echo(f"control-sim: wrote {len(paths)} files under {reports}")
