"""Calibration stage: per-module linear fit of ADC counts on the hydrostatic dP of static holds.

Inputs (docs/contracts.md "ingest"): ``aligned.parquet``, ``<ring>.parquet`` per ring,
``ingest.json`` and, when present, ``events.parquet`` of one calibration log. Output
(docs/contracts.md "calibrate"): ``PROCESSED/calibration/<name>.json``.

Method (Supp. Methods, "Lateral Line Sensor Calibration"; docs/conventions.md):

1. Holds are found on the first ring's time base (:mod:`pipeline.estimation.holds`).
2. For module k of a ring, each hold h contributes its samples in [t_start, t_end]; the
   abscissa of every sample is dP_s,k evaluated at the hold's mean gravity direction (S(1)
   with the conventions fixed, :func:`pipeline.physics.hydrostatics.static_dp`). The vehicle is
   still by construction, so averaging the attitude removes motion-capture jitter from the
   abscissa instead of carrying it into the fit as an errors-in-variables bias. An absolute
   ring's abscissa is the head of each module's depth at the hold's mean attitude and mean
   height, (H1) of :mod:`pipeline.physics.hydrostatics` (docs/calibration.md "Absolute
   sensors"); the offset absorbs the atmosphere and the water above the mocap origin.
3. The hold is the unit (:mod:`pipeline.physics.hold_fit`): counts = offset + slope dP_s is
   fitted through the per-hold means by Huber's M-estimator, with standard errors and the
   slope-offset covariance from the weighted delete-one-hold jackknife (J1, small-sample
   factor), since the samples of one hold are strongly correlated, plus the play
   compensation's own error (J2, :func:`width_shifts`: the hold means' sensitivity to each
   module's loop width times the width's SE, or when not identified the missed width's
   E[w^2], U5''').
   R^2, the residual RMS in counts and in Pa (= counts / slope) and n_samples are those of
   the samples about that line.

Flags (plain words, per module): R^2 below ``processing.r2_threshold``; slope outside
``processing.slope_band_counts_per_pa``; a down-weighted (outlying) hold; hold residuals that
trend with time (residual structure). A module is **failed** (``failed: true``, excluded by
later stages) when it shows an ADC rail code anywhere in the calibration log, has no value in
more than ``SILENT_FRACTION_MAX`` of its hold samples, has readings in fewer than
``MIN_HOLDS`` distinct holds, or ingest reported a failure of another kind than rail/silent
for it (e.g. ``stuck``; rail and silent are judged here from the counts, so a few dropped
samples do not fail a module). Samples without a value are always dropped from the fit.

A ring logged in a pressure unit (``[topics.fields.rings.<ring>] unit``, docs/manifest.md) is
fitted the same way in that unit (a sensor's zero and gain drift too): ``slope_counts_per_pa``
and ``offset_counts`` then hold unit/Pa and unit, ``slope_pa_per_pa`` and ``offset_pa`` the same
in pascals; it has no rail codes (its failures are missing values and stuck readings) and the
slope band applies to its slope in Pa/Pa.

Errors (:class:`pipeline.errors.CalibrationError`, naming the log): a ring or module count that
does not match the manifest; fewer than ``MIN_HOLDS`` distinct orientations; a usable module
whose dP_s spread across the holds is below ``MIN_SPREAD_FRACTION`` of its full hydrostatic
range 2 rho g R 2 sin(alpha/2) [Pa] (2 rho g R for absolute modules; such a fit cannot
separate slope from offset). R is the ring's own radius.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

import pipeline
from pipeline.config import Campaign, Processing, Ring, Vehicle
from pipeline.errors import CalibrationError, StageError
from pipeline.estimation import latency
from pipeline.estimation.holds import Hold, HoldSearch, distinct_orientations, find_holds
from pipeline.estimation.hysteresis_fit import compensated_counts
from pipeline.estimation.uncertainty import missed_width_moments
from pipeline.io.contracts import read_ingest_table
from pipeline.physics import hysteresis as hy
from pipeline.physics.hold_fit import (
    HoldLineFit,
    HoldMeans,
    direction_identifiable,
    fit_hold_line,
    hold_means,
)
from pipeline.physics.hydrostatics import height_m, ring_static_reading
from pipeline.physics.regression import fit_line
from pipeline.physics.sensor import ring_rails

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: Fewest distinct hold orientations that give a calibration (and a usable module).
MIN_HOLDS = 3
#: Smallest dP_s spread across holds, as a fraction of the module's full hydrostatic range.
MIN_SPREAD_FRACTION = 0.1
#: A module without a value in more than this fraction of its hold samples is failed (silent).
SILENT_FRACTION_MAX = 0.5
#: Missing values in more than this fraction of hold samples (but not failed) are flagged.
DROPOUT_FLAG_FRACTION = 0.01
#: The approach direction of a hold is that of the last pressure change larger than this [Pa]
#: before it (module by module, along the static dP of the attitude path).
DIRECTION_DELTA_PA = 10.0
#: A hold whose Huber weight falls below this is reported as down-weighted (an outlier).
OUTLIER_WEIGHT = 0.5
#: ... and only when it lies more than this far off the line [Pa] (a hold a few counts off a
#: span of a thousand is down-weighted by the fit but is no news for a reviewer).
OUTLIER_MIN_PA = 10.0
#: |correlation| of the hold residuals with the hold time above which they are flagged as a
#: trend (residual structure: a drift during the calibration), with at least TREND_MIN_HOLDS.
TREND_CORRELATION = 0.8
TREND_MIN_HOLDS = 5
#: ... and only when the residuals span more than this many median hold-mean standard errors
#: and at least TREND_MIN_COUNTS (one ADC code): a trend far inside the noise is not news.
TREND_MIN_SE = 4.0
TREND_MIN_COUNTS = 1.0
#: Failure kinds in ``ingest.json`` that this stage judges from the counts itself.
SELF_CHECKED_KINDS = frozenset({"rail", "silent"})

_NS = 1_000_000_000


@dataclass(frozen=True)
class IngestData:
    """The parts of one ingest folder that calibration reads.

    Attributes:
        path: the ingest folder.
        log: log name (``ingest.json`` ``log``, else the folder name).
        input_sha256: hash of the MCAP log as recorded by ingest ("" if absent).
        aligned: ``aligned.parquet``.
        rings: ``<ring>.parquet`` per ring name present in the folder.
        events: ``(t_ns, label)`` of ``events.parquet``, or None when the log had none.
        failures: ingest's ``failures`` records.
    """

    path: Path
    log: str
    input_sha256: str
    aligned: pd.DataFrame
    rings: dict[str, pd.DataFrame]
    events: list[tuple[int, str]] | None
    failures: list[dict[str, Any]]


def _read_parquet(path: Path, columns: list[str] | None = None) -> pd.DataFrame:
    if not path.is_file():
        raise CalibrationError(f"{path}: missing (run ingest first)")
    try:
        return read_ingest_table(path.parent, path.stem, (), columns).to_frame()
    except StageError as err:
        raise CalibrationError(str(err)) from err


def load_ingest(ingest_dir: str | Path, vehicle: Vehicle) -> IngestData:
    """Read an ingest folder for the rings of ``vehicle``, checking the geometry matches.

    Raises:
        CalibrationError: a missing or unreadable file, a missing column, a ring of the
            manifest missing from the folder, or a module count that differs from the manifest.
    """
    d = Path(ingest_dir)
    if not d.is_dir():
        raise CalibrationError(f"{d}: ingest folder not found")
    meta: dict[str, Any] = {}
    meta_path = d / "ingest.json"
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise CalibrationError(f"{meta_path}: not valid JSON: {err}") from err
    log = str(meta.get("log") or d.name)
    need = ["ring", "t_ns", "pose_valid", "gx", "gy", "gz"]
    aligned = _read_parquet(d / "aligned.parquet")
    missing = [c for c in need if c not in aligned.columns]
    if missing:
        raise CalibrationError(f"{d / 'aligned.parquet'}: missing columns {missing}")
    rings: dict[str, pd.DataFrame] = {}
    for ring in vehicle.rings:
        p = d / f"{ring.name}.parquet"
        if not p.is_file():
            raise CalibrationError(
                f"{log}: manifest ring {ring.name!r} has no {p.name} in {d} "
                "(manifest geometry does not match the log)"
            )
        df = _read_parquet(p)
        cols = sorted(
            (c for c in df.columns if c.startswith("m") and c.endswith("_counts")),
            key=lambda c: int(c[1:-7]) if c[1:-7].isdigit() else 0,
        )
        if "t_ns" not in df.columns:
            raise CalibrationError(f"{p}: missing column 't_ns'")
        if len(cols) != ring.n_modules:
            raise CalibrationError(
                f"{log}: {p.name} has {len(cols)} modules but the manifest gives ring "
                f"{ring.name!r} {ring.n_modules} (manifest geometry does not match the log)"
            )
        rings[ring.name] = df
    events: list[tuple[int, str]] | None = None
    ev_path = d / "events.parquet"
    if ev_path.is_file():
        ev = _read_parquet(ev_path)
        if not {"t_ns", "label"} <= set(ev.columns):
            raise CalibrationError(f"{ev_path}: needs columns 't_ns' and 'label'")
        events = [(int(a), str(b)) for a, b in zip(ev["t_ns"], ev["label"], strict=True)]
    failures = meta.get("failures") or []
    return IngestData(
        path=d,
        log=log,
        input_sha256=str(meta.get("input_sha256") or ""),
        aligned=aligned,
        rings=rings,
        events=events,
        failures=[f for f in failures if isinstance(f, dict)],
    )


def ring_attitude(data: IngestData, ring: str) -> tuple[IntArray, FloatArray, BoolArray]:
    """``t_ns``, g_b (T, 3) and ``pose_valid`` of one ring's rows of ``aligned.parquet``."""
    a = data.aligned[data.aligned["ring"] == ring]
    if a.empty:
        raise CalibrationError(f"{data.log}: aligned.parquet has no rows for ring {ring!r}")
    t = a["t_ns"].to_numpy(np.int64)
    g = a[["gx", "gy", "gz"]].to_numpy(np.float64)
    v = a["pose_valid"].to_numpy(bool)
    return t, g, v


