"""Dynamic pressure of one trial as arrays: counts -> Pa -> minus hysteresis -> minus static ->
minus offset (the method: :mod:`pipeline.stages.dynamic` and docs/dynamic-forces.md).

Pure: no files. :mod:`pipeline.stages.dynamic` reads the ingest folder and the calibration,
calls :func:`compute_dynamic` and writes the dynamic table; the streaming form, sample by
sample, is :mod:`pipeline.online`.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from pipeline.config import Campaign, Ring, Vehicle
from pipeline.errors import StageError
from pipeline.estimation.align import shift_onto_clock
from pipeline.estimation.quiet import (
    QuietWindow,
    RingActivity,
    find_quiet_window,
    find_quiet_window_after,
)
from pipeline.io.contracts import Columns, DynamicTable
from pipeline.io.labels import Labels
from pipeline.physics import attitude
from pipeline.physics import failures as fl
from pipeline.physics import hysteresis as hy
from pipeline.physics.hydrostatics import ring_static_reading
from pipeline.physics.sensor import dp_from_counts

if TYPE_CHECKING:  # compute_dynamic also takes an events DataFrame (tests)
    import pandas as pd

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
CodeArray = npt.NDArray[np.int8]


#: The play compensation's correction is evaluated on the reading averaged over this long [s]
#: (docs/dynamic-forces.md "Hysteresis"): sensor noise then passes with gain 1, not 1 / a = 2;
#: 0.1 s is short against the pressure changes that move the play (the roll and the wave,
#: under 3 Hz).
COMPENSATION_SMOOTH_S = 0.1


#: A calibration's clock offset is applied when it is at least this many of its standard
#: errors from zero (docs/dynamic-forces.md "Clock offset").
CLOCK_SIGNIFICANCE = 2.0


#: Columns of the dynamic table, in order (docs/contracts.md "dynamic").
#: Columns measured from the module: NaN in the written table where ``valid`` is false
#: (``docs/contracts.md``, missing values; the raw counts stay in the ingest tables).
MEASURED = ("counts", "dp_pa", "hysteresis_pa", "dynamic_dp_pa")


#: The ``failure`` labels by code: those of :mod:`pipeline.physics.failures` (0 healthy, rail,
#: silent, stuck), then ``pose`` and ``calibration`` (module docstring).
FAILURES = (*(fl.NAMES[i] for i in range(len(fl.NAMES))), "pose", "calibration")
POSE, CALIBRATION = FAILURES.index("pose"), FAILURES.index("calibration")


COLUMNS = (
    "t_ns",
    "ring",
    "module",
    "gamma_rad",
    "counts",
    "dp_pa",
    "static_dp_pa",
    "hysteresis_pa",
    "offset_pa",
    "dynamic_dp_pa",
    "valid",
    "failure",
    "gx",
    "gy",
    "gz",
    "roll_rad",
    "pitch_rad",
)


@dataclass(frozen=True)
class RingData:
    """One ring's ingested samples.

    Attributes:
        ring: the ring's geometry.
        t_ns: sample times, shape (T,) [ns].
        counts: ADC codes, shape (T, K) [counts]; NaN = no value.
        g_b: gravity direction in the body frame, shape (T, 3) [-] (NaN where no pose).
        pose_valid: attitude available, shape (T,).
        roll_rad: roll phi, shape (T,) [rad].
        pitch_rad: pitch theta, shape (T,) [rad].
        plate_position_m: plate position at the samples, shape (T,) [m], or None.
        height_m: height p . up of the mocap reference point, shape (T,) [m] (NaN where no
            pose), for absolute rings (their static head, docs/calibration.md); else None.
    """

    ring: Ring
    t_ns: npt.NDArray[np.int64]
    counts: FloatArray
    g_b: FloatArray
    pose_valid: BoolArray
    roll_rad: FloatArray
    pitch_rad: FloatArray
    plate_position_m: FloatArray | None
    height_m: FloatArray | None = None


@dataclass(frozen=True)
class SensorCalibration:
    """Slope [counts/Pa], offset [counts] and failed flag of one module."""

    slope_counts_per_pa: float
    offset_counts: float
    failed: bool


@dataclass(frozen=True)
class Corrections:
    """What ``dynamic`` corrects beyond the calibration's slope and offset.

    Attributes:
        clock_offset_s: pressure stamp minus mocap stamp of one instant [s] (0: none).
        clock_source: ``calibration``, ``manifest`` or ``none``.
        widths_pa: hysteresis loop width per (ring, module) [Pa] (absent or 0: none).
        play_weight: b of the play model (H1).
        drift: ``linear`` or ``none`` (processing.drift_correction).
        width_se_pa: the calibration's SE of each width in ``widths_pa`` [Pa].
        width_bound_pa: the calibration's upper bound of each width it did not identify [Pa].
        trial_widths: refit the widths on the trial's own samples and combine them with the
            calibration's (W7, :mod:`pipeline.estimation.trial_width`;
            processing.width_source).
    """

    clock_offset_s: float = 0.0
    clock_source: str = "none"
    widths_pa: dict[tuple[str, int], float] = field(default_factory=dict)
    play_weight: float = hy.PLAY_WEIGHT
    drift: str = "linear"
    width_se_pa: dict[tuple[str, int], float] = field(default_factory=dict)
    width_bound_pa: dict[tuple[str, int], float] = field(default_factory=dict)
    trial_widths: bool = False


@dataclass(frozen=True)
class DynamicResult:
    """Output of :func:`compute_dynamic`.

    Attributes:
        columns: the long table (:data:`COLUMNS`) as numpy columns, ``ring`` and ``failure``
            as :class:`pipeline.io.labels.Labels`; measured values not yet masked (the
            written table has NaN where ``valid`` is false). :attr:`table` reads it.
        window: the quiet window used.
        offsets: one record per ring and module: ``ring``, ``module``, ``offset_pa`` (None
            when there is none), ``n_samples`` in the window.
        failures: intervals ``ring``, ``module``, ``kind``, ``t_start_ns``, ``t_end_ns``,
            ``n_samples`` of every rail / silent / stuck failure.
        warnings: one-line messages for the user.
        window_after: the quiet window after the disturbance, if there is one.
        corrections: the corrections applied.
        widths: one record per ring and module of the hysteresis width applied
            (:func:`width_records`; docs/contracts.md "dynamic" sidecar ``hysteresis_widths``).
    """

    columns: dict[str, npt.NDArray[Any] | Labels]
    window: QuietWindow
    offsets: list[dict[str, Any]]
    failures: list[dict[str, Any]]
    warnings: list[str] = field(default_factory=list)
    window_after: QuietWindow | None = None
    corrections: Corrections = field(default_factory=Corrections)
    widths: list[dict[str, Any]] = field(default_factory=list)
    #: rows written where the table was written in parts and is not held (``columns`` empty)
    n_rows: int | None = None

    @property
    def rows(self) -> int:
        """Rows of the dynamic table."""
        return self.n_rows if self.n_rows is not None else len(self.table)

    @cached_property
    def table(self) -> DynamicTable:
        """The long table as a :class:`pipeline.io.contracts.DynamicTable` (``to_frame()``
        for pandas)."""
        return DynamicTable(Path("dynamic table"), dict(self.columns))


def ring_clock_offset_s(ring: Ring, corr: Corrections) -> float:
    """The clock offset of one ring [s]: its own ``clock_offset_s`` (a ring on its own
    electronics, docs/manifest.md), else the campaign's (:attr:`Corrections.clock_offset_s`)."""
    return corr.clock_offset_s if ring.clock_offset_s is None else ring.clock_offset_s


