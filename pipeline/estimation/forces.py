"""Ring and vehicle forces from one trial's dynamic pressures, as arrays: the batch Fourier fit
(S(23)) of every ring, its force and the vehicle's (docs/dynamic-forces.md).

The method and the time base are described in :mod:`pipeline.stages.forces`, which reads the
dynamic table, calls :func:`compute_forces` and writes the forces table; the streaming form is
:mod:`pipeline.online`. Pure: no files.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from pipeline.config import Campaign, Ring
from pipeline.errors import StageError
from pipeline.estimation.ring_fit import ring_fit
from pipeline.io.contracts import Columns, DynamicTable
from pipeline.physics.forces import buoyancy_force, ring_force
from pipeline.physics.fourier import BatchFit
from pipeline.physics.resample import brackets, chord

if TYPE_CHECKING:  # ring_pressures also takes a DataFrame (tests)
    import pandas as pd

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class RingPressures:
    """One ring's dynamic pressures as arrays.

    Attributes:
        t_ns: sample times, shape (T,) [ns].
        dynamic_dp_pa: shape (T, K) [Pa].
        valid: shape (T, K).
        g_b: gravity direction in the body frame, shape (T, 3) [-].
        roll_rad: shape (T,) [rad].
        pitch_rad: shape (T,) [rad].
    """

    t_ns: IntArray
    dynamic_dp_pa: FloatArray
    valid: BoolArray
    g_b: FloatArray
    roll_rad: FloatArray
    pitch_rad: FloatArray


@dataclass(frozen=True)
class ForcesResult:
    """Output of :func:`compute_forces`: the forces table (numpy columns, ``to_frame()`` for
    pandas), one-line warnings and, per ring in manifest order, its fit at its own samples
    and its :func:`align_to` the first ring's times (which the standard errors and the
    model-violation monitor use, :mod:`pipeline.estimation.uncertainty`)."""

    table: Columns
    warnings: list[str] = field(default_factory=list)
    fits: tuple[BatchFit, ...] = ()
    alignment: tuple[tuple[IntArray, BoolArray], ...] = ()
    #: per ring, the reference samples its force is NaN at, by cause (:data:`NAN_CAUSES`)
    nan_spans: tuple[dict[str, BoolArray], ...] = ()
    #: rows written where the table was written in parts and is not held (``table`` empty)
    n_rows: int | None = None

    @property
    def rows(self) -> int:
        """Rows of the forces table."""
        return self.n_rows if self.n_rows is not None else len(self.table)


#: Why a ring force is NaN at a reference sample, in the order the warnings give them: no
#: valid pose, fewer than ``processing.min_modules`` valid modules, no ring sample within one
#: period of the reference time.
NAN_CAUSES = ("pose", "modules", "period")


def ring_pressures(
    table: DynamicTable | pd.DataFrame, ring: Ring, source: str = "dynamic table"
) -> RingPressures:
    """One ring's rows of a dynamic table (docs/contracts.md "dynamic") as arrays."""
    if not isinstance(table, DynamicTable):
        table = DynamicTable.from_frame(table, source)
    times, ti, mod = table.ring_index(ring.name)
    if ti.size == 0:
        raise StageError(f"{source}: no rows for ring {ring.name!r}")
    k = ring.n_modules
    if mod.min() < 0 or mod.max() >= k:
        raise StageError(f"{source}: ring {ring.name!r} has modules outside 1..{k}")
    if ti.size != times.size * k:
        raise StageError(
            f"{source}: ring {ring.name!r} has {ti.size} rows, expected "
            f"{times.size} samples x {k} modules"
        )
    dp = table.matrix(ring.name, k, "dynamic_dp_pa")
    valid = table.matrix(ring.name, k, "valid", fill=0.0) == 1.0
    g = np.column_stack([table.samples(ring.name, c) for c in ("gx", "gy", "gz")])
    roll = table.samples(ring.name, "roll_rad")
    pitch = table.samples(ring.name, "pitch_rad")
    return RingPressures(times, dp, valid, g, roll, pitch)