def ring_height(data: IngestData, ring: str, world_up: tuple[float, float, float]) -> FloatArray:
    """Height p . up [m] of the reference point at one ring's rows of ``aligned.parquet``
    (NaN without a valid pose); what an absolute ring's static head needs (H1)."""
    a = data.aligned[data.aligned["ring"] == ring]
    missing = [c for c in ("x_m", "y_m", "z_m") if c not in a.columns]
    if missing:
        raise CalibrationError(f"{data.log}: aligned.parquet lacks {', '.join(missing)}")
    h = height_m(a[["x_m", "y_m", "z_m"]].to_numpy(np.float64), world_up)
    return np.where(a["pose_valid"].to_numpy(bool), h, np.nan)


def hold_heights(
    data: IngestData, ring: Ring, vehicle: Vehicle, holds: tuple[Hold, ...] | list[Hold]
) -> FloatArray | None:
    """Mean height [m] of the reference point in each hold, shape (H,); None unless the ring is
    absolute (differential modules do not see the depth)."""
    if not ring.absolute:
        return None
    t, _, _ = ring_attitude(data, ring.name)
    h = ring_height(data, ring.name, vehicle.world_up)
    out = np.full(len(holds), np.nan)
    for i, hold in enumerate(holds):
        sel = (t >= hold.t_start_ns) & (t <= hold.t_end_ns) & np.isfinite(h)
        if sel.any():
            out[i] = float(h[sel].mean())
    return out


