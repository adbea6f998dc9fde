"""Dynamic pressure: counts -> Pa -> minus hysteresis -> minus static -> minus offset.

Conventions: docs/conventions.md; the method: docs/dynamic-forces.md.

Per ring, sample and module k (docs/dynamic-forces.md):

    m_k           = (counts - offset_counts) / slope          calibration (sensor.dp_from_counts)
    dP_k          = H^-1_{w_k}[m_k]                           play compensation (H4), w_k from
                                                              the calibration (0: none), or
                                                              refitted on the trial and
                                                              combined with it (W7,
                                                              processing.width_source)
    dP_s,k        = static_dp(g_b(t - c))                     S(1) at the instant of the sample:
                                                              c = clock offset (calibration or
                                                              processing.clock_offset_s); for
                                                              absolute modules the head of
                                                              their depth, (H1) of
                                                              pipeline.physics.hydrostatics
    o_k(t)        = mean over the quiet window of (dP_k - dP_s,k); with a second quiet window
                    after the disturbance (and processing.drift_correction = "linear"), the
                    line through the two windows' means at their mid-times (drift)
    dP_dyn,k      = dP_k - dP_s,k - o_k(t)
                    then, with processing.lowpass_hz, its zero-phase low-pass
                    (pipeline.physics.lowpass; docs/dynamic-forces.md "Low-pass")

A sample of a module is ``valid`` unless (priority order of the ``failure`` code):
``calibration`` (the calibration marks the module failed, lacks it, or has an unusable slope),
``rail`` / ``silent`` / ``stuck`` (:mod:`pipeline.physics.failures`), ``pose`` (no valid
attitude for the sample, so no static pressure). A module without a single valid sample in the
quiet window has no offset: it is invalid for the whole trial, with the failure code it had most
often inside the window (``silent`` if none).

The computation is :func:`pipeline.estimation.dynamic.compute_dynamic` (arrays in, arrays
out); this module reads the inputs (the calibration through :mod:`pipeline.io.sidecars`) and
writes the outputs. A trial whose longest ring has more than
:data:`pipeline.io.dynamic_chunks.WHOLE_SAMPLES` samples is not laid out as one long table:
it is read (:mod:`pipeline.io.ingest_chunks`) and computed
(:class:`pipeline.estimation.dynamic_chunked.ChunkedDynamic`) a chunk of
:data:`pipeline.io.dynamic_chunks.CHUNK_SAMPLES` samples at a time, in bounded memory, each
chunk one row group (:class:`pipeline.io.parquet.ColumnsWriter`), its trial clock check on
each ring's first :data:`CLOCK_CHECK_SAMPLES` samples; where its processing is not one the
chunks cover (:func:`pipeline.estimation.dynamic_chunked.supported`, a quiet window from the
data), :class:`pipeline.estimation.dynamic.DynamicPass` computes it ring by ring, each ring's
rows written as many samples at a time. The values are the same bit for bit either way
(docs/dynamic-forces.md "Long trials").

Inputs: an ingest folder (docs/contracts.md "ingest": ``<ring>.parquet``, ``aligned.parquet``,
optionally ``events.parquet``) and a calibration JSON ("calibrate"). Output: the long table of
contracts "dynamic" and the offsets sidecar.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from pipeline import layout
from pipeline.config import Campaign, load_campaign
from pipeline.estimation.dynamic import (
    MEASURED,
    Corrections,
    DynamicPass,
    DynamicResult,
    RingData,
    RingPart,
    SensorCalibration,
    compute_dynamic,
    ring_clock_offset_s,
)
from pipeline.estimation.dynamic_chunked import ChunkedDynamic, plan_windows, supported
from pipeline.io.atomic import atomic_path, write_json
from pipeline.io.calibration_json import read_calibration_doc
from pipeline.io.dynamic_chunks import CHUNK_SAMPLES, WHOLE_SAMPLES
from pipeline.io.ingest_rings import read_ingest
from pipeline.io.parquet import ColumnsWriter, release_arrow_memory, write_columns
from pipeline.io.sidecars import read_calibration, read_corrections

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
CodeArray = npt.NDArray[np.int8]


# --------------------------------------------------------------------------------------------
# Stage
# --------------------------------------------------------------------------------------------


def offsets_path(output: Path) -> Path:
    """The sidecar of a dynamic table (:func:`pipeline.layout.dynamic_sidecar`)."""
    return layout.dynamic_sidecar(Path(output))


def run_dynamic(
    ingest_dir: str | Path,
    campaign_path: str | Path,
    calibration_path: str | Path,
    output: str | Path,
    trial: str | None = None,
    chunk_samples: int = CHUNK_SAMPLES,
    whole_samples: int = WHOLE_SAMPLES,
    chunked: bool = True,
) -> DynamicResult:
    """The ``dynamic`` stage: read inputs, compute, write the table and its sidecar atomically.

    Args:
        ingest_dir: ``PROCESSED/ingest/<log>/``.
        campaign_path: the campaign manifest, or the raw folder holding it (logs are not read).
        calibration_path: ``PROCESSED/calibration/<name>.json``.
        output: ``PROCESSED/dynamic/<trial>.parquet``.
        trial: trial name (default: the output's stem); its manifest entry's
            ``quiet_window_s`` is used when present. A name that is not in the manifest is
            accepted (no override).
        chunk_samples: samples of a ring per part when the table is written in parts.
        whole_samples: the longest trial (samples of its longest ring) whose table is built
            whole before it is written; a longer one is written in parts (same values,
            docs/dynamic-forces.md "Long trials").
        chunked: a longer trial is read and computed a chunk at a time where its processing
            allows (:func:`pipeline.estimation.dynamic_chunked.supported`, bounded memory);
            False: ring by ring, each ring whole (:class:`DynamicPass`).
    """
    output = Path(output)
    campaign = load_campaign(campaign_path, check_logs=False)
    name = trial or output.stem
    window_s = next((t.quiet_window_s for t in campaign.trials if t.name == name), None)
    doc = read_calibration_doc(calibration_path)  # read once for the three readers below
    cal = read_calibration(Path(calibration_path), doc)
    corr = read_corrections(Path(calibration_path), campaign, doc)
    ingest = Path(ingest_dir)

    def clock(rings: Sequence[RingData], span_ns: tuple[int, int] | None = None) -> dict[str, Any]:
        return trial_clock_offset(
            ingest, campaign, rings, cal, corr, Path(calibration_path), doc, span_ns
        )

    done = None
    long = _longest_ring(ingest, campaign) > max(whole_samples, 0)
    if long and chunked and supported(campaign, corr):
        return_freed_memory_at_once()
        done = _run_chunked(
            ingest, campaign, cal, corr, name, window_s, output, max(chunk_samples, 1), clock
        )
    if done is not None:
        result, timing = done
    else:
        rings, events = read_ingest(ingest, campaign)
        release_arrow_memory()  # the ingest tables, copied onto the rings
        if max(rd.t_ns.size for rd in rings) <= max(whole_samples, 0):
            result = compute_dynamic(campaign, rings, cal, name, events, window_s, corr)
            timing = clock(rings)
            with atomic_path(output) as tmp:
                write_columns(result.columns, tmp, invalid={"valid": MEASURED})
        else:
            return_freed_memory_at_once()
            run = DynamicPass(
                campaign, rings, cal, name, events, window_s, corr, release_inputs=True
            )
            del rings  # the pass keeps of each ring only what the clock check reads
            with atomic_path(output) as tmp:
                rows = _write_in_parts(run.rings(), tmp, max(chunk_samples, 1), run.names)
                result = run.result({}, rows)
                timing = clock(run.inputs)
    result.warnings.extend(timing.pop("warnings"))
    after = result.window_after
    write_json(
        offsets_path(output),
        {
            "trial": name,
            "quiet_window": {
                "t_start_ns": result.window.t_start_ns,
                "t_end_ns": result.window.t_end_ns,
                "source": result.window.source,
            },
            "quiet_window_after": None
            if after is None
            else {
                "t_start_ns": after.t_start_ns,
                "t_end_ns": after.t_end_ns,
                "source": after.source,
            },
            "drift_correction": corr.drift if after is not None else "none",
            "clock_offset_s": corr.clock_offset_s,
            "clock_offset_source": corr.clock_source,
            "clock_offset_by_ring_s": {
                r.name: ring_clock_offset_s(r, corr) for r in campaign.vehicle.rings
            },
            "hysteresis_compensated": any(r["width_pa"] > 0 for r in result.widths),
            "hysteresis_width_source": campaign.processing.width_source,
            "hysteresis_widths": result.widths,
            "lowpass_hz": campaign.processing.lowpass_hz,
            **timing,
            "offsets": result.offsets,
            "failures": result.failures,
            "warnings": list(result.warnings),
        },
    )
    return result


#: glibc's ``mallopt`` parameter M_MMAP_THRESHOLD and the value set for long trials [bytes]
_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES = -3, 1 << 20


def return_freed_memory_at_once() -> None:
    """Have glibc map every block of 1 MB or more on its own, so that freeing it returns it to
    the system at once (its default raises that threshold up to 32 MB as blocks are freed, and
    the freed blocks of one ring's arrays then stay in the heap: 40 MB of the 1-hour trial's
    peak, docs/reliability.md "Long logs"). The process's setting; nothing where the C library
    is not glibc."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(_M_MMAP_THRESHOLD, _MMAP_THRESHOLD_BYTES)
    except (OSError, AttributeError):  # not glibc
        return


def _write_in_parts(
    parts: Iterator[RingPart], path: Path, chunk_samples: int, names: tuple[str, ...]
) -> int:
    """Write the table part by part, ``chunk_samples`` samples of a ring per row group,
    holding one part's arrays at a time and never the long table (the parts of
    :class:`pipeline.estimation.dynamic.DynamicPass`, a ring each, or of
    :class:`pipeline.estimation.dynamic_chunked.ChunkedDynamic`, a chunk each: the values are
    the whole-trial computation's, bit for bit); the rows written."""
    writer = ColumnsWriter(path)
    try:
        for part in parts:
            n_t = part.data.t_ns.size
            for a in range(0, n_t, chunk_samples):
                cols = part.columns(names, a, min(a + chunk_samples, n_t))
                writer.write(cols, invalid={"valid": MEASURED})
                del cols
            del part
    finally:
        writer.close()
    return int(writer.rows)


#: samples of each ring the trial clock check of a trial read in chunks runs on, from its
#: first: a bounded subset (the longest trial computed whole; docs/dynamic-forces.md "Long
#: trials")
CLOCK_CHECK_SAMPLES = WHOLE_SAMPLES

#: poses read beyond the subset's first and last sample for its clock check [ns] (the lag
#: search's reach, 0.12 s around the offset, and the pose interpolation's gaps are far less)
CLOCK_POSE_MARGIN_NS = 5_000_000_000


def _longest_ring(ingest_dir: Path, campaign: Campaign) -> int:
    """Rows of the longest ring file of an ingest folder (its metadata; 0 where unreadable:
    the whole read then names the problem)."""
    import pyarrow.parquet as pq

    longest = 0
    for r in campaign.vehicle.rings:
        try:
            rows = pq.ParquetFile(ingest_dir / f"{r.name}.parquet").metadata.num_rows
            longest = max(longest, rows)
        except Exception:  # missing or damaged: reported by read_ingest
            return 0
    return int(longest)


def _run_chunked(
    ingest: Path,
    campaign: Campaign,
    cal: dict[tuple[str, int], SensorCalibration],
    corr: Corrections,
    name: str,
    window_s: tuple[float, float] | None,
    output: Path,
    chunk_samples: int,
    clock: Callable[..., dict[str, Any]],
) -> tuple[DynamicResult, dict[str, Any]] | None:
    """``dynamic`` a chunk at a time (:class:`ChunkedDynamic`), or None where the trial is
    not computed so (its windows come from the data, or the folder is not in the layout
    :func:`pipeline.io.ingest_chunks.chunk_source` reads)."""
    from pipeline.io.contracts import read_ingest_table
    from pipeline.io.ingest_chunks import chunk_source

    source = chunk_source(ingest, campaign)
    if source is None:
        return None
    spans, open_ring = source
    events = None
    if (ingest / "events.parquet").is_file():
        events = read_ingest_table(ingest, "events", ("t_ns", "label"))
    windows = plan_windows(spans, events, window_s)
    if windows is None:
        return None
    run = ChunkedDynamic(campaign, cal, name, spans, open_ring, windows, corr, chunk_samples)
    with atomic_path(output) as tmp:
        rows = _write_in_parts(run.parts(), tmp, chunk_samples, run.names)
        result = run.result(rows)
        subset = [
            open_ring(r, True)(0, min(CLOCK_CHECK_SAMPLES, sp.n_samples))
            for r, sp in enumerate(spans)
        ]
        t0 = min(int(rd.t_ns[0]) for rd in subset if rd.t_ns.size)
        t1 = max(int(rd.t_ns[-1]) for rd in subset if rd.t_ns.size)
        timing = clock(subset, (t0 - CLOCK_POSE_MARGIN_NS, t1 + CLOCK_POSE_MARGIN_NS))
    return result, timing


def trial_clock_offset(
    ingest_dir: Path,
    campaign: Campaign,
    rings: Sequence[RingData],
    cal: dict[tuple[str, int], SensorCalibration],
    corr: Corrections,
    calibration_path: Path,
    doc: dict[str, Any] | None = None,
    span_ns: tuple[int, int] | None = None,
) -> dict[str, Any]:
    """The trial's own clock-offset estimate where its attitude moves enough (sidecar keys).

    Only where the attitude turns at least ``TRIAL_MIN_ATTITUDE_RATE`` (rms |d g_b / dt|,
    1/s) are the counts play-compensated with the calibration's widths, an absolute ring's
    ring mean taken out (:func:`pipeline.estimation.latency.trial_ring_counts`, (L4)), and
    (L2) searched on -+ 120 ms around the offset in use, in 4 ms steps on 50 Hz block means
    (:mod:`pipeline.estimation.latency` ``TRIAL_*``). Keys
    ``clock_offset_trial_s``, ``clock_offset_trial_se_s``, ``clock_offset_static_rate_pa_s``,
    ``clock_offset_attitude_rate`` (the rms rate of g_b [1/s]; None without a pose stream)
    and ``clock_offset_disagrees`` (None where not estimated),
    ``clock_offset_trial_at_edge`` (the minimum on the search's first or last lag: a bound,
    never a disagreement), ``clock_offset_trial_rings`` (the same per ring, with two rings or
    more; None otherwise) and ``warnings`` (one per disagreeing estimate, per ring). ``doc``: the
    calibration JSON as already read (:func:`read_calibration_doc`), else read here.
    ``span_ns``: only the poses inside it are read (``rings`` a stretch of the trial, with
    margin; :func:`pipeline.io.ingest_chunks.pose_span`).
    """
    from pipeline.estimation import latency
    from pipeline.estimation.hysteresis_fit import compensated_counts

    out: dict[str, Any] = {
        "clock_offset_trial_s": None,
        "clock_offset_trial_se_s": None,
        "clock_offset_static_rate_pa_s": None,
        "clock_offset_attitude_rate": None,
        "clock_offset_disagrees": None,
        "clock_offset_trial_at_edge": None,
        "clock_offset_trial_rings": None,
        "warnings": [],
    }
    if not (ingest_dir / "pose.parquet").is_file():
        return out
    if span_ns is None:
        t_pose, g_pose, heights = latency.pose_track(ingest_dir, campaign.vehicle)
    else:
        from pipeline.io.ingest_chunks import pose_span

        poses = pose_span(ingest_dir, span_ns)
        t_pose, g_pose, heights = latency.pose_from_columns(poses, campaign.vehicle)
    release_arrow_memory()  # the pose table, copied out
    h_pose = heights if any(r.absolute for r in campaign.vehicle.rings) else None
    max_gap = campaign.processing.max_gap_s
    stamps = [
        (rd.ring, latency.decimated_stamps(rd.t_ns, latency.DECIMATE).astype(np.int64))
        for rd in rings
    ]
    rate = latency.static_rate_pa_s(stamps, t_pose, g_pose, campaign.vehicle, max_gap, h_pose)
    out["clock_offset_static_rate_pa_s"] = rate
    turn = latency.attitude_rate([t for _, t in stamps], t_pose, g_pose, max_gap)
    out["clock_offset_attitude_rate"] = turn
    if turn < latency.TRIAL_MIN_ATTITUDE_RATE:  # too little motion: no search
        return out
    rc = []
    for rd in rings:
        k_n = rd.ring.n_modules
        keys = [(rd.ring.name, k + 1) for k in range(k_n)]
        slope = np.array([cal[k].slope_counts_per_pa if k in cal else 1.0 for k in keys])
        w = np.array([corr.widths_pa.get(k, 0.0) for k in keys])
        c = rd.counts
        if (w > 0).any():
            c = compensated_counts(
                c,
                w,
                np.nan_to_num(slope, nan=1.0),
                corr.play_weight,
                latency.SMOOTH_FULL,
                by_column=True,  # the same numbers, a sixth of the play's temporaries
            )
        ring_counts = latency.trial_ring_counts(rd.ring, rd.t_ns, c, slope)
        if ring_counts is not None:
            rc.append(ring_counts)
    if not rc:
        return out
    span, step = latency.TRIAL_RANGE_S, latency.TRIAL_STEP_S
    grid = corr.clock_offset_s + np.arange(-span, span + step / 2, step)
    doc = read_calibration_doc(calibration_path) if doc is None else doc
    cal_off, cal_se = doc.get("clock_offset_s"), doc.get("clock_offset_se_s")
    per_ring: dict[str, Any] = {}
    shared = latency.FeatureShare()  # each ring's lagged attitude made once for the searches
    # the rings together, then each ring alone (rings may sit on different electronics)
    for label, part in [("", rc)] + [(r.ring.name, [r]) for r in rc] * (len(rc) > 1):
        est = latency.estimate_offset(
            part, t_pose, g_pose, campaign.vehicle, max_gap, grid, h_pose=h_pose, shared=shared,
            static_rate=math.nan,  # its rate is not read here (the trial's is above): not made
        )  # fmt: skip
        if not np.isfinite(est.offset_s):
            continue
        bad = None
        if isinstance(cal_off, int | float):
            bad = latency.disagrees(est, float(cal_off), float(cal_se or 0.0))
        rec: dict[str, Any] = {
            "offset_s": est.offset_s,
            "se_s": est.se_s if np.isfinite(est.se_s) else None,
            "at_edge": est.at_edge,
            "disagrees": bad,
        }
        if label:
            per_ring[label] = rec
        else:
            out["clock_offset_trial_s"] = est.offset_s
            out["clock_offset_trial_se_s"] = rec["se_s"]
            out["clock_offset_trial_at_edge"] = est.at_edge
            out["clock_offset_disagrees"] = bad
        if bad and isinstance(cal_off, int | float):
            out["warnings"].append(
                f"clock offset of this trial{f' (ring {label})' if label else ''} "
                f"{1e3 * est.offset_s:.1f} +- {1e3 * est.se_s:.1f} ms disagrees with its "
                f"calibration's {1e3 * float(cal_off):.1f} +- {1e3 * float(cal_se or 0.0):.1f} ms"
            )
    out["clock_offset_trial_rings"] = per_ring or None
    return out
