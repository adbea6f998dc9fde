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

In bounded memory: a dynamic table longer than :data:`pipeline.io.dynamic_chunks.WHOLE_SAMPLES`
reference samples (in the layout ``dynamic`` writes) is worked through in chunks of
:data:`pipeline.io.dynamic_chunks.CHUNK_SAMPLES` (:mod:`pipeline.io.dynamic_chunks`).
A first pass reads only ``t_ns``, ``ring``, ``module``, ``valid`` and ``dynamic_dp_pa`` and
takes what the whole trial decides (:class:`pipeline.estimation.trial_context.TrialContext`:
the reference period, each ring's sample spacing and most frequent mode count; where the quiet
window lies). Each chunk is then computed with :data:`MARGIN_S` of samples either side (the
longest reach of a non-local step: the model-error moving mean's half window, 1 s, plus the
force-rate fits) and with the quiet window's samples of every ring added (the quiet-window
statistics are then the trial's), and only its own samples are written (one row group each,
:class:`pipeline.io.parquet.ColumnsWriter`, renamed into place at the end). The budget, the
monitor, the trial summary and the NaN warnings are summed over the chunks. The forces and
their integer columns equal the whole-trial computation exactly; the standard errors and the
sidecar's sums differ by the order of floating-point additions (relative 1e-9 at most,
``tests/stages/test_forces_chunked.py``; docs/dynamic-forces.md "Long trials").

Accuracy is measured with :func:`pipeline.metrics.nrmse`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from pipeline import layout
from pipeline.config import Campaign, load_campaign
from pipeline.estimation.forces import (
    NAN_CAUSES,
    ForcesResult,
    NanSpan,
    RingPressures,
    compute_forces,
    nan_warnings,
    ring_pressures,
)
from pipeline.estimation.ring_fit import fitted_modes, ring_fit
from pipeline.estimation.trial_context import TrialContext
from pipeline.io.atomic import atomic_path, write_json
from pipeline.io.contracts import DYNAMIC_COLUMNS, Columns, DynamicTable, read_dynamic
from pipeline.io.dynamic_chunks import (
    CHUNK_SAMPLES,
    WHOLE_SAMPLES,
    RingScan,
    SampleReader,
    exact_medians,
    read_samples,
    scan,
)
from pipeline.io.labels import Labels
from pipeline.io.parquet import ColumnsWriter, write_columns
from pipeline.physics.model_error import WINDOW_S

if TYPE_CHECKING:
    from pipeline.estimation.uncertainty import UncertaintyResult

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

#: Samples of context either side of a chunk [s]: the longest reach of a non-local step of the
#: forces computation is the model-error moving mean (U6), centred over
#: :data:`pipeline.physics.model_error.WINDOW_S` (half of it each side), then the force-rate
#: fits of the alignment term (0.1 s, twice) and the chord (two periods): 2 s covers them.
MARGIN_S = WINDOW_S


#: Samples read beyond each end of the quiet window (:func:`_chunked`): the nearest sample
#: and the chord of another ring reach at most two reference periods, i.e. two of its samples
#: at a like rate, from a reference time.
QUIET_PAD = 4


def sidecar_path(output: Path) -> Path:
    """The forces table's sidecar (:func:`pipeline.layout.forces_sidecar`)."""
    return layout.forces_sidecar(Path(output))