def search_holds(data: IngestData, vehicle: Vehicle, processing: Processing) -> HoldSearch:
    """Holds of the log on the first ring's time base (events used when they mark holds)."""
    t, g, v = ring_attitude(data, vehicle.rings[0].name)
    return find_holds(
        t,
        g,
        v,
        rate_threshold_rad_s=processing.hold_rate_threshold_rad_s,
        min_duration_s=processing.hold_min_duration_s,
        settle_s=processing.hold_settle_s,
        max_gap_s=processing.max_gap_s,
        markers=data.events,
    )


@dataclass(frozen=True)
class HoldSamples:
    """The samples of one ring that fall in the holds.

    Attributes:
        t_ns: sample times, shape (n,) [ns].
        hold_index: index of the hold of each sample, shape (n,).
        counts: ADC codes, shape (K, n) (NaN = no value).
        dp_s_pa: dP_s of each module at the sample's hold attitude, shape (K, n) [Pa].
        railed: per module, True if any sample of the whole log is at an ADC rail, shape (K,).
        first_rail_ns: per module, time of the first rail code (-1 if none), shape (K,).
        hold_dp_s_pa: dP_s of each module at each hold's attitude, shape (K, H) [Pa].
    """

    t_ns: IntArray
    hold_index: IntArray
    counts: FloatArray
    dp_s_pa: FloatArray
    railed: BoolArray
    first_rail_ns: IntArray
    hold_dp_s_pa: FloatArray


def hold_samples(
    data: IngestData, ring: Ring, vehicle: Vehicle, holds: tuple[Hold, ...] | list[Hold]
) -> HoldSamples:
    """Select one ring's samples inside the holds and evaluate dP_s at each hold's attitude."""
    df = data.rings[ring.name]
    t = df["t_ns"].to_numpy(np.int64)
    c = df[[f"m{k + 1}_counts" for k in range(ring.n_modules)]].to_numpy(np.float64)
    rail = ring_rails(c, ring)
    railed = rail.any(axis=0)
    first = np.where(railed, t[np.argmax(rail, axis=0)] if t.size else -1, -1).astype(np.int64)
    idx = np.full(t.size, -1, dtype=np.int64)
    for h, hold in enumerate(holds):
        idx[(t >= hold.t_start_ns) & (t <= hold.t_end_ns)] = h
    sel = idx >= 0
    g_h = np.array([h.g_b for h in holds], dtype=np.float64).reshape(-1, 3)
    dp_h = ring_static_reading(g_h, hold_heights(data, ring, vehicle, holds), ring, vehicle)
    hi = idx[sel]
    return HoldSamples(
        t_ns=t[sel],
        hold_index=hi,
        counts=np.ascontiguousarray(c[sel].T),
        dp_s_pa=np.ascontiguousarray(dp_h[hi].T) if hi.size else np.zeros((ring.n_modules, 0)),
        railed=np.asarray(railed, dtype=bool),
        first_rail_ns=first,
        hold_dp_s_pa=np.ascontiguousarray(dp_h.T),
    )


