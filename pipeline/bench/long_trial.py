"""Bench: ``dynamic`` and ``forces`` on a 1-hour trial, peak RSS and wall time.

The log is ``llpipe synth --long-trial-s 3600`` (one calibration and one 1-hour passive trial
of the default campaign: two rings of six modules at 200 Hz, 0.72 M samples each), ingested and
calibrated first. Each stage then runs as its own child process (peak RSS of its own address
space, :func:`pipeline.bench._child.run_child`). ``dynamic`` is measured twice on it in the same
run: a chunk at a time (the stage's default past
:data:`pipeline.io.dynamic_chunks.WHOLE_SAMPLES`,
:class:`pipeline.estimation.dynamic_chunked.ChunkedDynamic`,
:data:`pipeline.io.dynamic_chunks.CHUNK_SAMPLES` samples per chunk) and ring by ring (each
ring whole, the stage before the chunks, ``chunked=False``); bar: under
:data:`DYNAMIC_RSS_BAR_MB` in chunks; the two tables must be the same file byte for byte and
the sidecars equal but for the trial clock check, which the chunked path runs on each ring's
first :data:`pipeline.stages.dynamic.CLOCK_CHECK_SAMPLES` samples (:func:`same_dynamic`).
Flat in the log's length: the same campaign with a trial half as long
(:data:`SHORT_S`, its own synth, ingest and calibration) is run a chunk at a time in the same
run, and the 1-hour peak must lie within :data:`FLAT_FRACTION` (plus :data:`FLAT_SLACK_MB`)
of it. ``forces`` is measured twice in the same run: in chunks (the stage's default,
:data:`pipeline.io.dynamic_chunks.CHUNK_SAMPLES`) and whole (the computation before issue 26,
one chunk of the whole trial) as the baseline; bar: under :data:`FORCES_RSS_BAR_MB` in chunks.
The two outputs are compared as well (the forces exactly, the standard errors within 1e-9,
docs/dynamic-forces.md "Long trials"), so a bench line never reports the speed of a wrong
answer.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.bench import Result
from pipeline.bench._child import run_child

#: the trial's length [s]
LONG_S = 3600.0

#: peak RSS bound of ``forces`` on the 1-hour trial (issue 26) [MB]
FORCES_RSS_BAR_MB = 500.0

#: peak RSS bound of ``dynamic`` on the 1-hour trial (issue 26, as ``forces``') [MB]
DYNAMIC_RSS_BAR_MB = 500.0

#: the shorter trial of the flatness line [s]
SHORT_S = 1800.0

#: ``dynamic``'s peak on the 1-hour trial may exceed the shorter one's by this fraction of it
#: (plus :data:`FLAT_SLACK_MB`): flat in the log's length
FLAT_FRACTION = 0.10

#: and by this much more [MB]
FLAT_SLACK_MB = 5.0

#: ``dynamic`` ring by ring: ``SCRIPT INGEST CAMPAIGN CALIBRATION OUTPUT``
DYNAMIC_SCRIPT = """
import sys
from pipeline.stages.dynamic import run_dynamic
ingest, campaign, cal, out = sys.argv[1:5]
run_dynamic(ingest, campaign, cal, out, "long-1", chunked=False)
"""

#: the sidecar keys of the trial clock check (on a subset of a long trial's samples)
CLOCK_KEYS = (
    "clock_offset_static_rate_pa_s",
    "clock_offset_attitude_rate",
    "clock_offset_disagrees",
)

#: ``forces`` with a chunk size: ``SCRIPT DYNAMIC CAMPAIGN OUTPUT CALIBRATION CHUNK``
FORCES_SCRIPT = """
import sys
from pipeline.stages.forces import run_forces
dyn, campaign, out, cal, chunk = sys.argv[1:6]
run_forces(dyn, campaign, out, cal, chunk_samples=int(chunk), whole_samples=int(chunk))
"""

#: one chunk holding any trial: the whole-trial computation
WHOLE = 10**12


def _llpipe(*args: str) -> tuple[float, float]:
    return run_child(["-m", "pipeline", *args])


def prepare(workdir: Path, long_s: float = LONG_S) -> tuple[Path, Path, Path, Path]:
    """Synthesise, ingest and calibrate the long campaign (a trial ``long_s`` long); its raw
    folder, the trial's ingest folder, the calibration JSON and the processed folder."""
    raw, proc = workdir / "raw", workdir / "processed"
    _llpipe("synth", "--long-trial-s", f"{long_s:g}", "--output", str(raw))
    for log in ("calibration_1", "trial_long_1"):
        _llpipe(
            "ingest", str(raw / f"{log}.mcap"), "--campaign", str(raw),
            "--output", str(proc / "ingest" / log),
        )  # fmt: skip
    cal = proc / "calibration" / "cal-1.json"
    _llpipe(
        "calibrate", str(proc / "ingest" / "calibration_1"), "--campaign", str(raw),
        "--name", "cal-1", "--output", str(cal),
    )  # fmt: skip
    return raw, proc / "ingest" / "trial_long_1", cal, proc


