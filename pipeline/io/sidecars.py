"""Readers of what the dynamic, forces and flow stages and the online estimator take from other
stages' JSON files: a calibration's slopes, offsets, corrections and stated errors
(docs/contracts.md "calibrate") and the dynamic table's sidecar ``<trial>.offsets.json`` (its
quiet windows and the clock offset it applied).

The containers they fill are the estimation core's (:class:`CalibrationErrors`,
:class:`SensorCalibration`, :class:`Corrections`); reading is here so that the core has no file
I/O.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import Campaign
from pipeline.errors import StageError
from pipeline.estimation.dynamic import CLOCK_SIGNIFICANCE, Corrections, SensorCalibration
from pipeline.estimation.uncertainty import AfterWindow, CalibrationErrors
from pipeline.io.calibration_json import read_calibration_doc
from pipeline.physics import hysteresis as hy


def read_calibration_errors(path: str | Path) -> CalibrationErrors:
    """Slope standard errors and the latency's from a calibration JSON (docs/contracts.md)."""
    p = Path(path)
    doc = read_calibration_doc(p)
    sensors = doc["sensors"]
    rel: dict[tuple[str, int], float] = {}
    widths: dict[tuple[str, int], tuple[float, float]] = {}
    bounds: dict[tuple[str, int], float] = {}
    for i, s in enumerate(sensors):
        try:
            key = (str(s["ring"]), int(s["module"]))
        except (KeyError, TypeError, ValueError) as err:
            raise StageError(f"{p}: sensors[{i}]: missing or bad key {err}") from err
        slope, se = s.get("slope_counts_per_pa"), s.get("slope_se_counts_per_pa")
        if isinstance(slope, int | float) and isinstance(se, int | float) and slope:
            rel[key] = abs(float(se) / float(slope))
        w, w_se = s.get("hysteresis_width_pa"), s.get("hysteresis_width_se_pa")
        if isinstance(w, int | float) and isinstance(w_se, int | float):
            widths[key] = (float(w), float(w_se))
        b = s.get("hysteresis_width_bound_pa")
        if isinstance(b, int | float) and math.isfinite(float(b)) and b > 0:
            bounds[key] = float(b)
    lat = doc.get("clock_offset_se_s")
    if lat is not None and not isinstance(lat, int | float):
        raise StageError(f"{p}: key 'clock_offset_se_s': expected a number")
    has = isinstance(lat, int | float) and math.isfinite(float(lat))
    off = doc.get("clock_offset_s")
    off_f = float(off) if isinstance(off, int | float) and math.isfinite(float(off)) else 0.0
    return CalibrationErrors(
        rel,
        float(lat) if has else 0.0,  # type: ignore[arg-type]
        has,
        off_f,
        widths,
        bounds,
    )


def read_applied_clock_offset(sidecar: str | Path) -> float | None:
    """The clock offset ``dynamic`` applied (its sidecar's ``clock_offset_s``) unless it came
    from the manifest (a stated value), else None [s]."""
    p = Path(sidecar)
    if not p.is_file():
        return None
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise StageError(f"{p}: cannot read: {err}") from err
    off = doc.get("clock_offset_s") if isinstance(doc, dict) else None
    if not isinstance(off, int | float) or doc.get("clock_offset_source") == "manifest":
        return None
    return float(off)