def run_forces(
    dynamic_path: str | Path,
    campaign_path: str | Path,
    output: str | Path,
    calibration_path: str | Path | None = None,
    chunk_samples: int = CHUNK_SAMPLES,
    whole_samples: int = WHOLE_SAMPLES,
) -> ForcesResult:
    """The ``forces`` stage: dynamic table in, forces table and its sidecar written atomically.

    Args:
        dynamic_path: ``PROCESSED/dynamic/<trial>.parquet`` (its ``<trial>.offsets.json``
            gives the quiet window for the noise estimate).
        campaign_path: the campaign manifest, or the raw folder holding it.
        output: ``PROCESSED/forces/<trial>.parquet``; the sidecar ``<trial>.forces.json``.
        calibration_path: the trial's calibration JSON, for the slope and latency standard
            errors (left out of the force standard errors when None).
        chunk_samples: reference samples per chunk of a longer trial (module docstring).
        whole_samples: the longest trial computed whole [reference samples].
    """
    from pipeline.io.sidecars import (
        disturbed_window,
        read_after_window,
        read_applied_clock_offset,
        read_calibration_errors,
        read_quiet_window,
    )

    dynamic_path = Path(dynamic_path)
    output = Path(output)
    campaign = load_campaign(campaign_path, check_logs=False)
    cal = read_calibration_errors(calibration_path) if calibration_path is not None else None
    side = layout.dynamic_sidecar(dynamic_path)
    inputs = _Inputs(
        campaign,
        dynamic_path,
        cal,
        read_quiet_window(side),
        read_applied_clock_offset(side),
        disturbed_window(side),
        read_after_window(side),
    )
    scans = None
    k_total = sum(r.n_modules for r in campaign.vehicle.rings)
    if _n_rows(dynamic_path) > max(whole_samples, 0) * k_total and _has_columns(
        dynamic_path, DYNAMIC_COLUMNS
    ):  # (a table lacking a column is read whole, which names what is missing)
        rings = [(r.name, r.n_modules) for r in campaign.vehicle.rings]
        scans = scan(dynamic_path, rings, inputs.quiet)
    if scans is None:
        result, record = _whole(inputs, output)
    else:
        result, record = _chunked(inputs, scans, output, max(chunk_samples, 1))
    write_json(
        sidecar_path(output),
        {
            "trial": dynamic_path.stem,
            "uncertainty_sources": {
                "quiet_window": inputs.quiet is not None,
                "calibration": cal is not None,
                "latency": bool(cal and cal.has_latency),
                "latency_se_s": cal.latency_se_s if cal else 0.0,
                "latency_rms_error_s": cal.latency_rms_error_s(inputs.applied) if cal else 0.0,
            },
            **record,
            "warnings": result.warnings,
        },
    )
    return result


class _Inputs:
    """What every path of :func:`run_forces` reads besides the table."""

    def __init__(
        self,
        campaign: Campaign,
        path: Path,
        cal: Any,
        quiet: tuple[int, int] | None,
        applied: float | None,
        window: tuple[int, int] | None,
        after: Any = None,
    ) -> None:
        self.campaign, self.path, self.cal = campaign, path, cal
        self.quiet, self.applied, self.window = quiet, applied, window
        self.after = after  # the quiet window after (AfterWindow | None)


def _n_rows(path: Path) -> int:
    """Rows of a Parquet file from its footer (0 when it cannot be read: the whole-table
    path then reports the problem)."""
    import pyarrow.parquet as pq

    try:
        return int(pq.ParquetFile(path).metadata.num_rows)
    except Exception:  # a missing or damaged file: read_dynamic names it
        return 0


def _estimate(
    inputs: _Inputs,
    table: DynamicTable,
    rings: Sequence[RingPressures],
    context: TrialContext | None = None,
) -> tuple[ForcesResult, UncertaintyResult]:
    """The forces of ``rings`` (read from ``table``) and their uncertainty: the whole trial,
    or one chunk with the whole trial's ``context``
    (:class:`pipeline.estimation.trial_context.TrialContext`)."""
    from pipeline.estimation.uncertainty import force_uncertainty

    path = inputs.path
    period = None if context is None else context.period_ns
    result = compute_forces(inputs.campaign, rings, path.stem, period)
    unc = force_uncertainty(
        inputs.campaign,
        table,
        [rp.t_ns for rp in rings],
        list(result.alignment),
        inputs.quiet,
        inputs.cal,
        path.stem,
        inputs.applied,
        result.fits,
        context=context,
        after=inputs.after,
    )
    return result, unc


