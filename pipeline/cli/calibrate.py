"""``llpipe calibrate``: fit counts = offset + slope dP_s per module from a calibration log."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from pipeline.cli import campaign_option, run, warn_all, writes_inside


def _calibrate(ingest_dir: Path, campaign_path: Path, name: str, output: Path) -> dict[str, Any]:
    from pipeline.config import load_campaign
    from pipeline.io.atomic import write_json
    from pipeline.stages.calibrate import calibrate

    campaign = load_campaign(campaign_path, check_logs=False)
    doc = calibrate(ingest_dir, campaign, name)
    write_json(output, doc)
    return doc


@click.command()
@click.argument(
    "ingest_dir",
    type=click.Path(exists=True, file_okay=False, path_type=Path),
    metavar="INGEST_DIR",
)
@campaign_option(
    help="campaign.toml (or the raw folder holding it): geometry, ADC bits, processing settings."
)
@click.option("--name", required=True, help="Calibration name in the manifest ([[calibration]]).")
@click.option(
    "--output",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="Calibration JSON to write, e.g. PROCESSED/calibration/NAME.json.",
)
def command(ingest_dir: Path, campaign: Path, name: str, output: Path) -> None:
    """Find the static holds of a calibration log and fit every sensor module.

    INGEST_DIR is the ingest folder of the calibration log (PROCESSED/ingest/<log>/). Holds are
    periods in which the gravity direction is steady (or those marked by /events `hold`
    markers); each module's counts are regressed on the hydrostatic pressure difference of the
    hold attitudes. Writes slope, offset, R^2, standard errors, residual RMS and flags per
    module (docs/calibration.md).
    """
    with writes_inside(output.parent, campaign=campaign):
        doc = run(_calibrate, ingest_dir, campaign, name, output)
    warn_all(doc.get("warnings", []), prefix=f"{doc['log']}: ")
    warn_all(
        f"{doc['calibration']}: {s['ring']} module {s['module']}: {'; '.join(s['flags'])}"
        for s in doc["sensors"]
        if s["flags"]
    )
    r2 = doc["r2_mean"]
    r2_text = f"R^2 {r2:.4f} +- {doc['r2_std']:.4f}" if r2 is not None else "no usable module"
    click.echo(
        f"{output}: {len(doc['holds'])} holds ({doc['hold_source']}), "
        f"{len(doc['sensors'])} modules, {doc['n_failed']} failed, {r2_text}"
    )