def _period(t_ref: IntArray, period_ns: float | None) -> float:
    """The reference period [ns]: ``period_ns`` when given (a part of a trial passes its
    trial's), else the median spacing of ``t_ref``."""
    if period_ns is not None:
        return period_ns
    return float(np.median(np.diff(t_ref))) if t_ref.size > 1 else float("inf")


def align_to(
    t_ref: IntArray, t: IntArray, period_ns: float | None = None
) -> tuple[IntArray, BoolArray]:
    """Index of the nearest sample of ``t`` for each ``t_ref``, and whether it lies within one
    sample period (median spacing of ``t_ref``, or ``period_ns``) [ns]."""
    if t.size == 0:
        return np.zeros(t_ref.size, np.int64), np.zeros(t_ref.size, bool)
    if np.array_equal(t_ref, t):
        return np.arange(t.size, dtype=np.int64), np.ones(t.size, bool)
    period = _period(t_ref, period_ns)
    j = np.clip(np.searchsorted(t, t_ref), 1, max(t.size - 1, 1))
    lo = np.clip(j - 1, 0, t.size - 1)
    hi = np.clip(j, 0, t.size - 1)
    nearest = np.where(np.abs(t[hi] - t_ref) < np.abs(t[lo] - t_ref), hi, lo).astype(np.int64)
    ok = np.abs(t[nearest] - t_ref) <= period
    return nearest, ok


def onto_reference(
    values: FloatArray,
    t_ref: IntArray,
    t: IntArray,
    nearest: IntArray,
    ok: BoolArray,
    period_ns: float | None = None,
) -> FloatArray:
    """A ring's ``values`` (at its times ``t``) at the reference times: on the chord (I1) of
    :mod:`pipeline.physics.resample` where the reference time lies between two of its samples
    at most two reference periods apart with both values finite, else at the ``nearest``
    sample where ``ok`` (:func:`align_to`), else NaN (``period_ns``: as :func:`align_to`)."""
    near = np.where(ok, values[nearest], np.nan)
    if np.array_equal(t_ref, t):
        return np.asarray(near, dtype=np.float64)
    period = _period(t_ref, period_ns)
    line, use = chord(values, brackets(t_ref, t, 2.0 * period))
    return np.asarray(np.where(use, line, near), dtype=np.float64)


@dataclass
class NanSpan:
    """Where one ring's force is NaN for one cause, over (parts of) a trial: how many of how
    many reference samples, and the first and last such sample time [ns] (additive: a trial
    read in parts adds each part's)."""

    n_bad: int = 0
    n_total: int = 0
    first_ns: int | None = None
    last_ns: int | None = None

    def add(self, t_ns: IntArray, bad: BoolArray) -> None:
        """Add reference samples ``t_ns`` (in time order) with their NaN mask."""
        idx = np.flatnonzero(bad)
        self.n_total += int(bad.size)
        if idx.size:
            self.n_bad += int(idx.size)
            if self.first_ns is None:
                self.first_ns = int(t_ns[idx[0]])
            self.last_ns = int(t_ns[idx[-1]])

    def text(self, t0_ns: int) -> str:
        """The warning's span (times from the trial's first reference sample ``t0_ns``)."""
        first = (int(self.first_ns or 0) - t0_ns) * 1e-9
        last = (int(self.last_ns or 0) - t0_ns) * 1e-9
        return (
            f"{self.n_bad} of {self.n_total} samples (first at t = {first:.3f} s, last at "
            f"{last:.3f} s from the first sample)"
        )