def module_range_pa(ring: Ring, vehicle: Vehicle) -> float:
    """Full hydrostatic range of a module's dP_s over attitudes, 2 rho g R 2 sin(alpha/2) [Pa]
    (2 rho g R for an absolute module, whose depth range adds to it), R the ring's radius."""
    k = vehicle.fluid_density_kg_m3 * vehicle.gravity_m_s2 * ring.radius_m
    if ring.absolute:
        return 2.0 * k
    return 2.0 * k * 2.0 * math.sin(ring.port_separation_rad / 2.0)


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def approach_directions(
    data: IngestData, ring: Ring, vehicle: Vehicle, holds: tuple[Hold, ...], hold_dp: FloatArray
) -> FloatArray:
    """Per module and hold, +1 if the static dP rose into the hold, -1 if it fell, 0 unknown.

    Walks back along the attitude path from the hold's start to the last sample whose dP_s
    differs from the hold's by more than :data:`DIRECTION_DELTA_PA`; shape (K, H).
    """
    t, g, v = ring_attitude(data, ring.name)
    height = ring_height(data, ring.name, vehicle.world_up) if ring.absolute else None
    dp = ring_static_reading(np.where(v[:, None], g, np.nan), height, ring, vehicle)  # (T, K)
    out = np.zeros((ring.n_modules, len(holds)))
    for h, hold in enumerate(holds):
        end = int(np.searchsorted(t, hold.t_start_ns))
        for k in range(ring.n_modules):
            far = np.flatnonzero(np.abs(dp[:end, k] - hold_dp[k, h]) > DIRECTION_DELTA_PA)
            if far.size:
                out[k, h] = np.sign(hold_dp[k, h] - dp[far[-1], k])
    return out


def hysteresis_prior(fits: list[HoldLineFit]) -> tuple[float, float] | None:
    """Half-loop of the ring's modules in Pa, ``(median, sd)`` over the modules whose holds were
    approached from both sides (identifiable), for the modules whose were not: the modules
    are of one type, so their play widths share a scale; the sd (spread across modules, at
    least the median's own standard error) carries the difference. The median is replaced by
    0 when it is within 2 sd / sqrt(n) of it (no common loop in evidence). None with fewer
    than 2 identifiable modules."""
    eta = np.array(
        [f.hysteresis / f.slope for f in fits if math.isfinite(f.hysteresis_se) and f.slope],
        dtype=np.float64,
    )
    se = np.array(
        [f.hysteresis_se / abs(f.slope) for f in fits if math.isfinite(f.hysteresis_se) and f.slope]
    )
    if eta.size < 2:
        return None
    spread = max(float(np.std(eta, ddof=1)), float(np.median(se)))
    centre = float(np.median(eta))
    # no evidence of a common loop (e.g. after the play was compensated, or none): centre 0,
    # the spread still widens the offset's uncertainty
    if abs(centre) <= 2.0 * spread / math.sqrt(eta.size):
        centre = 0.0
    return centre, spread


def _counts(prior: tuple[float, float] | None, fit: HoldLineFit) -> tuple[float, float] | None:
    """A prior in Pa as counts of one module (times its plain-line slope)."""
    if prior is None or not math.isfinite(fit.slope):
        return None
    return prior[0] * fit.slope, prior[1] * abs(fit.slope)


def _sample_r2_rms(
    x: FloatArray, y: FloatArray, slope: float, offset: float
) -> tuple[float, float]:
    """R^2 = 1 - SSR / S_yy and the residual RMS [counts] of the samples about the stored line."""
    use = np.isfinite(x) & np.isfinite(y)
    if use.sum() < 3 or not (math.isfinite(slope) and math.isfinite(offset)):
        return float("nan"), float("nan")
    r = y[use] - offset - slope * x[use]
    ssr = float((r * r).sum())
    syy = float(((y[use] - y[use].mean()) ** 2).sum())
    return (1.0 - ssr / syy if syy > 0 else float("nan")), math.sqrt(ssr / use.sum())


