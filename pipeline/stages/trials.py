"""Trial analysis, the stage: read each trial's inputs, compute its metrics, write the tables.

The metrics themselves are the pure functions of :mod:`pipeline.estimation.trial_metrics`; this
module is their I/O. For every trial of a campaign this stage reads the declared outputs of
earlier stages

- ``PROCESSED/ingest/<log>/aligned.parquet`` (required): sway position ``y_m`` and controller
  setpoint ``setpoint_y_m`` on the first ring's pressure sample times,
- ``PROCESSED/ingest/<log>/plate.parquet`` (optional): the plate stream at its own rate,
- ``PROCESSED/ingest/<log>/events.parquet`` (optional): ``disturbance_start`` /
  ``disturbance_end`` labels,
- ``PROCESSED/dynamic/<trial>.offsets.json`` (required): the quiet window,
- ``PROCESSED/forces/<trial>.parquet`` (required): vehicle and static forces,

and computes, over the *disturbance window*:

- the position tracking error ``e = |y - y_d| / D`` (D = hull diameter [m]): its mean and RMS.
  ``y_d`` is the controller setpoint where the log has one; a trial without a setpoint (a
  passive trial, or a log without a controller stream) is measured against its rest position,
  the mean of ``y`` over the quiet window. The ``reference`` column says which was used.
- the plate's frequency [Hz] and amplitude [m] per full cycle (see
  :func:`~pipeline.estimation.trial_metrics.plate_cycles`),
- beside the plate's, the flow's amplitude [m/s], dominant frequency [Hz] and direction [deg]
  at each ring, from ``PROCESSED/flow/<trial>.flow.json`` (optional: NaN without it;
  docs/flow.md),
- statistics of the dynamic sway force ``fy_n`` and of the static (buoyancy) sway force
  ``static_fy_n``: mean of the magnitude, RMS and largest magnitude [N].

The disturbance window is one rule for every controller (see
:func:`~pipeline.estimation.trial_metrics.disturbance_window`): while the plate moves, from the
first to the last time it leaves its trigger band after the quiet window
(:func:`~pipeline.estimation.trial_metrics.plate_motion_ns`); only a trial whose plate does not
move falls back to the ``disturbance_start`` / ``disturbance_end`` events, then to the end of
the quiet window and the last pressure sample. Its ``source`` is recorded per trial.

Outputs (under REPORTS): ``tables/trials.{csv,md}``, ``tables/trial_comparison.{csv,md}``
(per disturbance condition: PID vs LLFF, improvement in %, passive for reference),
and ``tables/supp_fig7_plate_frequency_amplitude.{csv,md}`` (the data of Supp. Fig. 7). The
figures drawn from them are the report layer's (:mod:`pipeline.report.trial_figures`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline import layout
from pipeline.config import Campaign, Trial
from pipeline.errors import StageError
from pipeline.estimation.trial_metrics import (
    PlateCycles,
    TrialMetrics,
    Window,
    comparison_table,
    disturbance_window,
    force_stats,
    plate_cycles,
    plate_groups,
    plate_motion_ns,
    reference_position,
    tracking_error,
    uncertainty_stats,
)
from pipeline.io.contracts import read_forces, read_ingest_table
from pipeline.progress import progress


@dataclass(frozen=True)
class TrialInputs:
    """Paths of the files one trial's analysis reads."""

    aligned: Path
    plate: Path
    events: Path
    offsets: Path
    forces: Path
    summary: Path | None = None
    flow: Path | None = None

    @classmethod
    def locate(cls, campaign: Campaign, trial: Trial, processed: Path) -> TrialInputs:
        """The agreed locations under ``processed`` (docs/contracts.md)."""
        ingest = layout.ingest_dir(processed, campaign.log_name(trial.log))
        return cls(
            aligned=ingest / "aligned.parquet",
            plate=ingest / "plate.parquet",
            events=ingest / "events.parquet",
            offsets=layout.dynamic_sidecar(layout.dynamic_table(processed, trial.name)),
            forces=layout.forces_table(processed, trial.name),
            summary=ingest / "ingest.json",
            flow=layout.flow_sidecar(layout.flow_table(processed, trial.name)),
        )


def log_start_ns(summary: Path | None, fallback_ns: int) -> int:
    """The log's first sample [ns]: the earliest ``t_start_ns`` of the streams in the ingest
    summary (``ingest.json``), else ``fallback_ns`` (the earliest time the stage read)."""
    if summary is None or not summary.is_file():
        return int(fallback_ns)
    try:
        streams = json.loads(summary.read_text(encoding="utf-8")).get("streams", {})
        starts = [int(v["t_start_ns"]) for v in streams.values() if v.get("t_start_ns") is not None]
    except (OSError, ValueError, TypeError, AttributeError, KeyError) as err:
        raise StageError(f"{summary}: cannot read the streams' start times: {err}") from err
    return min(starts) if starts else int(fallback_ns)


