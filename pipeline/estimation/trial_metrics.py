"""Trial metrics: sway tracking error, wave-generator plate cycles and force statistics.

Pure functions and records over arrays and tables already in memory; reading the stage inputs
and writing the tables is :mod:`pipeline.stages.trials`, drawing the figures
:mod:`pipeline.report.trial_figures`. The rules (disturbance window, reference position,
plate cycles, the PID vs LLFF comparison) are described in :mod:`pipeline.stages.trials` and
``docs/reports.md`` ("llpipe trials").
"""

from __future__ import annotations

import calendar
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from pipeline.estimation.repeat_stats import improvement_interval

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: Plate oscillations whose robust half-range is below this are treated as "plate at rest" [m].
MIN_PLATE_AMPLITUDE_M = 2e-3
#: Schmitt-trigger half-band for the zero crossings, as a fraction of the robust half-range.
HYSTERESIS_FRACTION = 0.25
#: Cycles smaller than this fraction of the median cycle amplitude are start-up / run-down
#: transients of the plate drive and are not counted.
STEADY_FRACTION = 0.75


# --------------------------------------------------------------------------------------------
# Records
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Window:
    """A time window of a log.

    Attributes:
        t_start_ns: first time inside the window [ns].
        t_end_ns: last time inside the window [ns].
        source: where each end came from, e.g. ``"quiet_end..log_end"``.
    """

    t_start_ns: int
    t_end_ns: int
    source: str

    def mask(self, t_ns: IntArray) -> npt.NDArray[np.bool_]:
        """Boolean mask of the times that lie inside the window (ends included)."""
        return (t_ns >= self.t_start_ns) & (t_ns <= self.t_end_ns)


@dataclass(frozen=True)
class PlateCycles:
    """The plate oscillation cut into full cycles.

    Attributes:
        frequency_hz: 1 / period of each full cycle [Hz].
        amplitude_m: half the peak-to-peak excursion inside each cycle [m].
    """

    frequency_hz: FloatArray
    amplitude_m: FloatArray

    @property
    def n_cycles(self) -> int:
        """Number of full cycles found."""
        return int(self.frequency_hz.size)


@dataclass(frozen=True)
class TrialMetrics:
    """Everything the trials table holds for one trial (see the module docstring)."""

    trial: str
    controller: str
    disturbance: str
    window: Window
    reference: str
    n_samples: int
    mean_error_over_d: float
    rms_error_over_d: float
    plate: PlateCycles
    force_stats: dict[str, float]
    sensor_failures: str = ""
    warnings: tuple[str, ...] = ()
    log_start_ns: int = 0
    flow_stats: dict[str, float] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        """One row of ``tables/trials.csv``: times for people, in seconds from the log's first
        sample, and the log's start as ISO 8601 UTC (no epoch nanoseconds)."""
        f, a = self.plate.frequency_hz, self.plate.amplitude_m
        w, t0 = self.window, self.log_start_ns
        return {
            "trial": self.trial,
            "controller": self.controller,
            "disturbance": self.disturbance,
            "log_start_utc": iso_utc(t0),
            "window_start_s": seconds_between(t0, w.t_start_ns),
            "window_end_s": seconds_between(t0, w.t_end_ns),
            "window_duration_s": seconds_between(w.t_start_ns, w.t_end_ns),
            "window_source": self.window.source,
            "reference": self.reference,
            "n_samples": self.n_samples,
            "mean_error_over_d": self.mean_error_over_d,
            "rms_error_over_d": self.rms_error_over_d,
            "plate_n_cycles": self.plate.n_cycles,
            "plate_frequency_hz_mean": _mean(f),
            "plate_frequency_hz_std": _std(f),
            "plate_amplitude_m_mean": _mean(a),
            "plate_amplitude_m_std": _std(a),
            **self.flow_stats,
            **self.force_stats,
            "sensor_failures": self.sensor_failures,
        }


def seconds_between(t0_ns: int, t_ns: int) -> float:
    """``(t_ns - t0_ns)`` in seconds [s], from the exact integer difference (so an 18 s window
    is 18.0, not 17.999999999), rounded to the nanosecond."""
    return round((int(t_ns) - int(t0_ns)) / 1e9, 9)