def _structure_flags(
    residual: FloatArray,
    weights: FloatArray,
    hm: HoldMeans,
    holds: tuple[Hold, ...],
    t0_ns: int,
    slope: float = 1.0,
) -> list[str]:
    """Plain-word flags for a down-weighted hold and for hold residuals that trend with time
    (``slope`` [counts/Pa] converts :data:`OUTLIER_MIN_PA` to counts)."""
    flags: list[str] = []
    idx = np.flatnonzero(np.isfinite(hm.mean))
    for j, h in enumerate(idx):
        far = abs(residual[j]) > OUTLIER_MIN_PA * (slope if math.isfinite(slope) else 1.0)
        if weights[j] < OUTLIER_WEIGHT and far:
            flags.append(
                f"hold {h + 1} (t = {(holds[h].t_start_ns - t0_ns) / _NS:.0f} s) lies "
                f"{residual[j]:+.1f} counts off the line and was down-weighted (outlier)"
            )
    se = hm.se[idx]
    se_med = float(np.median(se[np.isfinite(se)])) if np.isfinite(se).any() else 0.0
    big = float(np.ptp(residual)) > max(TREND_MIN_SE * se_med, TREND_MIN_COUNTS)
    if idx.size >= TREND_MIN_HOLDS and big:
        t_mid = np.array([(holds[h].t_start_ns + holds[h].t_end_ns) / 2 for h in idx])
        r = float(np.corrcoef(t_mid, residual)[0, 1])
        if abs(r) > TREND_CORRELATION:
            flags.append(
                f"residual structure: the hold residuals trend with time (r = {r:+.2f}), "
                "a drift during the calibration"
            )
    return flags


#: smallest step of the loop width's finite difference in :func:`width_shifts` [Pa]
WIDTH_STEP_MIN_PA = 0.05


def width_terms(timing: latency.TimingResult, ring: Ring) -> tuple[FloatArray, FloatArray]:
    """Per module of ``ring``, the loop width step of (J2)'s finite difference and the
    variance of the compensation's width error (K,) [Pa, Pa^2], both in the widths' own
    pascals (those of the first linear slope, :func:`latency.sensor_keys` without a slope;
    the JSON's width SE times the calibration's slope is the same dead band in counts).

    An identified width w with SE se: the step is se (at least :data:`WIDTH_STEP_MIN_PA`)
    and the variance se^2. A width not identified (compensated as 0) with an upper bound B:
    the missed width w is N(c, se^2) truncated to w >= 0 (U5''' of docs/dynamic-forces.md, the
    forces' budget's form, :func:`pipeline.estimation.uncertainty.missed_width_moments`): the
    variance is E[w^2] (the compensation's error is w itself) and the step sqrt(E[w^2]) (at
    least :data:`WIDTH_STEP_MIN_PA`; before, B and B^2 / 12 of a width uniform on [0, B]).
    Neither: step 0 (no term)."""
    step = np.zeros(ring.n_modules)
    var = np.zeros(ring.n_modules)
    for k in range(ring.n_modules):
        keys = latency.sensor_keys(timing, ring.name, k + 1)
        se = keys["hysteresis_width_se_pa"]
        bound = keys["hysteresis_width_bound_pa"]
        if keys["hysteresis_width_status"] == "identified" and se is not None:
            step[k], var[k] = max(se, WIDTH_STEP_MIN_PA), se * se
        elif (moments := missed_width_moments(se or 0.0, bound)) is not None:
            step[k], var[k] = max(math.sqrt(moments[1]), WIDTH_STEP_MIN_PA), moments[1]
        elif se is not None and se > 0:
            step[k], var[k] = max(se, WIDTH_STEP_MIN_PA), se * se
    return step, var