# --------------------------------------------------------------------------------------------
# Reading the declared inputs
# --------------------------------------------------------------------------------------------


def _need(path: Path, trial: str, stage: str) -> Path:
    if not path.is_file():
        raise StageError(f"{path}: missing input of trial {trial!r} (run `llpipe {stage}` first)")
    return path


def _parquet(path: Path, columns: list[str] | None = None, forces: bool = False) -> pd.DataFrame:
    if forces:
        return read_forces(path, need=columns or ()).to_frame()
    return read_ingest_table(path.parent, path.stem, columns or ()).to_frame()


def read_quiet_window(path: Path) -> Window:
    """The quiet window of a dynamic-stage sidecar ``<trial>.offsets.json``.

    Accepts ``t_start_ns`` / ``t_end_ns`` / ``source`` at the top level or inside a
    ``quiet_window`` (or ``quiet``) object.
    """
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise StageError(f"{path}: cannot read JSON: {err}") from err
    qw = doc.get("quiet_window", doc.get("quiet", doc)) if isinstance(doc, dict) else None
    if not isinstance(qw, dict):
        raise StageError(f"{path}: expected a JSON object with the quiet window")
    try:
        a, b = int(qw["t_start_ns"]), int(qw["t_end_ns"])
    except (KeyError, TypeError, ValueError) as err:
        raise StageError(f"{path}: quiet window needs integer t_start_ns and t_end_ns") from err
    if b <= a:
        raise StageError(f"{path}: quiet window ends ({b}) before it starts ({a})")
    return Window(a, b, str(qw.get("source", "unknown")))


def read_failures(path: Path) -> str:
    """The sensor failures the dynamic stage recorded, as ``ring1 m3 rail; ...`` ("" if none)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise StageError(f"{path}: cannot read JSON: {err}") from err
    found = doc.get("failures", []) if isinstance(doc, dict) else []
    names = sorted({f"{f.get('ring')} m{f.get('module')} {f.get('kind')}" for f in found})
    return "; ".join(names)


#: a statistic over less than this share of the disturbance window's samples is warned about
MIN_COVERAGE = 0.9


#: Per ring, the flow sidecar's summary keys in the trials table, by column suffix.
FLOW_SUMMARY = (
    ("flow_amplitude_m_s", "amplitude_m_s"),
    ("flow_frequency_hz", "dominant_frequency_hz"),
    ("flow_direction_deg", "direction_deg"),
)


def read_flow_summary(path: Path | None, ring_names: list[str]) -> dict[str, float]:
    """``<ring>_flow_amplitude_m_s``, ``_frequency_hz``, ``_direction_deg`` of a trial's flow
    sidecar (``<trial>.flow.json``, docs/flow.md); NaN without the sidecar (the columns stay)."""
    doc: dict[str, object] = {}
    if path is not None and path.is_file():
        try:
            loaded = json.loads(path.read_text(encoding="utf-8"))
            doc = loaded["rings"] if isinstance(loaded, dict) else {}
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise StageError(f"{path}: key 'rings': cannot read: {err}") from err
    out: dict[str, float] = {}
    for ring in ring_names:
        entry = doc.get(ring, {})
        for column, key in FLOW_SUMMARY:
            value = entry.get(key) if isinstance(entry, dict) else None
            out[f"{ring}_{column}"] = float(value) if isinstance(value, int | float) else np.nan
    return out


def analyse_trial(campaign: Campaign, trial: Trial, inputs: TrialInputs) -> TrialMetrics:
    """Compute a trial's metrics from its declared input files (see the module docstring)."""
    name = trial.name
    aligned = _parquet(_need(inputs.aligned, name, "ingest"), ["ring", "t_ns", "pose_valid", "y_m"])
    quiet = read_quiet_window(_need(inputs.offsets, name, "dynamic"))
    forces = _parquet(_need(inputs.forces, name, "forces"), ["t_ns", "fy_n", "static_fy_n"], True)
    events = _parquet(inputs.events, ["t_ns", "label"]) if inputs.events.is_file() else None

    first_ring = campaign.vehicle.rings[0].name
    rows = aligned[aligned["ring"].astype(str) == first_ring]
    if rows.empty:
        raise StageError(f"{inputs.aligned}: no rows for ring {first_ring!r}")
    t = rows["t_ns"].to_numpy(dtype=np.int64)
    y = rows["y_m"].to_numpy(dtype=np.float64).copy()
    y[~rows["pose_valid"].to_numpy(dtype=bool)] = np.nan
    if inputs.plate.is_file():
        plate = _parquet(inputs.plate, ["t_ns", "position_m"])
        pt = plate["t_ns"].to_numpy(dtype=np.int64)
        px = plate["position_m"].to_numpy(dtype=np.float64)
    elif "plate_position_m" in rows.columns:
        pt = t
        px = rows["plate_position_m"].to_numpy(dtype=np.float64).copy()
        if "plate_valid" in rows.columns:
            px[~rows["plate_valid"].to_numpy(dtype=bool)] = np.nan
    else:
        pt, px = np.empty(0, np.int64), np.empty(0)
    window = disturbance_window(
        quiet, events, int(t.max()), lambda start: plate_motion_ns(pt, px, start)
    )
    if window.t_end_ns <= window.t_start_ns:
        raise StageError(
            f"{inputs.offsets}: disturbance window is empty (starts {window.t_start_ns} ns, "
            f"log ends {window.t_end_ns} ns)"
        )
    inside = window.mask(t)

    setpoint = (
        rows["setpoint_y_m"].to_numpy(dtype=np.float64)
        if "setpoint_y_m" in rows.columns
        else np.full(t.size, np.nan)
    )
    ref = reference_position(y, setpoint, inside, quiet.mask(t))
    if ref is None:
        raise StageError(
            f"{inputs.aligned}: trial {name!r} has no setpoint and no valid pose in its "
            "quiet window to take the rest position from"
        )
    reference, y_d = ref
    y_d = y_d[inside] if isinstance(y_d, np.ndarray) else y_d
    mean_e, rms_e, n = tracking_error(y[inside], y_d, campaign.vehicle.diameter_m)
    if n == 0:
        raise StageError(
            f"{inputs.aligned}: trial {name!r} has no valid pose inside its disturbance window"
        )

    pin = window.mask(pt)
    cycles = plate_cycles(pt[pin], px[pin]) if pin.any() else PlateCycles(np.empty(0), np.empty(0))

    ft = forces["t_ns"].to_numpy(dtype=np.int64)
    fin = window.mask(ft)
    fy_in = forces["fy_n"].to_numpy(dtype=np.float64)[fin]
    stats = {
        **force_stats(fy_in, "fy"),
        **force_stats(forces["static_fy_n"].to_numpy(dtype=np.float64)[fin], "static_fy"),
        **uncertainty_stats(forces, fin),
    }
    warnings = [
        f"trial {name!r}: {what} from only {100 * share:.0f} % of the disturbance window's "
        f"samples ({why} in the rest)"
        for what, share, why in (
            ("tracking error", n / max(int(inside.sum()), 1), "no valid pose"),
            ("force statistics", np.isfinite(fy_in).mean() if fy_in.size else 0.0, "no force"),
        )
        if share < MIN_COVERAGE
    ]
    return TrialMetrics(
        trial=name,
        controller=trial.controller,
        disturbance=trial.disturbance,
        window=window,
        reference=reference,
        n_samples=n,
        mean_error_over_d=mean_e,
        rms_error_over_d=rms_e,
        plate=cycles,
        force_stats=stats,
        sensor_failures=read_failures(inputs.offsets),
        flow_stats=read_flow_summary(inputs.flow, list(campaign.vehicle.ring_names)),
        warnings=tuple(warnings),
        log_start_ns=log_start_ns(
            inputs.summary, min([int(t.min()), *([int(pt.min())] if pt.size else [])])
        ),
    )