def staggered_static(
    rd: RingData, offset_s: float, vehicle: Vehicle, span_ns: tuple[int, int] | None = None
) -> FloatArray | None:
    """Static dP (T, K) [Pa] of a ring whose modules are read one after the other
    (``read_stagger_s`` s_k, docs/manifest.md): module k's value stamped t was read at mocap
    time t + s_k - c, so its static part is taken at the attitude there (:func:`shifted` by
    c - s_k). None when the ring declares no stagger (every module at t - c)."""
    ring = rd.ring
    if not any(ring.read_stagger_s):
        return None
    out = np.empty((rd.t_ns.size, ring.n_modules))
    for s_k in sorted(set(ring.read_stagger_s)):
        cols = [k for k, x in enumerate(ring.read_stagger_s) if x == s_k]
        at = shifted(rd, offset_s - s_k, span_ns)
        out[:, cols] = ring_static_reading(at.g_b, at.height_m, ring, vehicle)[:, cols]
    return out


def shifted(rd: RingData, offset_s: float, span_ns: tuple[int, int] | None = None) -> RingData:
    """The ring's attitude moved onto the instants its pressure samples were taken (t - c)
    (``span_ns``: :func:`pipeline.estimation.align.shift_onto_clock`'s, for a stretch)."""
    if offset_s == 0:
        return rd
    g, ok = shift_onto_clock(rd.t_ns, rd.g_b, rd.pose_valid, offset_s * 1e9, span_ns)
    with np.errstate(invalid="ignore"):
        g = g / np.linalg.norm(g, axis=1)[:, None]
    roll, pitch = attitude.roll_pitch(g)
    plate = rd.plate_position_m
    if plate is not None:
        known = np.isfinite(plate)
        p, okp = shift_onto_clock(
            rd.t_ns, np.nan_to_num(plate)[:, None], known, offset_s * 1e9, span_ns
        )
        plate = np.where(okp, p[:, 0], np.nan)
    height = rd.height_m
    if height is not None:
        known = np.isfinite(height)
        hh, okh = shift_onto_clock(
            rd.t_ns, np.nan_to_num(height)[:, None], known, offset_s * 1e9, span_ns
        )
        height = np.where(okh & ok, hh[:, 0], np.nan)
    return RingData(rd.ring, rd.t_ns, rd.counts, g, ok, roll, pitch, plate, height)


