"""Inspect: topics, rates, gaps, failed modules, problems; damaged files still reported."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from logs import T0_NS, LogSpec, write_campaign, write_json_log, write_ros2_log
from mcap.reader import make_reader

from pipeline.cli import main
from pipeline.errors import IngestError
from pipeline.io.mcap_read import McapScan
from pipeline.stages.ingest.inspect import format_report, inspect_log


def test_topics_rates_gaps_and_failures(tmp_path: Path) -> None:
    c = write_campaign(tmp_path)
    spec = LogSpec(pose_gap_s=(1.0, 1.5), silent={("ring2", 4): (2.0, 2.2)}, plate_hz=0)
    write_ros2_log(tmp_path / "a.mcap", c, spec)
    r = inspect_log(tmp_path / "a.mcap", c)
    pose = r["topics"]["/mocap/pose"]
    assert pose["schema"] == "geometry_msgs/msg/PoseStamped"
    assert pose["message_encoding"] == "cdr" and pose["schema_encoding"] == "ros2msg"
    assert pose["rate_hz"] == pytest.approx(120.0, rel=1e-3)
    assert pose["gaps"]["count"] == 1 and pose["gaps"]["longest_s"] == pytest.approx(0.5, abs=0.01)
    assert r["topics"]["/lateral_line/ring1"]["count"] == 800
    assert r["failures"] == [
        {
            "ring": "ring2",
            "module": 5,
            "kind": "silent",
            "t_start_ns": T0_NS + 2_000_000_000,
            "t_end_ns": T0_NS + 2_195_000_000,
        }
    ]
    assert any("/wave_generator/plate" in w for w in r["warnings"])
    assert any("gaps longer than processing.max_gap_s" in p for p in r["problems"])
    text = format_report(r)
    assert "ring2 module 5: silent" in text and "/mocap/pose" in text
    assert r["damage"] is None


def test_ingest_failure_is_a_problem_not_a_crash(tmp_path: Path) -> None:
    c = write_campaign(tmp_path)
    write_json_log(tmp_path / "a.mcap", c, LogSpec(bad_counts_at_s=1.0))
    r = inspect_log(tmp_path / "a.mcap", c)
    assert any("ingest would fail" in p and "counts has 7" in p for p in r["problems"])


def test_cli_json_and_damage(tmp_path: Path) -> None:
    c = write_campaign(tmp_path)
    write_json_log(tmp_path / "a.mcap", c)
    runner = CliRunner()
    res = runner.invoke(main, ["inspect", str(tmp_path / "a.mcap"), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["n_messages"] == sum(t["count"] for t in doc["topics"].values())
    data = (tmp_path / "a.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    res = runner.invoke(main, ["inspect", str(tmp_path / "cut.mcap")])
    assert res.exit_code == 2
    assert "cut.mcap" in res.stdout and "damaged" in res.stdout
    assert res.stderr.strip().count("\n") == 0 and "cut.mcap: damaged" in res.stderr
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_not_mcap(tmp_path: Path) -> None:
    (tmp_path / "x.mcap").write_text("hello")
    with pytest.raises(IngestError, match="x.mcap: not an MCAP file"):
        inspect_log(tmp_path / "x.mcap")


def _chunk_starts(path: Path) -> list[tuple[int, int]]:
    with open(path, "rb") as f:
        s = make_reader(f).get_summary()
    assert s is not None
    return [(int(ci.chunk_start_offset), int(ci.chunk_length)) for ci in s.chunk_indexes]


def _damage(data: bytes, case: str, chunks: list[tuple[int, int]]) -> bytes:
    b = bytearray(data)
    if case == "crc-one":
        s, n = chunks[1]
        b[s + n - 3] ^= 0xFF
    elif case == "crc-all":
        for s, n in chunks:
            b[s + n - 3] ^= 0xFF
    elif case == "opcode-private":
        b[chunks[1][0]] = 0x86
    elif case == "opcode-index":
        b[chunks[1][0]] = 0x07
    elif case == "cut":
        return bytes(b[: len(b) * 2 // 3])
    elif case == "garbage-after":
        return bytes(b) + b"\x00" * 7
    return bytes(b)


@pytest.mark.parametrize(
    "case",
    ["intact", "crc-one", "crc-all", "opcode-private", "opcode-index", "cut", "garbage-after"],
)
def test_exit_status_follows_ingest(tmp_path: Path, case: str) -> None:
    """Issue 17 gap 2: inspect exits 2 exactly for the files plain ingest refuses as damaged."""
    c = write_campaign(tmp_path)
    good = tmp_path / "a.mcap"
    write_json_log(good, c, LogSpec(duration_s=2.0), 4096)
    bad = tmp_path / f"{case}.mcap"
    bad.write_bytes(_damage(good.read_bytes(), case, _chunk_starts(good)))
    try:
        for _ in McapScan(bad):
            pass
        refused = False
    except IngestError:
        refused = True
    assert refused == (case != "intact")
    res = CliRunner().invoke(main, ["inspect", str(bad), "--campaign", str(c.manifest_path)])
    assert res.exit_code == (2 if refused else 0), res.output
    assert "Traceback" not in res.output
    if refused:
        assert res.stderr.strip().count("\n") == 0 and f"{case}.mcap: damaged" in res.stderr


def test_a_default_layout_log_needs_no_mapping(tmp_path: Path) -> None:
    c = write_campaign(tmp_path)
    write_ros2_log(tmp_path / "a.mcap", c, LogSpec(plate_hz=0))
    r = inspect_log(tmp_path / "a.mcap")
    text = r["suggested_fields"]
    assert text.count("# default layout (counts, valid): no mapping needed") == 2
    assert "[topics.fields." not in text  # rings and PoseStamped: the defaults
    assert text in format_report(r)