# --------------------------------------------------------------------------------------------
# The stage
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrialsResult:
    """What :func:`run_trials` computed and wrote."""

    metrics: tuple[TrialMetrics, ...]
    trials: pd.DataFrame
    comparison: pd.DataFrame
    plate: pd.DataFrame
    written: tuple[Path, ...]


def run_trials(
    campaign: Campaign,
    processed: Path,
    reports: Path,
    trial_names: list[str] | None = None,
) -> TrialsResult:
    """Analyse every trial (or the named ones) and write the three trial tables.

    The figures drawn from these tables (Supp. Fig. 7, the per-trial forces) are
    :mod:`pipeline.report.trial_figures`' (``llpipe trial-figures``).

    Args:
        campaign: the loaded manifest.
        processed: the PROCESSED folder holding the ingest, dynamic and forces outputs.
        reports: the REPORTS folder; writes under ``tables/``.
        trial_names: restrict to these trials (default: all of the campaign).

    Raises:
        StageError: when a trial's input is missing or malformed (names the file).
    """
    from pipeline.io.tables import write_table

    trials = [campaign.trial(n) for n in trial_names] if trial_names else list(campaign.trials)
    if not trials:
        raise StageError(f"{campaign.manifest_path}: the campaign has no trials")
    metrics = tuple(
        analyse_trial(campaign, tr, TrialInputs.locate(campaign, tr, processed))
        for tr in progress(trials, "trials", length=len(trials))
    )
    table = pd.DataFrame([m.row() for m in metrics])
    comparison = comparison_table(table)
    plate = plate_groups(list(metrics))
    written: list[Path] = []
    for name, df in zip(layout.TRIAL_TABLES, (table, comparison, plate), strict=True):
        written += write_table(df, layout.trial_table(reports, name))
    return TrialsResult(metrics, table, comparison, plate, tuple(written))