def read_quiet_window(sidecar: str | Path) -> tuple[int, int] | None:
    """``(t_start_ns, t_end_ns)`` of a dynamic table's ``<trial>.offsets.json``, or None."""
    p = Path(sidecar)
    if not p.is_file():
        return None
    try:
        w = json.loads(p.read_text(encoding="utf-8"))["quiet_window"]
        return int(w["t_start_ns"]), int(w["t_end_ns"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise StageError(f"{p}: key 'quiet_window': cannot read: {err}") from err


def read_after_window(sidecar: str | Path) -> AfterWindow | None:
    """The quiet window after the disturbance of a dynamic table's ``<trial>.offsets.json``
    with each module's drift and sample count (U2'', U8 of docs/dynamic-forces.md 2.2), or
    None (no sidecar, or no window after)."""
    p = Path(sidecar)
    if not p.is_file():
        return None
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        w = doc.get("quiet_window_after")
        if not isinstance(w, dict):
            return None
        drift: dict[tuple[str, int], float] = {}
        count: dict[tuple[str, int], int] = {}
        for rec in doc.get("offsets", []):
            key = (str(rec["ring"]), int(rec["module"]))
            if isinstance(rec.get("drift_pa"), int | float):
                drift[key] = float(rec["drift_pa"])
            if isinstance(rec.get("n_samples_after"), int):
                count[key] = int(rec["n_samples_after"])
        return AfterWindow((int(w["t_start_ns"]), int(w["t_end_ns"])), drift, count)
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise StageError(f"{p}: key 'quiet_window_after': cannot read: {err}") from err


def disturbed_window(sidecar: str | Path) -> tuple[int, int] | None:
    """The disturbed part of a trial [ns]: from the end of the quiet window before the
    disturbance to the start of the one after it (or the last sample the sidecar names), from
    a dynamic table's ``<trial>.offsets.json``; None without one."""
    p = Path(sidecar)
    if not p.is_file():
        return None
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        start = int(doc["quiet_window"]["t_end_ns"])
        after = doc.get("quiet_window_after")
        end = int(after["t_start_ns"]) if isinstance(after, dict) else 2**62
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise StageError(f"{p}: key 'quiet_window': cannot read: {err}") from err
    return start, end


def read_calibration(
    path: Path, doc: dict[str, Any] | None = None
) -> dict[tuple[str, int], SensorCalibration]:
    """Per (ring, module) slope, offset and failed flag of a calibration (docs/contracts.md);
    ``doc``: the file as already read (:func:`read_calibration_doc`), else read here."""
    sensors = (read_calibration_doc(path) if doc is None else doc)["sensors"]
    out: dict[tuple[str, int], SensorCalibration] = {}
    for i, s in enumerate(sensors):
        try:
            key = (str(s["ring"]), int(s["module"]))
            slope = s["slope_counts_per_pa"]
            offset = s["offset_counts"]
            failed = bool(s.get("failed", False))
        except (KeyError, TypeError, ValueError) as err:
            raise StageError(f"{path}: sensors[{i}]: missing or bad key {err}") from err
        slope_f = float(slope) if isinstance(slope, int | float) else float("nan")
        offset_f = float(offset) if isinstance(offset, int | float) else float("nan")
        out[key] = SensorCalibration(slope_f, offset_f, failed)
    return out


def read_corrections(
    path: Path, campaign: Campaign, doc: dict[str, Any] | None = None
) -> Corrections:
    """Clock offset and hysteresis widths of a calibration JSON, with the manifest's overrides.

    ``processing.clock_offset_s`` wins over the calibration's ``clock_offset_s``; a calibration
    without the keys (an older one), or whose offset lies within :data:`CLOCK_SIGNIFICANCE`
    standard errors of zero, gives no correction. The widths come with their SEs and the
    bounds of the widths not identified; ``processing.width_source = "calibration+trial"``
    has each trial refit them (W7). ``doc``: as for :func:`read_calibration`.
    """
    doc = read_calibration_doc(path) if doc is None else doc
    proc = campaign.processing
    offset, source = 0.0, "none"
    cal_off = doc.get("clock_offset_s")
    if proc.clock_offset_s is not None:
        offset, source = float(proc.clock_offset_s), "manifest"
    elif isinstance(cal_off, int | float) and np.isfinite(cal_off):
        se = doc.get("clock_offset_se_s")
        se_f = float(se) if isinstance(se, int | float) and np.isfinite(se) else 0.0
        # within two standard errors of zero the streams are taken to share one clock
        if abs(float(cal_off)) >= CLOCK_SIGNIFICANCE * se_f:
            offset, source = float(cal_off), "calibration"
    widths: dict[tuple[str, int], float] = {}
    width_se: dict[tuple[str, int], float] = {}
    bounds: dict[tuple[str, int], float] = {}
    for s in doc["sensors"]:
        if not isinstance(s, dict):
            continue
        key = (str(s["ring"]), int(s["module"]))
        w, se, b = (
            s.get(n)
            for n in ("hysteresis_width_pa", "hysteresis_width_se_pa", "hysteresis_width_bound_pa")
        )
        if isinstance(w, int | float) and np.isfinite(w) and w > 0:
            widths[key] = float(w)
            if isinstance(se, int | float) and np.isfinite(se):
                width_se[key] = float(se)
        elif isinstance(b, int | float) and np.isfinite(b) and b > 0:
            bounds[key] = float(b)
    weight = doc.get("hysteresis_play_weight", hy.PLAY_WEIGHT)
    if not isinstance(weight, int | float) or not 0 < weight < 1:
        raise StageError(f"{path}: key 'hysteresis_play_weight' must lie in (0, 1), got {weight!r}")
    return Corrections(
        offset,
        source,
        widths,
        float(weight),
        proc.drift_correction,
        width_se,
        bounds,
        proc.width_source == "calibration+trial",
    )