def _whole(inputs: _Inputs, output: Path) -> tuple[ForcesResult, dict[str, Any]]:
    """The trial computed whole (a table of at most one chunk, or not in ``dynamic``'s
    layout): the table and the sidecar's records."""
    from pipeline.estimation.uncertainty import trial_summary

    campaign, path = inputs.campaign, inputs.path
    table = read_dynamic(path, optional=("hysteresis_pa",))
    rings = [ring_pressures(table, r, str(path)) for r in campaign.vehicle.rings]
    result, unc = _estimate(inputs, table, rings)
    forces_table = Columns(output, {**result.table.data, **unc.columns})
    summary: dict[str, Any] = {}
    if inputs.window is not None and "fy" in unc.vehicle_variance:
        t_ref = np.asarray(forces_table.data["t_ns"], dtype=np.int64)
        fy = np.asarray(forces_table.data["fy_n"], dtype=np.float64)
        summary = {
            "fy": trial_summary(
                t_ref, fy, unc.vehicle_variance["fy"], inputs.window, unc.vehicle_weights.get("fy")
            )
        }
    with atomic_path(output) as tmp:
        write_columns(forces_table.data, tmp)
    record = {
        "error_budget": unc.budget,
        "model_violation": unc.monitor,
        "model_error": unc.model_error,
        "trial_summary": summary,
    }
    return ForcesResult(forces_table, [*result.warnings, *unc.warnings]), record


def trial_context(campaign: Campaign, scans: Sequence[RingScan]) -> TrialContext:
    """The trial-wide values of a scanned table (:class:`TrialContext`): the first ring's
    median spacing, each ring's, and each ring's most frequent mode count over its samples
    (from its validity patterns: the mode count of a sample depends on its pattern alone).
    The scans' medians must have been filled (:func:`pipeline.io.dynamic_chunks.exact_medians`)."""
    from pipeline.physics.uncertainty import stamp_jitter_s

    n_fit = []
    for ring, rs in zip(campaign.vehicle.rings, scans, strict=True):
        masks, counts = rs.pattern_masks()
        fit = ring_fit(ring, campaign.processing, np.zeros(masks.shape), masks)
        n_fit.append(fitted_modes(fit, counts))
    dt = tuple(rs.period_s if rs.n_samples > 1 else 1.0 for rs in scans)
    jitter = tuple(stamp_jitter_s(rs.spacing_bins) for rs in scans)  # U9, the whole trial's
    return TrialContext(scans[0].period_ns, dt, tuple(n_fit), jitter)