def width_shifts(
    raw: IngestData,
    timing: latency.TimingResult,
    ring: Ring,
    holds: tuple[Hold, ...],
) -> FloatArray:
    """The play compensation's error in the hold means (J2 of :mod:`pipeline.physics.hold_fit`),
    shape (K, H) [counts]: per module k, u_h = (d ybar_h / d w_k) sigma_w,k, the shift of each
    compensated hold mean for a one-sigma error of the module's loop width.

    The derivative is a secant: the ring's counts as the calibration compensated them
    (``timing.compensation_base``: ``raw``'s counts with rail codes out and an absolute
    ring's stirred ring mean out, L6, as the clock search made them) compensated again with
    every width moved by its step (:func:`width_terms`; one play for all modules, each column
    is its own), the hold means of both differenced. An identified width steps down as far
    as its SE allows (not below 0) and up by it; a width not identified from 0 to
    sqrt(E[w^2]) of its distribution (U5'''). A module whose play is engaged when it enters
    a hold gets d ybar_h / d w = s d_h / 2 (d_h the approach direction, s the slope): the
    direction column of the fit then takes all of it; inside the dead band it is less."""
    fit = timing.widths.get(ring.name)
    out = np.zeros((ring.n_modules, len(holds)))
    if fit is None:
        return out
    step, var = width_terms(timing, ring)
    if not np.any(step > 0):
        return out
    df = raw.rings[ring.name]
    t_ns = df["t_ns"].to_numpy(np.int64)
    cols = [f"m{k + 1}_counts" for k in range(ring.n_modules)]
    counts = df[cols].to_numpy(np.float64)
    rail = ring_rails(counts, ring)
    base = timing.compensation_base[ring.name]
    idx = np.full(t_ns.size, -1, dtype=np.int64)
    for h, hold in enumerate(holds):
        idx[(t_ns >= hold.t_start_ns) & (t_ns <= hold.t_end_ns)] = h
    return compensation_shifts(
        counts, base, rail, idx, len(holds), fit.width_pa, fit.slope, step, var
    )


def compensation_shifts(
    counts: FloatArray,
    base: FloatArray,
    rail: BoolArray,
    hold_index: IntArray,
    n_holds: int,
    width_pa: npt.ArrayLike,
    slope: npt.ArrayLike,
    step_pa: FloatArray,
    var_pa2: FloatArray,
) -> FloatArray:
    """(J2)'s secant of :func:`width_shifts` (K, H) [counts]: ``counts`` (T, K) the ring's
    readings, ``base`` (T, K) what the compensation runs on (rails NaN; an absolute ring's
    stirred mean out), ``rail`` (T, K) the rail codes (out of the hold means), ``hold_index``
    (T,) the hold of each sample (-1 none), the widths [Pa] and first slopes [counts/Pa]
    the calibration compensated with, and :func:`width_terms`' steps and variances."""
    w0 = np.nan_to_num(np.asarray(width_pa, dtype=np.float64))
    lo = np.where(w0 > 0, np.maximum(w0 - step_pa, 0.0), w0)
    hi = w0 + step_pa

    def mean_of(width: FloatArray) -> FloatArray:
        comp = compensated_counts(base, width, slope, hy.PLAY_WEIGHT, latency.SMOOTH_FULL)
        y = np.where(rail, np.nan, np.where(np.isfinite(comp), comp, counts))
        return np.array([hold_means(y[:, k], hold_index, n_holds).mean for k in range(y.shape[1])])

    d_w = np.where(hi > lo, hi - lo, np.nan)
    with np.errstate(invalid="ignore"):
        g = (mean_of(hi) - mean_of(lo)) / d_w[:, None]  # d ybar / d w [counts / Pa]
    return np.asarray(np.nan_to_num(g * np.sqrt(var_pa2)[:, None]), dtype=np.float64)