def iso_utc(t_ns: int) -> str:
    """ISO 8601 UTC of an epoch time [ns], e.g. ``2019-03-01T10:04:25.000000001Z`` (the
    fraction to the nanosecond, trailing zeros dropped; none for whole seconds)."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    stamp = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(sec))
    frac = f"{nsec:09d}".rstrip("0")
    return f"{stamp}.{frac}Z" if frac else f"{stamp}Z"


def parse_iso_utc(stamp: str) -> int:
    """The epoch time [ns] of an ISO 8601 UTC stamp written by :func:`iso_utc` (its inverse).

    Raises:
        ValueError: when ``stamp`` is not of the form ``YYYY-MM-DDTHH:MM:SS[.fraction]Z``.
    """
    if not stamp.endswith("Z"):
        raise ValueError(f"not a UTC time stamp (no trailing Z): {stamp!r}")
    whole, _, frac = stamp[:-1].partition(".")
    if len(frac) > 9 or (frac and not frac.isdigit()):
        raise ValueError(f"bad fraction of a second in {stamp!r}")
    sec = calendar.timegm(time.strptime(whole, "%Y-%m-%dT%H:%M:%S"))
    return sec * 1_000_000_000 + int(frac.ljust(9, "0") or 0)


def _mean(x: FloatArray) -> float:
    return float(np.mean(x)) if x.size else math.nan


def _std(x: FloatArray) -> float:
    """Sample standard deviation (ddof = 1); NaN for fewer than two values."""
    return float(np.std(x, ddof=1)) if x.size > 1 else math.nan


# --------------------------------------------------------------------------------------------
# Pure metrics
# --------------------------------------------------------------------------------------------


def tracking_error(
    y_m: FloatArray, y_d_m: FloatArray | float, diameter_m: float
) -> tuple[float, float, int]:
    """Mean and RMS of the normalised tracking error ``|y - y_d| / D`` over finite samples.

    Args:
        y_m: sway position samples [m].
        y_d_m: desired position, per sample or one value [m].
        diameter_m: hull diameter D [m].

    Returns:
        ``(mean, rms, n)``: mean of ``|y - y_d| / D`` [-], its root mean square [-] and the
        number of finite samples used (NaN, NaN, 0 when there is none).
    """
    e = np.abs(np.asarray(y_m, dtype=np.float64) - y_d_m) / diameter_m
    e = e[np.isfinite(e)]
    if e.size == 0:
        return math.nan, math.nan, 0
    return float(np.mean(e)), float(np.sqrt(np.mean(e * e))), int(e.size)


def reference_position(
    y: FloatArray,
    setpoint: FloatArray,
    inside: npt.NDArray[np.bool_],
    quiet: npt.NDArray[np.bool_],
) -> tuple[str, FloatArray | float] | None:
    """The sway reference y_d of a trial (docs/reports.md "Tracking error").

    The controller's setpoint (per sample, the whole array) when it has a finite value inside
    the disturbance window (``inside``), else the rest position, the mean of the valid ``y``
    over the quiet window (``quiet``). Returns ``(reference label, y_d)``, or None when neither
    exists.
    """
    if np.isfinite(setpoint[inside]).any():
        return "setpoint", setpoint
    quiet_y = y[quiet]
    quiet_y = quiet_y[np.isfinite(quiet_y)]
    if quiet_y.size == 0:
        return None
    return "quiet-mean", float(np.mean(quiet_y))


def centred_half_range(x: FloatArray) -> tuple[FloatArray, float]:
    """``x`` centred on its mean, and its robust half-range ``(p95 - p5) / 2`` (same unit)."""
    c = x - np.mean(x)
    p5, p95 = np.percentile(c, [5.0, 95.0])
    return c, 0.5 * float(p95 - p5)


def plate_cycles(
    t_ns: IntArray,
    position_m: FloatArray,
    min_amplitude_m: float = MIN_PLATE_AMPLITUDE_M,
    hysteresis_fraction: float = HYSTERESIS_FRACTION,
    steady_fraction: float = STEADY_FRACTION,
) -> PlateCycles:
    """Cut a plate position signal into full cycles and measure each.

    The signal is centred on its mean. Upward zero crossings are found with a Schmitt trigger
    (a crossing counts only once the signal has been below ``-h`` and then rises above ``+h``,
    ``h = hysteresis_fraction`` times the robust half-range ``(p95 - p5) / 2``), so sensor
    noise near zero does not split cycles; the crossing time is the linear interpolation of the
    last sign change before the signal leaves the band. A cycle runs from one upward crossing
    to the next: its frequency is 1 / period and its amplitude half the peak-to-peak excursion
    of the samples inside it (sampling biases this low by at most ``1 - cos(pi f / f_s)``).
    A signal whose robust half-range is below ``min_amplitude_m`` is a plate at rest: no cycles.
    Cycles whose amplitude is below ``steady_fraction`` times the median cycle amplitude are the
    drive's start-up ramp or run-down and are dropped, so the statistics describe the steady
    oscillation the controllers faced.

    Args:
        t_ns: sample times, increasing [ns].
        position_m: plate root position [m]; NaN samples are dropped.
        min_amplitude_m: smallest half-range treated as an oscillation [m].
        hysteresis_fraction: trigger half-band as a fraction of the robust half-range [-].
        steady_fraction: smallest cycle amplitude kept, relative to the median cycle [-].

    Returns:
        The per-cycle frequencies [Hz] and amplitudes [m] (empty when there is no full cycle).
    """
    empty = PlateCycles(np.empty(0), np.empty(0))
    x = np.asarray(position_m, dtype=np.float64)
    ok = np.isfinite(x)
    x = x[ok]
    t = (np.asarray(t_ns, dtype=np.int64)[ok] - (int(t_ns[0]) if len(t_ns) else 0)) * 1e-9
    if x.size < 4:
        return empty
    x, half_range = centred_half_range(x)
    if half_range < min_amplitude_m:
        return empty
    h = hysteresis_fraction * half_range
    state = np.where(x > h, 1, np.where(x < -h, -1, 0))
    idx = np.flatnonzero(state)
    s = state[idx]
    rising = (s[:-1] == -1) & (s[1:] == 1)
    up = idx[1:][rising]  # first sample above +h after having been below -h
    if up.size < 2:
        return empty
    ar = np.arange(x.size)
    last_nonpos = np.maximum.accumulate(np.where(x <= 0.0, ar, -1))
    j = last_nonpos[up - 1]  # x[j] <= 0 < x[j + 1]
    frac = -x[j] / (x[j + 1] - x[j])
    tc = t[j] + frac * (t[j + 1] - t[j])
    period = np.diff(tc)
    bounds = j + 1
    seg_max = np.maximum.reduceat(x, bounds)[:-1]
    seg_min = np.minimum.reduceat(x, bounds)[:-1]
    amplitude = 0.5 * (seg_max - seg_min)
    steady = amplitude >= steady_fraction * float(np.median(amplitude))
    return PlateCycles(1.0 / period[steady], amplitude[steady])


def force_stats(values: FloatArray, prefix: str) -> dict[str, float]:
    """Mean magnitude, RMS and largest magnitude of a force over its finite samples.

    Args:
        values: force samples [N].
        prefix: column stem, e.g. ``"fy"`` gives ``fy_abs_mean_n``, ``fy_rms_n``,
            ``fy_abs_max_n``.

    Returns:
        The three statistics [N] (NaN when no sample is finite).
    """
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        nan = math.nan
        return {f"{prefix}_abs_mean_n": nan, f"{prefix}_rms_n": nan, f"{prefix}_abs_max_n": nan}
    a = np.abs(v)
    return {
        f"{prefix}_abs_mean_n": float(np.mean(a)),
        f"{prefix}_rms_n": float(np.sqrt(np.mean(v * v))),
        f"{prefix}_abs_max_n": float(np.max(a)),
    }


def uncertainty_stats(forces: pd.DataFrame, inside: npt.NDArray[np.bool_]) -> dict[str, float]:
    """RMS over the window of the vehicle sway force's standard error, ``fy_se_rms_n`` [N],
    and its largest value, ``fy_se_max_n`` (NaN when the forces table has no ``fy_se_n``)."""
    nan = float("nan")
    if "fy_se_n" not in forces:
        return {"fy_se_rms_n": nan, "fy_se_max_n": nan}
    v = forces["fy_se_n"].to_numpy(dtype=np.float64)[inside]
    v = v[np.isfinite(v)]
    if not v.size:
        return {"fy_se_rms_n": nan, "fy_se_max_n": nan}
    return {"fy_se_rms_n": float(np.sqrt(np.mean(v * v))), "fy_se_max_n": float(v.max())}


def disturbance_window(
    quiet: Window,
    events: pd.DataFrame | None,
    log_end_ns: int,
    plate_motion: Callable[[int], tuple[int, int] | None] | None = None,
) -> Window:
    """The disturbance window of a trial: one rule for every controller.

    When the plate moves after the quiet window, the window is the plate's own motion: from
    the first to the last time the plate leaves its trigger band (``plate_motion(quiet end)``,
    see :func:`plate_motion_ns`; source ``plate_start..plate_stop``). The plate record is the
    disturbance itself and every disturbed trial has it, so passive, PID and LLFF trials are
    measured over the same part of their disturbance whether or not their log carries events.
    Only a trial whose plate does not move (or that has no plate stream) falls back to the
    events: start at the ``disturbance_start`` event, else at the end of the quiet window; end
    at the first ``disturbance_end`` event after the start, else at the last pressure sample.

    Args:
        quiet: the quiet window from the dynamic stage's sidecar.
        events: the ``events`` table (``t_ns``, ``label``) or None when the log has none.
        log_end_ns: time of the last pressure sample of the log [ns].
        plate_motion: given a start time [ns], the plate's first and last time outside its
            trigger band after it [ns], or None when it does not move.
    """
    if plate_motion is not None:
        motion = plate_motion(int(quiet.t_end_ns))
        if motion is not None and motion[0] < motion[1]:
            return Window(int(motion[0]), int(motion[1]), "plate_start..plate_stop")
    start, start_src = quiet.t_end_ns, "quiet_end"
    end, end_src = log_end_ns, "log_end"
    if events is not None and len(events):
        labels = events["label"].astype(str).to_numpy()
        times = events["t_ns"].to_numpy(dtype=np.int64)
        starts = times[labels == "disturbance_start"]
        ends = times[labels == "disturbance_end"]
        if starts.size:
            start, start_src = int(starts.min()), "event"
        if ends.size:
            later = ends[ends > start]
            if later.size:
                end, end_src = int(later.min()), "event"
    return Window(int(start), int(end), f"{start_src}..{end_src}")


def plate_motion_ns(
    t_ns: IntArray,
    position_m: FloatArray,
    t_from_ns: int,
    min_amplitude_m: float = MIN_PLATE_AMPLITUDE_M,
    hysteresis_fraction: float = HYSTERESIS_FRACTION,
) -> tuple[int, int] | None:
    """When the plate moves: the first and the last time after ``t_from_ns`` it leaves its
    trigger band.

    The samples from ``t_from_ns`` on are centred on their mean; the band is ``+-h`` with
    ``h = hysteresis_fraction`` times the robust half-range, as in :func:`plate_cycles`.

    Returns:
        The times of the first and last sample outside the band [ns], or None when the plate
        does not oscillate (robust half-range below ``min_amplitude_m``) or there are no
        samples.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    x = np.asarray(position_m, dtype=np.float64)
    keep = (t >= t_from_ns) & np.isfinite(x)
    t, x = t[keep], x[keep]
    if x.size < 4:
        return None
    x, half_range = centred_half_range(x)
    if half_range < min_amplitude_m:
        return None
    out = np.flatnonzero(np.abs(x) > hysteresis_fraction * half_range)
    return (int(t[out[0]]), int(t[out[-1]])) if out.size else None


