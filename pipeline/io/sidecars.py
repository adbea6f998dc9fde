"""Readers of what the forces and flow stages take from other stages' JSON files: a
calibration's stated errors (docs/contracts.md "calibrate") and the dynamic table's sidecar
``<trial>.offsets.json`` (its quiet windows and the clock offset it applied).

The containers they fill are the estimation core's (:class:`CalibrationErrors`,
:mod:`pipeline.estimation.uncertainty`); reading is here so that the core has no file I/O.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from pipeline.errors import StageError
from pipeline.estimation.uncertainty import CalibrationErrors
from pipeline.io.calibration_json import read_calibration_doc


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