def _fit_ring(
    data: IngestData,
    ring: Ring,
    vehicle: Vehicle,
    processing: Processing,
    holds: tuple[Hold, ...],
    t0_ns: int,
    shifts: FloatArray | None = None,
) -> list[dict[str, Any]]:
    """Fit every module of one ring; returns the sensor records of the JSON. ``shifts``
    (K, H) [counts]: :func:`width_shifts` (None: no compensation term)."""
    s = hold_samples(data, ring, vehicle, holds)
    u = np.zeros((ring.n_modules, len(holds))) if shifts is None else shifts
    direction = approach_directions(data, ring, vehicle, holds, s.hold_dp_s_pa)
    usable = np.isfinite(s.counts) & ~ring_rails(s.counts, ring)
    y = np.where(usable, s.counts, np.nan)
    fit = fit_line(np.where(usable, s.dp_s_pa, np.nan), y)  # S(1) abscissa, OLS per module
    lo, hi = processing.slope_band_counts_per_pa
    scale = ring.fields.pa_per_unit  # None for counts
    need_spread = MIN_SPREAD_FRACTION * module_range_pa(ring, vehicle)
    # rail and silent are judged here from the counts themselves; other kinds that ingest
    # reports (e.g. "stuck") cannot be seen in the counts' values and are honoured
    ingest_fail = {
        int(f.get("module", 0)): f
        for f in data.failures
        if f.get("ring") == ring.name and f.get("kind") not in SELF_CHECKED_KINDS
    }
    means = [hold_means(y[k], s.hold_index, len(holds)) for k in range(ring.n_modules)]
    fits = [
        fit_hold_line(s.hold_dp_s_pa[k], means[k].mean, means[k].se, direction[k], None, u[k])
        for k in range(ring.n_modules)
    ]
    healthy = [
        f
        for k, f in enumerate(fits)
        if not s.railed[k] and np.isfinite(y[k]).sum() > SILENT_FRACTION_MAX * y.shape[1]
    ]
    prior = hysteresis_prior(healthy)
    for k in range(ring.n_modules):
        if not direction_identifiable(direction[k]):
            fits[k] = fit_hold_line(
                s.hold_dp_s_pa[k],
                means[k].mean,
                means[k].se,
                direction[k],
                _counts(prior, fits[k]),
                u[k],
            )
    out: list[dict[str, Any]] = []
    for k in range(ring.n_modules):
        flags: list[str] = []
        failed = False
        n_total = int(s.counts.shape[1])
        n_silent = int((~np.isfinite(s.counts[k])).sum())
        used_holds = [h for h in range(len(holds)) if (usable[k] & (s.hold_index == h)).any()]
        n_distinct = distinct_orientations([holds[h] for h in used_holds])
        if s.railed[k]:
            failed = True
            flags.append(
                "railed: ADC rail code from t = "
                f"{(int(s.first_rail_ns[k]) - t0_ns) / _NS:.1f} s; excluded from later stages"
            )
        if n_total and n_silent > SILENT_FRACTION_MAX * n_total:
            failed = True
            flags.append(
                f"silent: no value in {100 * n_silent / n_total:.0f} % of hold samples; "
                "excluded from later stages"
            )
        elif n_silent > DROPOUT_FLAG_FRACTION * n_total:
            flags.append(f"{n_silent} hold samples without a value were left out of the fit")
        if k + 1 in ingest_fail:
            f = ingest_fail[k + 1]
            failed = True
            flags.append(f"ingest reported the module {f.get('kind', 'failed')}")
        if not failed and n_distinct < MIN_HOLDS:
            failed = True
            flags.append(f"readings in only {n_distinct} distinct holds (need {MIN_HOLDS})")
        spread = float(fit.x_spread[k])
        if not failed and spread < need_spread:
            raise CalibrationError(
                f"{data.log}: {ring.name} module {k + 1}: static dP spread across the holds is "
                f"only {spread:.1f} Pa (need {need_spread:.0f} Pa); the hold orientations do "
                "not separate its slope from its offset"
            )
        # the hold is the unit: Huber line through the hold means, jackknife errors
        hm, hf = means[k], fits[k]
        slope, offset = hf.slope, hf.offset
        if not math.isfinite(slope):
            slope, offset = float(fit.slope[k]), float(fit.intercept[k])
        r2, rms_c = _sample_r2_rms(s.dp_s_pa[k], y[k], slope, offset)
        if math.isfinite(r2) and r2 < processing.r2_threshold:
            flags.append(f"R^2 = {r2:.3f} is below the threshold {processing.r2_threshold:g}")
        band_slope = slope * (scale or 1.0)  # counts/Pa, or Pa/Pa for a pressure unit
        if math.isfinite(slope) and not lo <= band_slope <= hi:
            what = "counts/Pa" if scale is None else "Pa/Pa"
            flags.append(
                f"slope {band_slope:.4g} {what} is outside the plausible band [{lo:g}, {hi:g}]"
            )
        if not failed:
            flags += _structure_flags(hf.residual, hf.weights, hm, holds, t0_ns, abs(slope))
        hold_w = np.full(len(holds), np.nan)
        hold_r = np.full(len(holds), np.nan)
        used = np.isfinite(hm.mean)
        hold_w[used], hold_r[used] = hf.weights, hf.residual
        status = "failed" if failed else ("flagged" if flags else "ok")
        out.append(
            {
                "ring": ring.name,
                "module": k + 1,
                "gamma_rad": float(ring.gamma[k]),
                "unit": ring.unit,
                "slope_counts_per_pa": _finite(slope),
                "offset_counts": _finite(offset),
                "slope_pa_per_pa": _finite(slope * scale) if scale is not None else None,
                "offset_pa": _finite(offset * scale) if scale is not None else None,
                "slope_se_counts_per_pa": _finite(hf.slope_se),
                "offset_se_counts": _finite(hf.offset_se),
                "slope_offset_cov": _finite(hf.slope_offset_cov),
                "hold_hysteresis_counts": _finite(hf.hysteresis),
                "hold_hysteresis_se_counts": _finite(hf.hysteresis_se),
                "r2": _finite(r2),
                "slope_se": _finite(hf.slope_se),
                "offset_se": _finite(hf.offset_se),
                "residual_rms_counts": _finite(rms_c),
                "residual_rms_pa": _finite(rms_c / abs(slope)) if slope else None,
                "n_samples": int(fit.n[k]),
                "n_holds": len(used_holds),
                "dp_spread_pa": spread,
                "hold_dp_s_pa": [float(x) for x in s.hold_dp_s_pa[k]],
                "hold_mean_counts": [_finite(float(x)) for x in hm.mean],
                "hold_mean_se_counts": [_finite(float(x)) for x in hm.se],
                "hold_weight": [_finite(float(x)) for x in hold_w],
                "hold_direction": [int(x) for x in direction[k]],
                "hold_residual_counts": [_finite(float(x)) for x in hold_r],
                "flags": flags,
                "failed": failed,
                "status": status,
            }
        )
    return out