def nan_warnings(
    campaign: Campaign, spans: Sequence[dict[str, NanSpan]], t0_ns: int, trial: str = ""
) -> list[str]:
    """The warnings of the rings' NaN forces (one per ring and cause with any), in ring and
    :data:`NAN_CAUSES` order; ``t0_ns`` the trial's first reference sample."""
    label = f"trial {trial!r}: " if trial else ""
    proc = campaign.processing
    why = {
        "pose": "no valid pose in {}: ring force NaN there",
        "modules": f"fewer than {proc.min_modules} valid modules in {{}}: ring force NaN there",
        "period": "no sample within one period of the first ring's times in {}: ring force "
        "NaN there",
    }
    out = []
    for ring, by_cause in zip(campaign.vehicle.rings, spans, strict=True):
        for cause in NAN_CAUSES:
            span = by_cause[cause]
            if span.n_bad:
                out.append(f"{label}{ring.name}: " + why[cause].format(span.text(t0_ns)))
    return out


def compute_forces(
    campaign: Campaign,
    rings: Sequence[RingPressures],
    trial: str = "",
    period_ns: float | None = None,
) -> ForcesResult:
    """Forces of every ring and of the vehicle on the first ring's time base (module docstring).

    Args:
        campaign: the campaign (geometry and ``processing`` settings).
        rings: dynamic pressures of each ring, in manifest order.
        trial: trial name for the warnings.
        period_ns: the reference period [ns] where ``rings`` are a part of a trial (the whole
            trial's, :class:`pipeline.estimation.trial_context.TrialContext`); None: the
            median spacing of the first ring's times.
    """
    v = campaign.vehicle
    proc = campaign.processing
    t_ref = rings[0].t_ns
    n = t_ref.size
    cols: dict[str, npt.NDArray[np.generic]] = {"t_ns": t_ref}
    fy_total = np.zeros(n)
    fz_total = np.zeros(n)
    fits: list[BatchFit] = []
    nan_spans: list[dict[str, BoolArray]] = []
    alignment: list[tuple[IntArray, BoolArray]] = []
    for ring, rp in zip(v.rings, rings, strict=True):
        fit = ring_fit(ring, proc, rp.dynamic_dp_pa, rp.valid)  # S(23), per validity pattern
        fits.append(fit)
        fy, fz = ring_force(fit.coefficients, ring.radius_m, ring.segment_length_m)
        idx, ok = align_to(t_ref, rp.t_ns, period_ns)
        alignment.append((idx, ok))
        fy_r = onto_reference(fy, t_ref, rp.t_ns, idx, ok, period_ns)
        fz_r = onto_reference(fz, t_ref, rp.t_ns, idx, ok, period_ns)
        zero = np.zeros(n, np.int64)
        cols[f"{ring.name}_fy_n"] = fy_r
        cols[f"{ring.name}_fz_n"] = fz_r
        cols[f"{ring.name}_rank"] = np.where(ok, fit.rank[idx], zero)
        cols[f"{ring.name}_n_modes"] = np.where(ok, fit.n_modes[idx], zero)
        cols[f"{ring.name}_n_valid"] = np.where(ok, fit.n_valid[idx], zero)
        few = ok & (fit.n_valid[idx] < proc.min_modules)
        no_pose = ~np.asarray(np.isfinite(rp.g_b).all(axis=1), dtype=bool)[idx]
        nan_spans.append({"pose": few & no_pose, "modules": few & ~no_pose, "period": ~ok})
        fy_total = fy_total + fy_r
        fz_total = fz_total + fz_r
    cols["fy_n"] = fy_total
    cols["fz_n"] = fz_total
    f_s = buoyancy_force(rings[0].g_b, v.fluid_density_kg_m3, v.gravity_m_s2, v.volume_m3)
    cols["static_fy_n"] = f_s[:, 1]
    cols["static_fz_n"] = f_s[:, 2]
    cols["roll_rad"] = rings[0].roll_rad
    cols["pitch_rad"] = rings[0].pitch_rad
    table = Columns(Path("forces table"), dict(cols))
    spans = []
    for masks in nan_spans:
        by_cause = {c: NanSpan() for c in NAN_CAUSES}
        for c in NAN_CAUSES:
            by_cause[c].add(t_ref, masks[c])
        spans.append(by_cause)
    warnings = nan_warnings(campaign, spans, int(t_ref[0]), trial) if n else []
    return ForcesResult(table, warnings, tuple(fits), tuple(alignment), tuple(nan_spans))