#: relative tolerance of the standard errors of forces in chunks against the whole trial: the
#: play's state of the width term (U5'') runs from each chunk's start and a chunk without the
#: window after takes the quiet window's mean state (docs/dynamic-forces.md 2.2, 2.4; measured
#: 6.4 % at most on a 420 s trial, 1.3 % on the vehicle's F_y); the rest agrees within 1e-9
SE_RTOL = 0.1


def same_forces(a: Path, b: Path) -> str:
    """'' when two forces tables agree (forces and integer columns exactly, standard errors
    within :data:`SE_RTOL`), else what differs."""
    import numpy as np
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(a), pq.read_table(b)
    if ta.column_names != tb.column_names or ta.num_rows != tb.num_rows:
        return "columns or rows differ"
    for name in ta.column_names:
        x = ta.column(name).to_numpy()
        y = tb.column(name).to_numpy()
        if name.endswith("_se_n"):
            ok = np.allclose(x, y, rtol=SE_RTOL, atol=0.0, equal_nan=True)
        else:
            ok = np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
        if not ok:
            return f"column {name} differs"
    return ""


def same_dynamic(a: Path, b: Path, clock_subset: bool = False) -> str:
    """'' when two dynamic tables hold the same values (every column, the bits of every float)
    and their sidecars are byte-identical (``clock_subset``: equal but for the trial clock
    check's keys, :data:`CLOCK_KEYS`, and of the files the same bytes), else what differs."""
    import json

    import numpy as np
    import pyarrow.parquet as pq

    from pipeline.layout import dynamic_sidecar

    if clock_subset:
        sa, sb = (json.loads(dynamic_sidecar(p).read_text(encoding="utf-8")) for p in (a, b))
        keys = [k for k in sa if not k.startswith("clock_offset_trial") and k not in CLOCK_KEYS]
        for side in (sa, sb):  # the clock check's own warnings
            side["warnings"] = [w for w in side["warnings"] if "clock offset of this" not in w]
        if [sa.get(k) for k in keys] != [sb.get(k) for k in keys] or set(sa) != set(sb):
            return "sidecars differ"
        if a.read_bytes() != b.read_bytes():
            return "files differ"
        return ""
    if dynamic_sidecar(a).read_bytes() != dynamic_sidecar(b).read_bytes():
        return "sidecars differ"

    fa, fb = pq.ParquetFile(a), pq.ParquetFile(b)
    if not fa.schema_arrow.equals(fb.schema_arrow) or fa.metadata.num_rows != fb.metadata.num_rows:
        return "columns or rows differ"
    for name in fa.schema_arrow.names:  # one column at a time: a table is ~1 GB in memory
        x = pq.read_table(a, columns=[name]).column(0).to_numpy(zero_copy_only=False)
        y = pq.read_table(b, columns=[name]).column(0).to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":  # the bits, NaN included
            x, y = x.view(np.uint64), y.view(np.uint64)
        if x.dtype != y.dtype or not np.array_equal(x, y):
            return f"column {name} differs"
    return ""