def _chunked(
    inputs: _Inputs, scans: Sequence[RingScan], output: Path, chunk: int
) -> tuple[ForcesResult, dict[str, Any]]:
    """The trial in chunks of ``chunk`` reference samples (module docstring)."""
    from pipeline.estimation.uncertainty import (
        add_to_summary,
        budget_terms,
        monitor_records,
        monitor_sums,
        summary_record,
    )
    from pipeline.physics.trial_summary import SummarySums

    campaign, path = inputs.campaign, inputs.path
    rings = campaign.vehicle.rings
    exact_medians(path, scans)
    context = trial_context(campaign, scans)
    columns = list(DYNAMIC_COLUMNS)
    if _has_columns(path, ["hysteresis_pa"]):
        columns.append("hysteresis_pa")
    columns.remove("ring")
    readers = [SampleReader(path, rs, columns) for rs in scans]
    # the quiet window's samples and QUIET_PAD more either side: a reference sample inside
    # it then finds the same nearest sample and chord of every other ring as in the whole
    # trial (the noise covariance takes the readings there)
    for rs in scans:
        if rs.quiet[1] > rs.quiet[0]:
            rs.quiet = (max(0, rs.quiet[0] - QUIET_PAD), min(rs.n_samples, rs.quiet[1] + QUIET_PAD))
    quiet_rows = [read_samples(path, rs, columns, *rs.quiet) for rs in scans]
    n_ref = scans[0].n_samples
    margin = int(math.ceil(MARGIN_S * 1e9 / context.period_ns)) if n_ref > 1 else 0
    pad_ns = 2.0 * context.period_ns if n_ref > 1 else 0.0
    budget: dict[str, dict[str, list[float]]] = {}
    monitor = [np.zeros((4, r.n_modules)) for r in rings]
    spans = [{c: NanSpan() for c in NAN_CAUSES} for _ in rings]
    sums = SummarySums()
    warnings: list[str] = []
    model_error: dict[str, dict[str, Any]] = {}
    sources: dict[str, str] = {}
    t0_ref = scans[0].t_first_ns
    with atomic_path(output) as tmp:
        writer = ColumnsWriter(tmp)
        for i0 in range(0, n_ref, chunk):
            i1 = min(i0 + chunk, n_ref)
            c0, c1 = max(0, i0 - margin), min(n_ref, i1 + margin)
            ref = readers[0]
            ref.upto(sample=min(n_ref, max(c1, i1 + 1)))  # and the next chunk's first
            t_held, base = ref.times(), ref.first
            lo, hi = int(t_held[c0 - base]), int(t_held[c1 - 1 - base])
            own = (
                int(t_held[i0 - base]) if i0 else None,
                int(t_held[i1 - base]) if i1 < n_ref else None,
            )
            ranges = [(c0, c1)]
            for rd in readers[1:]:
                rd.upto(t_ns=int(hi + pad_ns))
                t_r = rd.times()
                a = rd.first + int(np.searchsorted(t_r, lo - pad_ns, side="left"))
                b = rd.first + int(np.searchsorted(t_r, hi + pad_ns, side="right"))
                ranges.append((a, b))
            table = _chunk_table(path, rings, readers, quiet_rows, scans, ranges)
            parts = [ring_pressures(table, r, str(path)) for r in rings]
            result, unc = _estimate(inputs, table, parts, context)
            t_ref = parts[0].t_ns
            keep = _owned(t_ref, own)
            cols = {**result.table.data, **unc.columns}
            writer.write({k: np.asarray(v)[keep] for k, v in cols.items()})
            t_keep = t_ref[keep]
            for by_cause, masks in zip(spans, result.nan_spans, strict=True):
                for c in NAN_CAUSES:
                    by_cause[c].add(t_keep, masks[c][keep])
            for key, var in unc.variances.items():
                acc = budget.setdefault(key, {})
                for term, v in budget_terms(var).items():
                    tot = acc.setdefault(term, [0.0, 0.0, float(v is not None)])
                    if v is not None:
                        se = np.sqrt(v[keep])
                        se = se[np.isfinite(se)]
                        tot[0] += float(np.sum(se * se))
                        tot[1] += se.size
            for r, (ring, rp) in enumerate(zip(rings, parts, strict=True)):
                mine = _owned(rp.t_ns, own)
                resid = unc.residuals.get(ring.name)
                if resid is not None and inputs.quiet is not None:
                    inq = (rp.t_ns >= inputs.quiet[0]) & (rp.t_ns <= inputs.quiet[1])
                    monitor[r] += monitor_sums(resid[mine], inq[mine])
            if inputs.window is not None and "fy" in unc.vehicle_variance:
                var = unc.vehicle_variance["fy"]
                add_to_summary(
                    sums,
                    t_ref,
                    np.asarray(cols["fy_n"], dtype=np.float64),
                    var,
                    inputs.window,
                    unc.vehicle_weights.get("fy"),
                    keep,
                )
            for w in unc.warnings:
                if w not in warnings:
                    warnings.append(w)
            for name, rec in unc.model_error.items():
                model_error.setdefault(name, rec)
                sources.setdefault(name, rec["source"])
            if i1 >= n_ref:
                break
            t_next = int(t_held[max(i1 - margin, 0) - base]) - pad_ns  # next chunk's earliest
            ref.drop(i1 - margin)
            for rd in readers[1:]:
                rd.drop(rd.first + int(np.searchsorted(rd.times(), t_next, side="left")))
        writer.close()
    record: dict[str, Any] = {
        "error_budget": {
            key: {
                term: (math.sqrt(t[0] / t[1]) if t[1] else None) if t[2] else 0.0
                for term, t in acc.items()
            }
            for key, acc in budget.items()
        },
        "model_violation": [
            rec
            for r, ring in enumerate(rings)
            if inputs.quiet is not None
            for rec in monitor_records(ring, monitor[r], sources.get(ring.name, "prior"))
        ],
        "model_error": model_error,
        "trial_summary": {"fy": summary_record(sums, inputs.window)}
        if inputs.window is not None and budget
        else {},
    }
    all_warnings = [*nan_warnings(campaign, spans, t0_ref, path.stem), *warnings]
    empty = Columns(output, {})
    return ForcesResult(empty, all_warnings, n_rows=writer.rows), record