def comparison_table(trials: pd.DataFrame) -> pd.DataFrame:
    """PID vs LLFF per disturbance condition, averaged over repeats, passive for reference.

    For each disturbance label that has trials, the mean over repeats of ``mean_error_over_d``
    and ``rms_error_over_d`` per controller (``pid``, ``llff``, ``passive``; labels compared
    case-insensitively), the number of repeats, and the improvement of LLFF over PID in percent,
    ``100 (PID - LLFF) / PID`` (positive = LLFF tracks better; NaN when either is missing)
    with the 95 % bootstrap interval of the mean-error improvement
    (:func:`pipeline.estimation.repeat_stats.improvement_interval`).
    Trials in which a sensor module failed (column ``sensor_failures``, when present) compare
    the failure handling, not the controllers: they are left out and listed in ``excluded``.

    Args:
        trials: the trials table (columns ``controller``, ``disturbance``,
            ``mean_error_over_d``, ``rms_error_over_d``).
    """
    failed = (
        trials["sensor_failures"].fillna("").astype(str) != ""
        if "sensor_failures" in trials
        else pd.Series(False, index=trials.index)
    )
    ctrl = trials["controller"].astype(str).str.lower()
    rows = []
    for dist in sorted(trials["disturbance"].astype(str).unique()):
        at = trials["disturbance"].astype(str) == dist
        here = at & ~failed
        row: dict[str, Any] = {"disturbance": dist}
        means: dict[tuple[str, str], float] = {}
        values: dict[tuple[str, str], FloatArray] = {}
        for c in ("pid", "llff", "passive"):
            sel = trials[here & (ctrl == c)]
            row[f"n_{c}"] = len(sel)
            for m in ("mean", "rms"):
                col = f"{m}_error_over_d"
                v = sel[col].to_numpy(dtype=np.float64)
                v = v[np.isfinite(v)]
                values[(c, m)] = v
                means[(c, m)] = float(np.mean(v)) if v.size else math.nan
        for m in ("mean", "rms"):
            pid, llff = means[("pid", m)], means[("llff", m)]
            row[f"pid_{m}_error_over_d"] = pid
            row[f"llff_{m}_error_over_d"] = llff
            row[f"{m}_improvement_pct"] = improvement_pct(pid, llff)
            if m == "mean":
                lo, hi = improvement_interval(values[("pid", m)], values[("llff", m)])
                row["mean_improvement_ci_low_pct"] = lo
                row["mean_improvement_ci_high_pct"] = hi
        for m in ("mean", "rms"):
            row[f"passive_{m}_error_over_d"] = means[("passive", m)]
        names = trials["trial"] if "trial" in trials else pd.Series("", index=trials.index)
        row["excluded"] = " ".join(names[at & failed].astype(str))
        rows.append(row)
    return pd.DataFrame(rows)


