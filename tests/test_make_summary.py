"""pipeline.make_summary: the lines make all ends with, from what the recipes left."""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.make_summary import summary
from pipeline.makeguard import BUILT_LOG, STARTED


def _campaign(tmp_path: Path) -> tuple[Path, Path]:
    p, r = tmp_path / "processed", tmp_path / "reports"
    (p / ".make").mkdir(parents=True)
    (p / "ingest" / "log1").mkdir(parents=True)
    (p / "calibration").mkdir()
    (p / "forces").mkdir()
    r.mkdir()
    (p / ".make" / STARTED).write_text("1000.0\n")
    (p / ".make" / BUILT_LOG).write_text(
        "ingest              log1                               0.4 s\n"
        "calibrate           cal-1                              5.3 s\n"
        "forces              t1                                 0.2 s  failed (exit 2)\n"
    )
    (p / "ingest" / "log1" / "ingest.json").write_text(
        json.dumps(
            {
                "problems": ["ring1: 3 of 1000 pressure samples have no valid pose"],
                "warnings": ["optional topic /events (events) is absent"],
            }
        )
    )
    (p / "forces" / "t1.forces.json").write_text(
        json.dumps({"warnings": ["ring1: module 3 at an ADC rail in 1 interval(s)"]})
    )
    sensors = [{"ring": "ring1", "module": k, "flags": []} for k in range(1, 6)]
    sensors[1]["flags"] = ["offset drift 3 Pa between windows"]
    sensors[3]["flags"] = ["offset drift 5 Pa between windows", "slope: low R^2"]
    (p / "calibration" / "cal-1.json").write_text(
        json.dumps({"calibration": "cal-1", "sensors": sensors, "warnings": []})
    )
    (r / "index.html").write_text("<html></html>")
    return p, r


def test_summary_says_what_was_built_warned_flagged_and_where_the_index_is(
    tmp_path: Path,
) -> None:
    p, r = _campaign(tmp_path)
    lines = summary(p, r, now=1095.0)
    text = "\n".join(lines)
    assert lines[0] == "built 3 outputs in 1 min 35 s (1 ingest, 1 calibrate, 1 forces)"
    assert "slowest: calibrate cal-1 5.3 s; ingest log1 0.4 s" in text
    assert "1 recipes failed: t1" in text
    assert "warnings: 1 printed above, 2 minor ones" in text
    assert "calibration cal-1: its fit flags 2 of 5 modules (offset drift x2, slope)" in text
    assert lines[-1] == f"index: {r / 'index.html'}"


def test_a_calibration_line_names_its_page_where_it_exists(tmp_path: Path) -> None:
    p, r = _campaign(tmp_path)
    (r / "calibration").mkdir()
    (r / "calibration" / "cal-1.html").write_text("<html></html>")
    line = next(x for x in summary(p, r, now=1095.0) if x.startswith("calibration cal-1"))
    assert line.endswith(f"its page {r / 'calibration' / 'cal-1.html'} weighs the drift since "
                         "the previous calibration")  # fmt: skip


def test_nothing_built_says_so(tmp_path: Path) -> None:
    p, r = tmp_path / "p", tmp_path / "r"
    assert summary(p, r) == ["everything was up to date"]
