"""Bench: ``dynamic`` and ``forces`` on a 1-hour trial, peak RSS and wall time.

The log is ``llpipe synth --long-trial-s 3600`` (one calibration and one 1-hour passive trial
of the default campaign: two rings of six modules at 200 Hz, 0.72 M samples each), ingested and
calibrated first. Each stage then runs as its own child process (peak RSS of its own address
space, :func:`pipeline.bench._child.run_child`). ``dynamic`` is measured twice in the same run:
in parts (the stage's default past :data:`pipeline.io.dynamic_chunks.WHOLE_SAMPLES`, ring by
ring, :data:`pipeline.io.dynamic_chunks.CHUNK_SAMPLES` samples per part) and whole (the table built
whole, the short-trial path); bar: under :data:`DYNAMIC_RSS_BAR_MB` in parts; the two tables
must be equal value for value (:func:`same_dynamic`). ``forces`` is measured twice in the same run:
in chunks (the stage's default, :data:`pipeline.io.dynamic_chunks.CHUNK_SAMPLES`) and whole (the
computation before issue 26, one chunk of the whole trial) as the baseline; bar: under
:data:`FORCES_RSS_BAR_MB` in chunks. The two outputs are compared as well (the forces exactly,
the standard errors within 1e-9, docs/dynamic-forces.md "Long trials"), so a bench line never
reports the speed of a wrong answer.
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

#: ``dynamic`` with a part size: ``SCRIPT INGEST CAMPAIGN CALIBRATION OUTPUT WHOLE``
DYNAMIC_SCRIPT = """
import sys
from pipeline.stages.dynamic import run_dynamic
ingest, campaign, cal, out, whole = sys.argv[1:6]
run_dynamic(ingest, campaign, cal, out, "long-1", whole_samples=int(whole))
"""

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


def prepare(workdir: Path) -> tuple[Path, Path, Path, Path]:
    """Synthesise, ingest and calibrate the long campaign; its raw folder, the trial's
    ingest folder, the calibration JSON and the processed folder."""
    raw, proc = workdir / "raw", workdir / "processed"
    _llpipe("synth", "--long-trial-s", f"{LONG_S:g}", "--output", str(raw))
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


def same_forces(a: Path, b: Path) -> str:
    """'' when two forces tables agree (forces and integer columns exactly, standard errors
    within 1e-9), else what differs."""
    import numpy as np
    import pyarrow.parquet as pq

    ta, tb = pq.read_table(a), pq.read_table(b)
    if ta.column_names != tb.column_names or ta.num_rows != tb.num_rows:
        return "columns or rows differ"
    for name in ta.column_names:
        x = ta.column(name).to_numpy()
        y = tb.column(name).to_numpy()
        if name.endswith("_se_n"):
            ok = np.allclose(x, y, rtol=1e-9, atol=0.0, equal_nan=True)
        else:
            ok = np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
        if not ok:
            return f"column {name} differs"
    return ""


def same_dynamic(a: Path, b: Path) -> str:
    """'' when two dynamic tables hold the same values (every column, the bits of every float)
    and their sidecars are byte-identical, else what differs."""
    import numpy as np
    import pyarrow.parquet as pq

    from pipeline.layout import dynamic_sidecar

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
    """``dynamic`` in parts and whole, ``forces`` in chunks and whole, on the 1-hour trial."""
    from pipeline.io.dynamic_chunks import CHUNK_SAMPLES

    workdir.mkdir(parents=True, exist_ok=True)
    raw, ingest, cal, proc = prepare(workdir)
    dyn_script = workdir / "dynamic_parts.py"
    dyn_script.write_text(DYNAMIC_SCRIPT, encoding="utf-8")
    dyn_runs = {}
    for label, whole in (("parts", None), ("whole", WHOLE)):
        out = proc / f"dynamic-{label}" / "long-1.parquet"
        if whole is None:  # the stage as make runs it
            dyn_runs[label] = _llpipe(
                "dynamic", str(ingest), "--campaign", str(raw), "--calibration", str(cal),
                "--trial", "long-1", "--output", str(out),
            )  # fmt: skip
        else:
            dyn_runs[label] = run_child(
                [str(dyn_script), str(ingest), str(raw), str(cal), str(out), str(whole)]
            )
    dyn = proc / "dynamic-parts" / "long-1.parquet"
    dyn_differs = same_dynamic(proc / "dynamic-whole" / "long-1.parquet", dyn)
    (proc / "dynamic-whole" / "long-1.parquet").unlink()  # a 1 GB file less on the disk
    (t_dp, rss_dp), (t_dw, rss_dw) = dyn_runs["parts"], dyn_runs["whole"]
    script = workdir / "forces_chunk.py"
    script.write_text(FORCES_SCRIPT, encoding="utf-8")
    runs = {}
    for label, chunk in (("chunks", CHUNK_SAMPLES), ("whole", WHOLE)):
        out = proc / f"forces-{label}" / "long-1.parquet"
        runs[label] = (
            *run_child([str(script), str(dyn), str(raw), str(out), str(cal), str(chunk)]),
            out,
        )
    (t_c, rss_c, out_c), (t_w, rss_w, out_w) = runs["chunks"], runs["whole"]
    differs = same_forces(out_w, out_c)
    agree = "outputs agree" if not differs else f"OUTPUTS DIFFER: {differs}"
    bar = "under" if rss_c < FORCES_RSS_BAR_MB else "OVER"
    return [
        Result(
            "forces on a 1-hour trial: peak RSS",
            f"in chunks of {CHUNK_SAMPLES} samples",
            rss_c,
            "whole trial (before issue 26)",
            rss_w,
            unit="MB",
            note=f"{bar} the {FORCES_RSS_BAR_MB:.0f} MB bar; {agree}",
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
            f"ring by ring, in parts of {CHUNK_SAMPLES} samples",
            rss_dp,
            "table built whole (the short-trial path)",
            rss_dw,
            unit="MB",
            note=f"{'under' if rss_dp < DYNAMIC_RSS_BAR_MB else 'OVER'} the "
            f"{DYNAMIC_RSS_BAR_MB:.0f} MB bar; "
            + ("tables equal" if not dyn_differs else f"TABLES DIFFER: {dyn_differs}"),
        ),
        Result(
            "dynamic on a 1-hour trial: wall time",
            f"ring by ring, in parts of {CHUNK_SAMPLES} samples",
            t_dp,
            "table built whole (the short-trial path)",
            t_dw,
            note="ratio > 1: parts faster",
        ),
    ]


if __name__ == "__main__":  # pragma: no cover - manual run
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        for r in run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(d)):
            print(r)
