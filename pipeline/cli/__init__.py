"""The ``llpipe`` command group: one thin subcommand per stage, loaded lazily.

Each subcommand lives in ``pipeline/cli/<module>.py`` as a click command called ``command``; it
parses options, calls one stage function and reports. Subcommands load on use, so ``llpipe
ingest`` does not pay for importing matplotlib. Errors: :func:`run` turns a
:class:`pipeline.errors.PipelineError` (bad input) into one line ``llpipe: error: ...`` and exit
status 2; anything else is reported as an internal error in one line with exit status 3, with
the traceback only under ``llpipe --debug``. Every command that writes runs its stage inside
:func:`writes_inside`: a write that would land outside the folder the command was given, or
inside the campaign's raw folder, is refused with one line and exit status 2.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import click

from pipeline import __version__
from pipeline.errors import PipelineError

#: subcommand name -> module under pipeline.cli defining ``command``.
COMMANDS: dict[str, str] = {
    "synth": "synth",
    "inspect": "inspect",
    "ingest": "ingest",
    "calibrate": "calibrate",
    "calibration-report": "calibration_report",
    "dynamic": "dynamic",
    "forces": "forces",
    "flow": "flow",
    "buoyancy": "buoyancy",
    "pressure-figure": "pressure_figure",
    "robustness": "robustness",
    "trials": "trials",
    "trial-figures": "trial_figures",
    "health": "health",
    "control-sim": "control_sim",
    "report": "report",
    "export-mcap": "export_mcap",
    "replay": "replay",
    "validate": "validate",
}

#: subcommand name -> the one line ``llpipe --help`` shows for it. Listing the commands must not
#: import them (``cli/synth.py`` alone pulls in scipy), so the lines live here; a test checks
#: that every command has one and that listing imports neither scipy nor matplotlib.
SUMMARIES: dict[str, str] = {
    "synth": "Write the example campaign: manifest and MCAP logs.",
    "inspect": "Summarise an MCAP log: topics, rates, gaps and problems.",
    "ingest": "Convert one MCAP log (JSON or ROS 2) into Parquet tables.",
    "calibrate": "Find the static holds of a calibration log and fit every module.",
    "calibration-report": "Write the reviewable HTML page of one calibration.",
    "dynamic": "Counts -> Pa -> minus static -> minus hysteresis offsets.",
    "forces": "Fourier-fit each ring per sample; ring and vehicle forces.",
    "flow": "Relative and ambient flow at each ring, with standard errors.",
    "buoyancy": "Static vs dynamic sway force (Supp. Fig. 2).",
    "pressure-figure": "Pressures before and after each step of one trial (Supp. Fig. 6).",
    "robustness": "Leave-one-sensor-out robustness of a ring's force (Supp. Fig. 3).",
    "trials": "Tracking error, plate frequency/amplitude, PID vs LLFF per trial.",
    "trial-figures": "Supp. Fig. 7 and each trial's force figure, from the trial tables.",
    "health": "Campaign health page: module validity, clock check, calibration drift.",
    "control-sim": "1-DOF closed-loop study of PID, LLFF, sliding and adaptive control.",
    "report": "Write REPORTS/index.html listing every figure and table.",
    "export-mcap": "Write one trial as an MCAP file to replay in Foxglove.",
    "replay": "Drive the online estimator from a log, as a robot would have run it.",
    "validate": "Coverage of the stated uncertainties on an ensemble of drawn campaigns.",
}

T = TypeVar("T")
F = TypeVar("F", bound=Callable[..., Any])


def campaign_option(required: bool = True, help: str | None = None) -> Callable[[F], F]:
    """The ``--campaign`` option every command shares: the manifest or the raw folder holding
    it (docs/cli.md)."""
    return click.option(
        "--campaign",
        "campaign",
        type=click.Path(path_type=Path),
        required=required,
        default=None,
        help=help or "campaign.toml (or the raw folder holding it).",
    )


def _folder_option(name: str, help: str, required: bool) -> Callable[[F], F]:
    return click.option(
        f"--{name}",
        name,
        type=click.Path(file_okay=False, path_type=Path),
        required=required,
        default=None,
        help=help,
    )


def processed_option(help: str) -> Callable[[F], F]:
    """``--processed``: the PROCESSED root a command reads (required; no working-directory
    default, docs/cli.md)."""
    return _folder_option("processed", help, True)


def reports_option(help: str, required: bool = True) -> Callable[[F], F]:
    """``--reports``: the REPORTS root a command writes under (``tables/``, ``figures/``, ...;
    docs/cli.md)."""
    return _folder_option("reports", help, required)


class _LazyGroup(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(
            name
            for name, mod in COMMANDS.items()
            if importlib.util.find_spec(f"pipeline.cli.{mod}") is not None
        )

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The command list from :data:`SUMMARIES`, without importing any subcommand."""
        rows = [(name, SUMMARIES.get(name, "")) for name in self.list_commands(ctx)]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        mod = COMMANDS.get(cmd_name)
        if mod is None or importlib.util.find_spec(f"pipeline.cli.{mod}") is None:
            return None
        command = importlib.import_module(f"pipeline.cli.{mod}").command
        assert isinstance(command, click.Command)
        return command


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="llpipe")
@click.option("--debug", is_flag=True, help="Show full tracebacks instead of one-line errors.")
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """Lateral-line pipeline: MCAP tank logs to calibrated pressures, forces and reports.

    Every stage takes its inputs and outputs as explicit paths and writes atomically. Run
    `llpipe COMMAND --help` for each stage; `make all` runs them all for a campaign.
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


def debug_enabled() -> bool:
    """True under ``llpipe --debug``."""
    ctx = click.get_current_context(silent=True)
    while ctx is not None:
        if isinstance(ctx.obj, dict) and ctx.obj.get("debug"):
            return True
        ctx = ctx.parent
    return False


def run(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """Call a stage function, turning errors into one line on stderr and an exit status.

    Exit status 2 for input errors (:class:`PipelineError`), 3 for internal errors.
    """
    try:
        return fn(*args, **kwargs)
    except PipelineError as err:
        if debug_enabled():
            raise
        click.echo(f"llpipe: error: {err}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        click.echo("llpipe: interrupted", err=True)
        sys.exit(130)
    except Exception as err:  # internal error: one line unless --debug
        if debug_enabled():
            raise
        click.echo(
            f"llpipe: internal error: {type(err).__name__}: {err} (rerun with --debug)", err=True
        )
        sys.exit(3)


@contextlib.contextmanager
def writes_inside(*folders: Path | None, campaign: Path | None = None) -> Iterator[None]:
    """Confine every write of the block (:func:`pipeline.io.atomic.confined`) to ``folders``
    (the output folders the command was given; None entries are skipped) and out of the raw
    folder of ``campaign`` (the ``--campaign`` manifest's folder, or that folder itself)."""
    from pipeline.io.atomic import confined

    raw = [] if campaign is None else [campaign if campaign.is_dir() else campaign.parent]
    with confined([f for f in folders if f is not None], never=raw):
        yield


def warn(message: str) -> None:
    """Print a one-line warning on stderr."""
    click.echo(f"llpipe: warning: {message}", err=True)


def warn_all(messages: Iterable[str], prefix: str = "") -> None:
    """Print a stage's warnings as :mod:`pipeline.notices` rules: minor ones (a share of at
    most 1 % of a stream's samples, an absent optional topic) are left to the stage's sidecar,
    the others printed one line per kind. ``prefix`` (a log's name) starts each line."""
    from pipeline.notices import to_print

    for line in to_print(f"{prefix}{m}" for m in messages):
        warn(line)