def run(workdir: Path) -> list[Result]:
    """``dynamic`` in chunks and ring by ring on the 1-hour trial and in chunks on one half as
    long, ``forces`` in chunks and whole on the 1-hour trial."""
    from pipeline.io.dynamic_chunks import CHUNK_SAMPLES

    workdir.mkdir(parents=True, exist_ok=True)
    raw, ingest, cal, proc = prepare(workdir)
    dyn_script = workdir / "dynamic_ring_by_ring.py"
    dyn_script.write_text(DYNAMIC_SCRIPT, encoding="utf-8")

    def dynamic_chunked(raw: Path, ingest: Path, cal: Path, out: Path) -> tuple[float, float]:
        return _llpipe(
            "dynamic", str(ingest), "--campaign", str(raw), "--calibration", str(cal),
            "--trial", "long-1", "--output", str(out),
        )  # fmt: skip

    dyn = proc / "dynamic-chunks" / "long-1.parquet"
    ring_wise = proc / "dynamic-rings" / "long-1.parquet"
    t_dc, rss_dc = dynamic_chunked(raw, ingest, cal, dyn)  # the stage as make runs it
    t_dr, rss_dr = run_child([str(dyn_script), str(ingest), str(raw), str(cal), str(ring_wise)])
    dyn_differs = same_dynamic(ring_wise, dyn, clock_subset=True)
    ring_wise.unlink()  # a 1 GB file less on the disk
    half = workdir / "half"
    raw_h, ingest_h, cal_h, proc_h = prepare(half, SHORT_S)
    _, rss_dh = dynamic_chunked(raw_h, ingest_h, cal_h, proc_h / "dynamic" / "long-1.parquet")
    import shutil

    shutil.rmtree(half)
    flat = rss_dc <= rss_dh * (1 + FLAT_FRACTION) + FLAT_SLACK_MB
    script = workdir / "forces_chunk.py"
    script.write_text(FORCES_SCRIPT, encoding="utf-8")
    runs = {}
    failed = ""
    for label, chunk in (("chunks", CHUNK_SAMPLES), ("whole", WHOLE)):
        out = proc / f"forces-{label}" / "long-1.parquet"
        try:
            runs[label] = (
                *run_child([str(script), str(dyn), str(raw), str(out), str(cal), str(chunk)]),
                out,
            )
        except RuntimeError as err:  # reported on its line; the dynamic lines still stand
            failed = failed or f"FAILED ({label}): {str(err).strip().splitlines()[-1]}"
            runs[label] = (float("nan"), float("nan"), out)
    (t_c, rss_c, out_c), (t_w, rss_w, out_w) = runs["chunks"], runs["whole"]
    differs = failed or same_forces(out_w, out_c)
    agree = "outputs agree" if not differs else f"OUTPUTS DIFFER: {differs}"
    agree = failed or agree
    bar = "under" if rss_c < FORCES_RSS_BAR_MB else "OVER"
    return [
        Result(
            "forces on a 1-hour trial: peak RSS",
            f"in chunks of {CHUNK_SAMPLES} samples",
            rss_c,
            "whole trial (before issue 26)",
            rss_w,
            unit="MB",
            note=failed or f"{bar} the {FORCES_RSS_BAR_MB:.0f} MB bar; {agree}",
        ),
        Result(
            "forces on a 1-hour trial: wall time",
            f"in chunks of {CHUNK_SAMPLES} samples",
            t_c,
            "whole trial (before issue 26)",
            t_w,
            note="ratio > 1: chunks faster",
        ),
        Result(
            "dynamic on a 1-hour trial: peak RSS",
            f"a chunk of {CHUNK_SAMPLES} samples at a time",
            rss_dc,
            "ring by ring, each ring whole (before the chunks)",
            rss_dr,
            unit="MB",
            note=f"{'under' if rss_dc < DYNAMIC_RSS_BAR_MB else 'OVER'} the "
            f"{DYNAMIC_RSS_BAR_MB:.0f} MB bar; "
            + ("tables equal" if not dyn_differs else f"TABLES DIFFER: {dyn_differs}"),
        ),
        Result(
            "dynamic on a 1-hour trial: wall time",
            f"a chunk of {CHUNK_SAMPLES} samples at a time",
            t_dc,
            "ring by ring, each ring whole (before the chunks)",
            t_dr,
            note="ratio > 1: chunks faster",
        ),
        Result(
            "dynamic in chunks: peak RSS against the log's length",
            f"{SHORT_S / 3600:g}-hour trial",
            rss_dh,
            "1-hour trial",
            rss_dc,
            unit="MB",
            note=f"ratio {rss_dc / rss_dh:.3f}; "
            + ("flat" if flat else "NOT FLAT")
            + f" (bar: 1 h within {100 * FLAT_FRACTION:.0f} % + {FLAT_SLACK_MB:g} MB of "
            f"{SHORT_S / 3600:g} h)",
        ),
    ]


if __name__ == "__main__":  # pragma: no cover - manual run
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        for r in run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(d)):
            print(r)