def _has_columns(path: Path, names: Sequence[str]) -> bool:
    """Whether a Parquet file has every column of ``names`` (False when unreadable)."""
    import pyarrow.parquet as pq

    try:
        have = set(pq.ParquetFile(path).schema_arrow.names)
    except Exception:  # a damaged file: read_dynamic names it
        return False
    return set(names) <= have


def _owned(t_ns: IntArray, own: tuple[int | None, int | None]) -> BoolArray:
    """The samples a chunk owns: from its first reference time (none before the first chunk)
    to before the next chunk's (none after the last)."""
    keep = np.ones(t_ns.size, dtype=bool)
    if own[0] is not None:
        keep &= t_ns >= own[0]
    if own[1] is not None:
        keep &= t_ns < own[1]
    return keep


def _chunk_table(
    path: Path,
    rings: Sequence[Any],
    readers: Sequence[SampleReader],
    quiet_rows: Sequence[dict[str, npt.NDArray[Any]]],
    scans: Sequence[RingScan],
    ranges: Sequence[tuple[int, int]],
) -> DynamicTable:
    """The dynamic table of one chunk: per ring its samples ``ranges[r]`` (held by its
    reader) and its quiet-window samples, in time order, in ``dynamic``'s layout."""
    parts: list[dict[str, npt.NDArray[Any]]] = []
    codes: list[IntArray] = []
    for r, (rd, rs, (a, b)) in enumerate(zip(readers, scans, ranges, strict=True)):
        q0, q1 = rs.quiet
        k = rs.n_modules
        if q1 <= q0:
            spans = [(a, b)]
        elif q1 < a or q0 > b:  # the quiet window apart from the chunk
            spans = sorted([(a, b), (q0, q1)])
        else:  # overlapping or touching: one range
            spans = [(min(a, q0), max(b, q1))]
        for s0, s1 in spans:
            # what the reader holds from it, and the quiet samples before and after that
            h0, h1 = min(max(s0, rd.first), s1), max(min(s1, rd.end), s0)
            h0, h1 = (h0, h1) if h1 > h0 else (s1, s1)
            for p0, p1, held in ((s0, h0, False), (h0, h1, True), (h1, s1, False)):
                if p1 <= p0:
                    continue
                if held:
                    sub = rd.rows(p0, p1)
                else:
                    if p0 < q0 or p1 > q1:
                        raise AssertionError("a chunk's samples neither held nor quiet")
                    src = quiet_rows[r]
                    sub = {c: v[(p0 - q0) * k : (p1 - q0) * k] for c, v in src.items()}
                parts.append(sub)
                codes.append(np.full(sub["t_ns"].size, r, dtype=np.int64))
    data: dict[str, Any] = {
        c: np.concatenate([p[c] for p in parts]) for c in parts[0] if c != "ring"
    }
    data["ring"] = Labels(np.concatenate(codes), tuple(ring.name for ring in rings))
    return DynamicTable(path, data)
