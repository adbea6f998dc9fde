"""The bench runner prints contender, baseline and ratio, and runs modules in child processes."""

import math
from pathlib import Path

from pipeline.bench import Result
from pipeline.bench.__main__ import line, markdown, run_module


def test_ratio_and_lines() -> None:
    r = Result("fit", "batch", 0.5, "loop", 50.0, note="x")
    assert r.ratio == 100.0
    assert line(r) == "fit: batch 0.500 s vs loop 50.000 s -> ratio 100.0x (x)"
    only = Result("rss", "ingest", 160.0, unit="MB")
    assert math.isnan(only.ratio) and line(only) == "rss: ingest 160 MB"
    md = markdown([r, only])
    assert "| fit | batch | 0.500 s | loop | 50.000 s | 100.0x | x |" in md


def test_module_runs_in_a_child_process(tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    bench_dir = Path(__file__).resolve().parents[2] / "pipeline" / "bench"
    probe = bench_dir / "_probe_for_test.py"
    probe.write_text(
        "import os\nfrom pipeline.bench import Result\n"
        "def run(workdir):\n    print('noise on stdout')\n"
        "    return [Result('pid', 'child', float(os.getpid()))]\n"
    )
    try:
        (result,) = run_module("_probe_for_test")
    finally:
        probe.unlink()
    import os

    assert result.name == "pid" and result.contender_value != float(os.getpid())