def calibration_arrays(
    ring: Ring, cal: dict[tuple[str, int], SensorCalibration], warnings: list[str]
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Slope [counts/Pa] and offset [counts] of each module of a ring (NaN where unusable)
    and whether the calibration fails it (K,); ``warnings`` gets a line per missing module."""
    slope = np.full(ring.n_modules, np.nan)
    offset = np.full(ring.n_modules, np.nan)
    cal_failed = np.zeros(ring.n_modules, dtype=bool)
    for k in range(ring.n_modules):
        s = cal.get((ring.name, k + 1))
        if s is None:
            warnings.append(f"calibration has no entry for {ring.name} module {k + 1}: excluded")
            cal_failed[k] = True
            continue
        ok = np.isfinite(s.slope_counts_per_pa) and s.slope_counts_per_pa != 0
        ok = ok and np.isfinite(s.offset_counts)
        cal_failed[k] = s.failed or not ok
        slope[k] = s.slope_counts_per_pa if ok else np.nan
        offset[k] = s.offset_counts if ok else np.nan
    return slope, offset, cal_failed


def _ring_arrays(
    rd: RingData,
    cal: dict[tuple[str, int], SensorCalibration],
    campaign: Campaign,
    warnings: list[str],
    corr: Corrections,
    static: FloatArray | None = None,
    records: list[dict[str, Any]] | None = None,
) -> tuple[FloatArray, FloatArray, CodeArray, list[dict[str, Any]], FloatArray]:
    """Calibrated, compensated dP, static dP, failure codes (T, K) (:data:`FAILURES`), the
    failure intervals of one ring and the hysteresis removed (T, K) [Pa]. ``static``: the
    static dP when it is not the ring's at its (shifted) attitude (:func:`staggered_static`);
    ``records``: gets the ring's width records (:func:`ring_widths`)."""
    v = campaign.vehicle
    ring = rd.ring
    slope, offset, cal_failed = calibration_arrays(ring, cal, warnings)
    dp = dp_from_counts(rd.counts, slope, offset)
    dp_s = static if static is not None else ring_static_reading(rd.g_b, rd.height_m, ring, v)
    # (absolute modules: the head of their depth, (H1))
    bits = ring.adc_bits if ring.in_counts else None  # no rails in a pressure unit
    det = fl.detect(rd.counts, rd.t_ns, bits, campaign.processing.stuck_window_s)
    codes = np.array(det.codes, dtype=np.int8)
    codes[~rd.pose_valid[:, None] & (codes == fl.OK)] = POSE
    codes[:, cal_failed] = CALIBRATION
    intervals = [
        {
            "ring": ring.name,
            "module": iv.module,
            "kind": iv.kind,
            "t_start_ns": iv.t_start_ns,
            "t_end_ns": iv.t_end_ns,
            "n_samples": iv.n_samples,
        }
        for iv in det.intervals
        if not cal_failed[iv.module - 1]
    ]
    dt_s = float(np.median(np.diff(rd.t_ns))) * 1e-9 if rd.t_ns.size > 1 else 0.005
    smooth = max(1, int(round(COMPENSATION_SMOOTH_S / dt_s)))
    # the play runs on every reading the module gave (a missing pose does not matter)
    bad = (codes != fl.OK) & (codes != POSE)
    widths = ring_widths(rd, dp_s, slope, np.where(bad, np.nan, rd.counts), corr, smooth, records)
    hyst = np.zeros_like(dp)
    if (widths > 0).any():
        feed = np.where(bad, np.nan, dp)
        hyst = hy.compensate_by_column(feed, widths, corr.play_weight, smooth)
        np.subtract(feed, hyst, out=hyst)  # feed - compensated where that is finite, else 0
        del feed
        hyst[~np.isfinite(hyst)] = 0.0
        dp -= hyst
    return dp, dp_s, codes, intervals, hyst


def ring_widths(
    rd: RingData,
    static: FloatArray,
    slope: FloatArray,
    counts: FloatArray,
    corr: Corrections,
    smooth: int,
    records: list[dict[str, Any]] | None = None,
) -> FloatArray:
    """The hysteresis width applied to each module of one ring for this trial (K,) [Pa].

    The calibration's (:attr:`Corrections.widths_pa`), or with
    :attr:`Corrections.trial_widths` those refitted on the trial and combined with them (W7,
    :func:`pipeline.estimation.trial_width.trial_widths`) on the modules with a usable
    slope (``counts``: NaN where unusable). ``records`` gets one record per module:
    ``ring``, ``module``, ``width_pa``, ``width_se_pa``, ``bound_pa`` (None where not
    applicable), ``trial_width_pa``, ``trial_width_se_pa`` (None: not refitted) and
    ``source`` (:data:`pipeline.estimation.trial_width.SOURCES`).
    """
    ring = rd.ring
    keys = [(ring.name, k + 1) for k in range(ring.n_modules)]
    widths = np.array([corr.widths_pa.get(key, 0.0) for key in keys])
    se = np.array([corr.width_se_pa.get(key, np.nan) for key in keys])
    bound = np.array([corr.width_bound_pa.get(key, np.nan) for key in keys])
    trial = np.full(ring.n_modules, np.nan)
    trial_se = np.full(ring.n_modules, np.nan)
    source = ["calibration" if w > 0 else "none" for w in widths]
    use = np.isfinite(slope) & np.isfinite(counts).any(axis=0)
    if corr.trial_widths and use.sum() >= 3:
        from pipeline.estimation.trial_width import trial_widths

        cols = np.flatnonzero(use)
        tw = trial_widths(
            rd.t_ns,
            counts[:, cols],
            static[:, cols],
            np.asarray(ring.gamma, dtype=np.float64)[cols],
            ring.port_separation_rad,
            ring.absolute,
            slope[cols],
            widths[cols],
            se[cols],
            bound[cols],
            smooth,
        )
        widths[cols], se[cols], bound[cols] = tw.width_pa, tw.width_se_pa, tw.bound_pa
        trial[cols], trial_se[cols] = tw.trial_width_pa, tw.trial_width_se_pa
        for i, c in enumerate(cols):
            source[c] = tw.source[i]
    if records is not None:

        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        for k, key in enumerate(keys):
            records.append(
                {
                    "ring": key[0],
                    "module": key[1],
                    "width_pa": float(widths[k]),
                    "width_se_pa": num(se[k]) if widths[k] > 0 else None,
                    "bound_pa": num(bound[k]) if widths[k] <= 0 else None,
                    "trial_width_pa": num(trial[k]),
                    "trial_width_se_pa": num(trial_se[k]),
                    "source": source[k],
                }
            )
    return widths


@dataclass(frozen=True)
class RingPart:
    """One ring's part of the dynamic table as per (sample, module) arrays (T, K), before the
    long layout (:func:`compute_dynamic` and the stage's chunked writer lay them out).

    Attributes:
        index: the ring's place in the manifest (its ``ring`` code in the table).
        data: the ring's samples, attitude moved onto the pressure clock (:func:`shifted`).
        dp, static, offset, dynamic: ``dp_pa``, ``static_dp_pa``, ``offset_pa``,
            ``dynamic_dp_pa`` [Pa] (``offset`` may be a broadcast view).
        valid, codes: ``valid`` and the ``failure`` codes (:data:`FAILURES`).
        hysteresis: ``hysteresis_pa`` [Pa].
    """

    index: int
    data: RingData
    dp: FloatArray
    static: FloatArray
    offset: FloatArray
    dynamic: FloatArray
    valid: BoolArray
    codes: CodeArray
    hysteresis: FloatArray

    def columns(self, names: tuple[str, ...], first: int = 0, end: int | None = None) -> Any:
        """Rows of samples ``first .. end - 1`` in the long layout (:data:`COLUMNS` order,
        ``ring`` and ``failure`` as :class:`Labels`; measured values not yet masked)."""
        rd = self.data
        end = rd.t_ns.size if end is None else end
        n_t, n_k = end - first, rd.ring.n_modules
        out: dict[str, npt.NDArray[Any] | Labels] = {}
        for name, values, per_sample in _ring_values(self):
            if name == "ring":
                out[name] = Labels(np.full(n_t * n_k, self.index, dtype=np.int8), names)
                continue
            part = np.asarray(values)[first:end]
            if per_sample:
                part = np.broadcast_to(part[:, None], (n_t, n_k))
            flat = np.ascontiguousarray(part).reshape(-1)
            out[name] = Labels(flat, FAILURES) if name == "failure" else flat
        return out


def _ring_values(rows: RingPart) -> list[tuple[str, npt.NDArray[Any] | None, bool]]:
    """``(column, values, per sample)`` of one ring in :data:`COLUMNS` order: (T, K) arrays,
    or (T,) ones repeated over the modules (``per sample``); ``ring`` has no values."""
    rd = rows.data
    n_t, n_k = rd.t_ns.size, rd.ring.n_modules
    values: dict[str, tuple[npt.NDArray[Any] | None, bool]] = {
        "t_ns": (rd.t_ns, True),
        "ring": (None, True),
        "module": (np.broadcast_to(np.arange(1, n_k + 1, dtype=np.int64), (n_t, n_k)), False),
        "gamma_rad": (
            np.broadcast_to(np.asarray(rd.ring.gamma, dtype=np.float64), (n_t, n_k)),
            False,
        ),
        "counts": (rd.counts, False),
        "dp_pa": (rows.dp, False),
        "static_dp_pa": (rows.static, False),
        "hysteresis_pa": (rows.hysteresis, False),
        "offset_pa": (rows.offset, False),
        "dynamic_dp_pa": (rows.dynamic, False),
        "valid": (rows.valid, False),
        "failure": (rows.codes, False),
        "gx": (rd.g_b[:, 0], True),
        "gy": (rd.g_b[:, 1], True),
        "gz": (rd.g_b[:, 2], True),
        "roll_rad": (rd.roll_rad, True),
        "pitch_rad": (rd.pitch_rad, True),
    }
    return [(c, *values[c]) for c in COLUMNS]


def _times_and_counts(rd: RingData) -> RingData:
    """``rd`` with only its times and counts: the attitude arrays empty (0 samples)."""
    empty = np.zeros(0)
    return RingData(
        rd.ring, rd.t_ns, rd.counts, np.zeros((0, 3)), np.zeros(0, dtype=bool), empty, empty, None
    )


class DynamicPass:
    """:func:`compute_dynamic` ring by ring: :meth:`rings` yields each ring's
    :class:`RingPart` (the first ring's residual first decides the quiet windows), holding
    one ring's arrays at a time; after it, :meth:`result` gives the trial's records. The
    arithmetic is :func:`compute_dynamic`'s, so both give the same numbers bit for bit.
    With ``release_inputs`` (the caller holds no other reference to ``rings``), a ring whose
    attitude was moved onto the pressure clock keeps in :attr:`inputs` only its times and
    counts (what the trial clock check reads; its attitude arrays empty) once moved.
    """

    def __init__(
        self,
        campaign: Campaign,
        rings: Sequence[RingData],
        calibration: dict[tuple[str, int], SensorCalibration],
        trial: str,
        events: Columns | pd.DataFrame | None = None,
        manifest_window_s: tuple[float, float] | None = None,
        corrections: Corrections | None = None,
        release_inputs: bool = False,
    ) -> None:
        if not rings or rings[0].t_ns.size == 0:
            raise StageError(f"trial {trial!r}: no pressure samples")
        corr = corrections
        if corr is None:
            manifest_off = campaign.processing.clock_offset_s
            corr = Corrections(
                clock_offset_s=manifest_off or 0.0,
                clock_source="none" if manifest_off is None else "manifest",
                drift=campaign.processing.drift_correction,
            )
        self.campaign, self.trial, self.corr = campaign, trial, corr
        self.calibration = calibration
        self.inputs = list(rings)
        self.release_inputs = release_inputs
        self.names = tuple(rd.ring.name for rd in rings)
        self.manifest_window_s = manifest_window_s
        self.events = events
        self._early: list[str] = []  # the calibration's warnings, every ring (first)
        self._late: list[str] = []  # the quiet window's, every ring
        self.width_records: list[dict[str, Any]] = []
        self.offsets: list[dict[str, Any]] = []
        self.intervals: list[dict[str, Any]] = []
        self.window: QuietWindow | None = None
        self.after: QuietWindow | None = None

    def _arrays(
        self, r: int
    ) -> tuple[
        RingData, tuple[FloatArray, FloatArray, CodeArray, list[dict[str, Any]], FloatArray]
    ]:
        rd_in = self.inputs[r]
        c = ring_clock_offset_s(rd_in.ring, self.corr)
        static = staggered_static(rd_in, c, self.campaign.vehicle)
        rd = shifted(rd_in, c)
        if self.release_inputs and rd is not rd_in:
            self.inputs[r] = _times_and_counts(rd_in)
        del rd_in
        arrays = _ring_arrays(
            rd, self.calibration, self.campaign, self._early, self.corr, static,
            self.width_records,
        )  # fmt: skip
        return rd, arrays

    def _windows(
        self, first: RingData, dp0: FloatArray, dps0: FloatArray, codes0: CodeArray
    ) -> None:
        campaign, events = self.campaign, self.events
        t_first = int(min(int(rd.t_ns.min()) for rd in self.inputs if rd.t_ns.size))
        ev = None
        if events is not None and len(events):
            labels = np.array([str(x) for x in events["label"]], dtype=object)
            ev = (np.asarray(events["t_ns"], dtype=np.int64), labels)
        residual0, ok0 = dp0 - dps0, codes0 == fl.OK
        # the data windows before and after the disturbance test the same activity: made once
        activity = RingActivity(first.t_ns, residual0, ok0)
        self.window = find_quiet_window(
            self.trial,
            first.t_ns,
            residual0,
            ok0,
            t_first_ns=t_first,
            min_duration_s=campaign.processing.quiet_min_duration_s,
            manifest_window_s=self.manifest_window_s,
            events=ev,
            plate_position_m=first.plate_position_m,
            activity=activity,
        )
        self.after = find_quiet_window_after(
            first.t_ns,
            residual0,
            ok0,
            before=self.window,
            min_duration_s=campaign.processing.quiet_min_duration_s,
            events=ev,
            plate_position_m=first.plate_position_m,
            activity=activity,
        )

    def rings(self) -> Iterator[RingPart]:
        """Each ring's rows, in manifest order (drop each before asking for the next)."""
        campaign, trial, corr = self.campaign, self.trial, self.corr
        for r in range(len(self.inputs)):
            rd, (dp, dp_s, codes, ivs, hyst) = self._arrays(r)
            if r == 0:
                self._windows(rd, dp, dp_s, codes)
            window = self.window
            assert window is not None
            ring = rd.ring
            residual = dp - dp_s
            valid = (codes == fl.OK) & np.isfinite(residual)
            in_window = window.mask(rd.t_ns)
            inside = in_window[:, None] & valid
            n_in = inside.sum(axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                off = np.where(n_in > 0, np.where(inside, residual, 0.0).sum(axis=0) / n_in, np.nan)
            del inside
            for k in np.flatnonzero(n_in == 0):
                # the failure it had most often in the window (the first in FAILURES on a tie)
                seen = np.bincount(codes[in_window, k], minlength=len(FAILURES))[1:]
                kind = 1 + int(np.argmax(seen)) if seen.any() else fl.SILENT
                codes[codes[:, k] == fl.OK, k] = kind
                if kind != CALIBRATION:
                    self._late.append(
                        f"trial {trial!r}: {ring.name} module {k + 1} has no valid sample in the "
                        f"quiet window ({FAILURES[kind]}): excluded for the whole trial"
                    )
            valid = (codes == fl.OK) & np.isfinite(residual)
            off_t, off_a, drift, n_a = _drifting_offsets(
                rd.t_ns, residual, valid, off, window, self.after, corr
            )
            self.offsets.extend(offset_records(ring, off, n_in, off_a, drift, n_a))
            self.intervals.extend(ivs)
            off_tk = np.broadcast_to(off_t, dp.shape)
            dyn = np.subtract(residual, off_tk, out=residual)  # dP - dP_s - o
            del residual
            if campaign.processing.lowpass_hz is not None:  # docs/dynamic-forces.md "Low-pass"
                from pipeline.physics.lowpass import lowpass

                try:
                    dyn = lowpass(dyn, valid, rd.t_ns, campaign.processing.lowpass_hz)
                except ValueError as err:
                    raise StageError(
                        f"{campaign.manifest_path}: key 'processing.lowpass_hz': {err} "
                        f"(trial {trial!r})"
                    ) from None
            yield RingPart(r, rd, dp, dp_s, off_tk, dyn, valid, codes, hyst)
            del rd, dp, dp_s, codes, hyst, dyn, valid, off_t, off_tk

    def result(
        self, columns: dict[str, npt.NDArray[Any] | Labels], n_rows: int | None = None
    ) -> DynamicResult:
        """The trial's result after :meth:`rings` (``columns``: the table, or {} when it was
        written in parts, ``n_rows`` of them)."""
        assert self.window is not None, "rings() first"
        return DynamicResult(
            columns,
            self.window,
            self.offsets,
            self.intervals,
            self._early + self._late,
            self.after,
            self.corr,
            self.width_records,
            n_rows,
        )


def compute_dynamic(
    campaign: Campaign,
    rings: Sequence[RingData],
    calibration: dict[tuple[str, int], SensorCalibration],
    trial: str,
    events: Columns | pd.DataFrame | None = None,
    manifest_window_s: tuple[float, float] | None = None,
    corrections: Corrections | None = None,
) -> DynamicResult:
    """Dynamic pressure of every ring (module docstring); pure, no files.

    The quiet windows are found on the first ring (rings of one electronics share their times);
    ``manifest_window_s`` counts from the earliest pressure sample of any ring. ``corrections``
    default to none but the manifest's drift setting (and its clock offset, if it states one).
    The computation is :class:`DynamicPass`'s; this lays its rings out as one long table.
    """
    run = DynamicPass(campaign, rings, calibration, trial, events, manifest_window_s, corrections)
    table = _LongTable(rings)
    for rows in run.rings():
        table.fill(rows)
        del rows
    return run.result(table.columns)


def offset_records(
    ring: Ring,
    off: FloatArray,
    n_in: npt.NDArray[Any],
    off_a: FloatArray,
    drift: FloatArray,
    n_a: npt.NDArray[Any],
) -> list[dict[str, Any]]:
    """The sidecar's ``offsets`` records of one ring's modules (:class:`DynamicResult`)."""
    return [
        {
            "ring": ring.name,
            "module": m + 1,
            "offset_pa": float(off[m]) if np.isfinite(off[m]) else None,
            "n_samples": int(n_in[m]),
            "offset_after_pa": float(off_a[m]) if np.isfinite(off_a[m]) else None,
            "n_samples_after": int(n_a[m]),
            "drift_pa": float(drift[m]) if np.isfinite(drift[m]) else None,
        }
        for m in range(ring.n_modules)
    ]


def offset_line(
    t_ns: npt.NDArray[np.int64],
    off: FloatArray,
    drift: FloatArray,
    before: QuietWindow,
    after: QuietWindow | None,
    corr: Corrections,
) -> FloatArray:
    """The offset at each sample (T, K) [Pa], or (K,) where it is constant: with ``linear``
    drift correction and a window after, the line through (mid-time, mean) of both windows
    (``drift``: o_after - o_before), extended over the whole trial; otherwise o_before."""
    if after is None or corr.drift != "linear":
        return off
    t_b = 0.5 * (before.t_start_ns + before.t_end_ns)
    t_a = 0.5 * (after.t_start_ns + after.t_end_ns)
    frac = (t_ns.astype(np.float64) - t_b) / (t_a - t_b)
    rate = np.where(np.isfinite(drift), drift, 0.0)
    out: FloatArray = off[None, :] + frac[:, None] * rate[None, :]
    return out


def _drifting_offsets(
    t_ns: npt.NDArray[np.int64],
    residual: FloatArray,
    valid: BoolArray,
    off: FloatArray,
    before: QuietWindow,
    after: QuietWindow | None,
    corr: Corrections,
) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.int64]]:
    """Offsets per sample (T, K) [Pa], the window-after means (K,), the drift (K,) [Pa] and
    the window-after's valid samples per module (K,) (0 without one).

    drift_k = o_after,k - o_before,k; with ``linear`` drift correction the offset is the line
    through (mid-time, mean) of both windows, extended over the whole trial; otherwise o_before.
    """
    n_k = residual.shape[1]
    nan = np.full(n_k, np.nan)
    if after is None:
        return np.broadcast_to(off, residual.shape), nan, nan, np.zeros(n_k, np.int64)
    inside = after.mask(t_ns)[:, None] & valid
    n_in = inside.sum(axis=0).astype(np.int64)
    with np.errstate(invalid="ignore", divide="ignore"):
        off_a = np.where(n_in > 0, np.where(inside, residual, 0.0).sum(axis=0) / n_in, np.nan)
    drift = off_a - off
    line = offset_line(t_ns, off, drift, before, after, corr)
    return np.broadcast_to(line, residual.shape), off_a, drift, n_in