def calibrate(ingest_dir: str | Path, campaign: Campaign, name: str) -> dict[str, Any]:
    """Calibrate every module from one calibration log's ingest folder.

    Args:
        ingest_dir: ``PROCESSED/ingest/<log>/``.
        campaign: the loaded manifest (geometry, ADC resolution, processing settings).
        name: the calibration's name in the manifest (``[[calibration]] name``).

    Returns:
        The JSON document of docs/contracts.md "calibrate" (deterministic: no wall-clock times).

    Raises:
        CalibrationError: see the module docstring; the message names the log.
        ConfigError: ``name`` is not a calibration of the manifest.
    """
    cal = campaign.calibration(name)
    vehicle, proc = campaign.vehicle, campaign.processing
    data = load_ingest(ingest_dir, vehicle)
    if Path(data.log).stem != cal.log.stem:
        raise CalibrationError(
            f"{data.path}: holds log {data.log!r} but calibration {name!r} of the manifest is "
            f"of log {cal.log.name!r}"
        )
    search = search_holds(data, vehicle, proc)
    holds = search.holds
    n_distinct = distinct_orientations(holds)
    if n_distinct < MIN_HOLDS:
        raise CalibrationError(
            f"{data.log}: only {n_distinct} distinct static holds found (need {MIN_HOLDS}; "
            f"holds: {len(holds)} from {search.source}, rate below "
            f"{proc.hold_rate_threshold_rad_s:g} rad/s for at least {proc.hold_min_duration_s:g} s)"
        )
    t0 = int(ring_attitude(data, vehicle.rings[0].name)[0][0])
    # clock offset and module hysteresis (pipeline.estimation.latency); the fit below then runs on
    # the counts with the identified play inverted (H4), so the holds approached from above
    # and from below no longer bias slope and offset
    timing = latency.calibrate_timing(
        data.path,
        data.rings,
        vehicle,
        proc.max_gap_s,
        [(h.t_start_ns, h.t_end_ns) for h in holds],
        proc.hold_settle_s,
    )
    raw = data
    data = latency.with_compensated_counts(data, timing, vehicle)
    sensors: list[dict[str, Any]] = []
    for ring in vehicle.rings:
        shifts = width_shifts(raw, timing, ring, holds)
        sensors += [
            rec
            | latency.sensor_keys(timing, ring.name, int(rec["module"]), rec["slope_counts_per_pa"])
            for rec in _fit_ring(data, ring, vehicle, proc, holds, t0, shifts)
        ]
    good = [s["r2"] for s in sensors if not s["failed"] and s["r2"] is not None]
    return {
        "calibration": name,
        "log": data.log,
        "campaign": campaign.name,
        "manifest_log": cal.log.name,
        "input_sha256": data.input_sha256,
        "llpipe_version": pipeline.__version__,
        "hold_source": search.source,
        "n_distinct_holds": n_distinct,
        "holds": [
            {
                "t_start_ns": h.t_start_ns,
                "t_end_ns": h.t_end_ns,
                "still_start_ns": h.still_start_ns,
                "roll_rad": h.roll_rad,
                "pitch_rad": h.pitch_rad,
                "gx": h.g_b[0],
                "gy": h.g_b[1],
                "gz": h.g_b[2],
                "n_samples": h.n_samples,
                "source": h.source,
            }
            for h in holds
        ],
        "sensors": sensors,
        "r2_mean": float(np.mean(good)) if good else None,
        "r2_std": float(np.std(good)) if good else None,
        "n_failed": sum(1 for s in sensors if s["failed"]),
        "settings": {
            "r2_threshold": proc.r2_threshold,
            "slope_band_counts_per_pa": list(proc.slope_band_counts_per_pa),
            "hold_rate_threshold_rad_s": proc.hold_rate_threshold_rad_s,
            "hold_min_duration_s": proc.hold_min_duration_s,
            "hold_settle_s": proc.hold_settle_s,
            "adc_bits": vehicle.adc_bits,
            "adc_bits_by_ring": {r.name: r.adc_bits for r in vehicle.rings},
        },
        "warnings": list(search.warnings),
    } | latency.json_keys(timing)
