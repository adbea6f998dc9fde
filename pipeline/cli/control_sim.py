"""``llpipe control-sim``: the closed-loop control study (Supp. Table 1, Fig. 4)."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import reports_option, run, writes_inside


def control_sim(config: Path | None, reports: Path, quick: bool) -> list[Path]:
    """Run the study and write the table and figures under ``reports``; returns the paths."""
    from pipeline.io.tables import write_table
    from pipeline.report.control_figures import write_figures
    from pipeline.sim.control_config import load_config
    from pipeline.sim.control_study import run_study

    cfg = load_config(config)
    if quick:
        cfg = cfg.quick()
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
def command(config: Path | None, reports: Path, quick: bool) -> None:
    """1-DOF closed-loop simulation: PID, LLFF, sliding mode, adaptive sliding mode and the
    adaptive lateral line, for the model forms S(29a-c) and two noise levels (docs/control-sim.md).

    Deterministic for the configuration's seeds.
    """
    with writes_inside(reports):
        paths = run(control_sim, config, reports, quick)
    click.echo(f"control-sim: wrote {len(paths)} files under {reports}")