class _LongTable:
    """The long table of :data:`COLUMNS` over all rings, filled ring by ring: each ring's rows
    sample-major, module-minor, the rings in order (docs/contracts.md "dynamic")."""

    def __init__(self, rings: Sequence[RingData]) -> None:
        sizes = [rd.t_ns.size * rd.ring.n_modules for rd in rings]
        self.starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.rings = list(rings)
        n = int(self.starts[-1])
        self.ring_codes = np.repeat(np.arange(len(rings), dtype=np.int8), sizes)
        self.failure_codes = np.zeros(n, dtype=np.int8)
        self.data: dict[str, npt.NDArray[Any]] = {"valid": np.empty(n, dtype=bool)}
        # the 8-byte columns as rows of one allocation: numpy asks the kernel for huge pages
        # for it, and a fresh child then takes a few page faults instead of one per 4 KiB
        wide = [c for c in COLUMNS if c not in ("ring", "failure", "valid")]
        block = np.empty((len(wide), n))
        for i, c in enumerate(wide):
            self.data[c] = block[i].view(np.int64) if c in ("t_ns", "module") else block[i]

    def fill(self, rows: RingPart) -> None:
        """One ring's rows (:meth:`RingPart.columns`' values, written in place)."""
        r = rows.index
        n_t, n_k = rows.data.t_ns.size, rows.data.ring.n_modules
        s0, s1 = int(self.starts[r]), int(self.starts[r + 1])
        for name, values, per_sample in _ring_values(rows):
            if values is None:  # ring: made in __init__
                continue
            dest = (self.failure_codes if name == "failure" else self.data[name])[s0:s1]
            dest.reshape(n_t, n_k)[:] = values[:, None] if per_sample else values

    @property
    def columns(self) -> dict[str, npt.NDArray[Any] | Labels]:
        """The table in :data:`COLUMNS` order."""
        names = tuple(rd.ring.name for rd in self.rings)
        out: dict[str, npt.NDArray[Any] | Labels] = {}
        for c in COLUMNS:
            if c == "ring":
                out[c] = Labels(self.ring_codes, names)
            elif c == "failure":
                out[c] = Labels(self.failure_codes, FAILURES)
            else:
                out[c] = self.data[c]
        return out
