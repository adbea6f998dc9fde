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


def test_module_runs_in_a_child_process(tmp_path: Path) -> None:
    import os

    probe = tmp_path / "probe_pkg"
    probe.mkdir()
    (probe / "__init__.py").write_text("")
    (probe / "probe.py").write_text(
        "import os\nfrom pipeline.bench import Result\n"
        "def run(workdir):\n    print('noise on stdout')\n"
        "    return [Result('pid', 'child', float(os.getpid()))]\n"
    )
    env = dict(os.environ) | {"PYTHONPATH": str(tmp_path)}
    (result,) = run_module("probe_pkg.probe", env=env)
    assert result.name == "pid" and result.contender_value != float(os.getpid())
