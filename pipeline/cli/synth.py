"""``llpipe synth``: write the example campaign (manifest, MCAP logs, truth/) into a raw folder."""

from __future__ import annotations

from pathlib import Path

import click

from pipeline.cli import run, writes_inside
from pipeline.physics.hydro import HYDRODYNAMICS
from pipeline.sim.campaign import default_campaign, write_campaign
from pipeline.sim.hydro_setup import with_hydrodynamics
from pipeline.sim.spec import CampaignSpec


def long_campaign(spec: CampaignSpec, duration_s: float) -> CampaignSpec:
    """The campaign cut down to one calibration and one passive trial lasting ``duration_s``
    [s] (the plate runs from the end of the quiet window to 90 % of it): a long log for the
    memory measurements of docs/reliability.md, too big to keep in git."""
    from dataclasses import replace

    from pipeline.sim.spec import QUIET_S, SynthError

    if not QUIET_S + 10.0 <= duration_s <= 6 * 3600.0:
        raise SynthError(f"--long-trial-s must lie in [{QUIET_S + 10:g}, 21600], got {duration_s}")
    trial = spec.trials[0]
    plate = replace(trial.plate, t_on_s=QUIET_S, t_off_s=0.9 * duration_s)
    long = replace(
        trial, name="long-1", log="trial_long_1.mcap", plate=plate, duration_s=duration_s
    )
    cal = next(c for c in spec.calibrations if c.name == trial.calibration)
    return replace(spec, calibrations=(cal,), trials=(long,))


def _synth(
    output: Path,
    seed: int,
    encoding: str,
    duration_scale: float,
    force: bool,
    long_trial_s: float | None,
    hydrodynamics: str,
    clean: bool,
    ring_format: str = "counts",
    sensors: str = "differential",
    repeats: int = 3,
) -> None:
    spec = with_hydrodynamics(
        default_campaign(duration_scale, repeats=repeats, clean=clean, sensors=sensors),
        hydrodynamics,
    )
    if long_trial_s is not None:
        spec = long_campaign(spec, long_trial_s)
    results = write_campaign(
        spec, output, seed=seed, encoding=encoding, force=force, ring_format=ring_format
    )
    n_msgs = sum(sum(r.messages.values()) for r in results)
    size = sum(r.size_bytes for r in results)
    click.echo(
        f"synth: wrote {len(results)} logs ({n_msgs} messages, {size / 1e6:.1f} MB, "
        f"{encoding}, {'clean' if clean else 'realistic'}, {sensors} modules, rings in "
        f"{ring_format}) and campaign.toml into {output}"
    )


@click.command(name="synth")
@click.option(
    "--output",
    "-o",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Raw folder to write: campaign.toml, *.mcap and truth/.",
)
@click.option(
    "--seed", type=int, default=0, show_default=True, help="Random seed (same seed, same bytes)."
)
@click.option(
    "--encoding",
    type=click.Choice(["json", "ros2"]),
    default="json",
    show_default=True,
    help="Message encoding: JSON + jsonschema (Foxglove) or ROS 2 CDR.",
)
@click.option(
    "--duration-scale",
    type=float,
    default=1.0,
    show_default=True,
    help="Scale of the disturbed part of each trial and of the holds (0.1 for a quick campaign).",
)
@click.option(
    "--repeats",
    type=click.IntRange(1, 20),
    default=3,
    show_default=True,
    help="Repeats of each PID and LLFF case (the campaign has 2 + 4 x repeats + 1 trials).",
)
@click.option("--force", is_flag=True, help="Overwrite an existing campaign in --output.")
@click.option(
    "--long-trial-s",
    type=float,
    default=None,
    help="Instead: one calibration and one passive trial this long [s] (e.g. 3600 for the "
    "1-hour log of docs/reliability.md).",
)
@click.option(
    "--hydrodynamics",
    type=click.Choice(list(HYDRODYNAMICS)),
    default=HYDRODYNAMICS[0],
    show_default=True,
    help="Hull-flow model: measured (potential-flow inertia with Froude-Krylov, measured "
    "separated-flow Cp, KC-dependent coefficients) or source (S(24)/S(27) as corrected).",
)
@click.option(
    "--clean",
    is_flag=True,
    help="No tank imperfections (one clock, no history-dependent hysteresis or drift, equal "
    "module noise): the campaign for tight physics checks. Default: realistic (docs/synth.md).",
)
@click.option(
    "--ring-format",
    type=click.Choice(["counts", "float32-pa"]),
    default="counts",
    show_default=True,
    help="Ring messages: ADC counts (lateral_line RingSample) or, as a pressure driver "
    "publishes them, std_msgs/msg/Float32MultiArray in Pa (with the matching "
    "[topics.fields] in campaign.toml; needs --encoding ros2).",
)
@click.option(
    "--sensors",
    type=click.Choice(["differential", "absolute"]),
    default="differential",
    show_default=True,
    help="Module kind: the source's two-port differential modules, or one-port absolute "
    "MS5837-02BA-like modules (ports = 1) with calibration holds at several depths; "
    "absolute needs --clean (docs/synth.md).",
)
def command(
    output: Path,
    seed: int,
    encoding: str,
    duration_scale: float,
    repeats: int,
    force: bool,
    long_trial_s: float | None,
    hydrodynamics: str,
    clean: bool,
    ring_format: str,
    sensors: str,
) -> None:
    """Write the example campaign: two calibrations with seven static holds each, passive, PID
    and LLFF trials under a low (~0.3 Hz) and a high (~0.6 Hz) wave disturbance, one LLFF trial
    with a failing module, the campaign.toml manifest and the ground truth under truth/ (for
    tests only; no stage reads it). Realistic by default: clock latency and drift between the
    pressure and mocap clocks, history-dependent hysteresis, zero drift, per-module noise and
    stirred flow in the calibration holds; --clean switches them off. Deterministic: the same
    seed writes byte-identical files. --sensors absolute writes the same campaign with one-port
    absolute modules instead.
    """
    with writes_inside(output):
        run(
            _synth,
            output,
            seed,
            encoding,
            duration_scale,
            force,
            long_trial_s,
            hydrodynamics,
            clean,
            ring_format,
            sensors,
            repeats,
        )
