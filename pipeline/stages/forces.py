"""Ring and vehicle forces from the dynamic pressures: the batch Fourier fit (S(23)).

Conventions: docs/conventions.md; the output: docs/contracts.md "forces".

Per ring and sample, the valid modules are fitted (:func:`pipeline.physics.fourier.batch_fit`)
with as many modes as ``processing.mode_rule`` allows. The default, ``observable``, keeps the
most modes m <= ``processing.fourier_modes`` that the valid modules observe as well as the whole
ring does (:func:`pipeline.physics.fourier.observable_modes`, docs/dynamic-forces.md 2.1): a
ring of six at odd multiples of 30 degrees that loses one module keeps flowing with all three
modes (b_3 was never observable, so five modules still see every coefficient the ring sees).
``count`` is the source's rule ``min(fourier_modes, floor(valid / 2))``, two modes in that
case. With fewer than ``processing.min_modules`` valid modules the ring force is NaN and a
warning is issued (never a wrong number). The ring force is
``F_y = -pi R l b_1``, ``F_z = -pi R l a_1`` (:func:`pipeline.physics.forces.ring_force`); the
vehicle force is the sum over rings (NaN when any ring is NaN). The static (buoyancy) components
come from the attitude, ``F_s = -rho g V g_b`` (:func:`pipeline.physics.forces.buoyancy_force`).

Time base: the first ring's sample times. Rings from the same electronics share them; a ring
whose times differ is interpolated linearly between its samples either side of each
reference time (:mod:`pipeline.physics.resample`, (I1); its rank, modes and valid count are
its nearest sample's), and taken at its nearest sample within one sample period of the first
ring (median spacing) where it has no such pair (an end, a gap), else NaN (rank, modes and
valid count 0).

The computation is :func:`pipeline.estimation.forces.compute_forces` (arrays in, arrays out);
this module reads the dynamic table and writes the forces table.

Uncertainty (:mod:`pipeline.estimation.uncertainty`): ``run_forces`` adds one standard error per
sample of every force (``<ring>_fy_se_n``, ``<ring>_fz_se_n``, ``fy_se_n``, ``fz_se_n`` [N]),
propagated through the fit from the quiet window of the dynamic table's sidecar and, when a
calibration JSON is given, its slope and latency standard errors; it writes the error budget
and the model-violation monitor to ``<trial>.forces.json`` beside the table.

Accuracy is measured with :func:`pipeline.metrics.nrmse`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline import layout
from pipeline.config import load_campaign
from pipeline.estimation.forces import ForcesResult, compute_forces, ring_pressures
from pipeline.io.atomic import atomic_path, write_json
from pipeline.io.contracts import Columns, read_dynamic
from pipeline.io.parquet import write_columns

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


def sidecar_path(output: Path) -> Path:
    """The forces table's sidecar (:func:`pipeline.layout.forces_sidecar`)."""
    return layout.forces_sidecar(Path(output))


def run_forces(
    dynamic_path: str | Path,
    campaign_path: str | Path,
    output: str | Path,
    calibration_path: str | Path | None = None,
) -> ForcesResult:
    """The ``forces`` stage: dynamic table in, forces table and its sidecar written atomically.

    Args:
        dynamic_path: ``PROCESSED/dynamic/<trial>.parquet`` (its ``<trial>.offsets.json``
            gives the quiet window for the noise estimate).
        campaign_path: the campaign manifest, or the raw folder holding it.
        output: ``PROCESSED/forces/<trial>.parquet``; the sidecar ``<trial>.forces.json``.
        calibration_path: the trial's calibration JSON, for the slope and latency standard
            errors (left out of the force standard errors when None).
    """
    from pipeline.estimation.uncertainty import force_uncertainty, trial_summary
    from pipeline.io.sidecars import (
        disturbed_window,
        read_applied_clock_offset,
        read_calibration_errors,
        read_quiet_window,
    )

    dynamic_path = Path(dynamic_path)
    campaign = load_campaign(campaign_path, check_logs=False)
    table = read_dynamic(dynamic_path, optional=("hysteresis_pa",))
    rings = [ring_pressures(table, r, str(dynamic_path)) for r in campaign.vehicle.rings]
    result = compute_forces(campaign, rings, dynamic_path.stem)
    cal = read_calibration_errors(calibration_path) if calibration_path is not None else None
    quiet = read_quiet_window(layout.dynamic_sidecar(dynamic_path))
    applied = read_applied_clock_offset(layout.dynamic_sidecar(dynamic_path))
    unc = force_uncertainty(
        campaign,
        table,
        [rp.t_ns for rp in rings],
        list(result.alignment),
        quiet,
        cal,
        dynamic_path.stem,
        applied,
        result.fits,
    )
    forces_table = Columns(Path(output), {**result.table.data, **unc.columns})
    summary: dict[str, Any] = {}
    window = disturbed_window(layout.dynamic_sidecar(dynamic_path))
    if window is not None and "fy" in unc.vehicle_variance:
        t_ref = np.asarray(forces_table.data["t_ns"], dtype=np.int64)
        fy = np.asarray(forces_table.data["fy_n"], dtype=np.float64)
        summary = {
            "fy": trial_summary(
                t_ref, fy, unc.vehicle_variance["fy"], window, unc.vehicle_weights.get("fy")
            )
        }
    output = Path(output)
    with atomic_path(output) as tmp:
        write_columns(forces_table.data, tmp)
    write_json(
        sidecar_path(output),
        {
            "trial": dynamic_path.stem,
            "uncertainty_sources": {
                "quiet_window": quiet is not None,
                "calibration": cal is not None,
                "latency": bool(cal and cal.has_latency),
                "latency_se_s": cal.latency_se_s if cal else 0.0,
                "latency_rms_error_s": cal.latency_rms_error_s(applied) if cal else 0.0,
            },
            "error_budget": unc.budget,
            "model_violation": unc.monitor,
            "model_error": unc.model_error,
            "trial_summary": summary,
            "warnings": [*result.warnings, *unc.warnings],
        },
    )
    return ForcesResult(forces_table, result.warnings + unc.warnings)