def improvement_pct(pid: float, llff: float) -> float:
    """``100 (PID - LLFF) / PID`` [%]; NaN when either is NaN or PID is zero."""
    if not (math.isfinite(pid) and math.isfinite(llff)) or pid == 0.0:
        return math.nan
    return 100.0 * (pid - llff) / pid


def plate_groups(trials: list[TrialMetrics]) -> pd.DataFrame:
    """Plate cycles pooled per (controller, disturbance): the data of Supp. Fig. 7.

    Mean and sample standard deviation over every full cycle of every repeat; groups with no
    cycle (plate at rest) are kept with NaN so the table shows them.
    """
    groups: dict[tuple[str, str], list[TrialMetrics]] = {}
    for m in trials:
        groups.setdefault((m.controller, m.disturbance), []).append(m)
    rows = []
    for (c, d), ms in sorted(groups.items()):
        f = np.concatenate([m.plate.frequency_hz for m in ms])
        a = np.concatenate([m.plate.amplitude_m for m in ms])
        rows.append(
            {
                "controller": c,
                "disturbance": d,
                "n_trials": len(ms),
                "n_cycles": int(f.size),
                "frequency_hz_mean": _mean(f),
                "frequency_hz_std": _std(f),
                "amplitude_m_mean": _mean(a),
                "amplitude_m_std": _std(a),
            }
        )
    return pd.DataFrame(rows)
