"""A rosbag2 directory as one log (pipeline/io/rosbag2.py, issue 29): split files read in time
order as the one file they were cut from, ``metadata.yaml`` checked against them. The bags are
written with the project's own MCAP writer (pipeline/io/mcap_write.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from logs import LogSpec, records, write_campaign

from pipeline.cli import main
from pipeline.config import Campaign, load_campaign
from pipeline.errors import ConfigError, IngestError
from pipeline.io.mcap_write import Stream, write_log
from pipeline.io.rosbag2 import BagScan, log_sha256
from pipeline.stages.ingest import ingest_log
from pipeline.stages.ingest.inspect import inspect_log


def _streams(c: Campaign, a_s: float | None = None, b_s: float | None = None) -> list[Stream]:
    """The test log's ring and pose streams, only samples in [a_s, b_s) s when given."""
    rows: dict[str, list[tuple[int, dict[str, object]]]] = {}
    recs = records(LogSpec(duration_s=3.0, plate_hz=0, controller_hz=0, events=[]), c)
    t0 = min(t for t, _k, _f in recs)
    for t, k, f in recs:
        s = (t - t0) / 1e9
        if (a_s is None or s >= a_s) and (b_s is None or s < b_s):
            rows.setdefault(k, []).append((t, f))
    out = []
    for k, rs in rows.items():
        t = np.array([r[0] for r in rs], np.int64)
        if k == "pose":
            cols = {
                "position": np.array([r[1]["pos"] for r in rs]),
                "orientation": np.array([r[1]["q"] for r in rs]),
                "frame_id": "world",
            }
            out.append(Stream("/mocap/pose", "pose", t, cols))
        else:
            counts = np.array([r[1]["counts"] for r in rs], float)
            out.append(Stream(c.vehicle.ring(k).topic, "ring", t, {"counts": counts}))
    return out


def _metadata(files: list[str], counts: dict[str, int], total: int | None = None) -> str:
    """``metadata.yaml`` as ``ros2 bag record`` (Humble, MCAP storage) writes it."""
    lines = [
        "rosbag2_bagfile_information:",
        "  version: 5",
        "  storage_identifier: mcap",
        "  duration:",
        "    nanoseconds: 2995000000",
        "  starting_time:",
        "    nanoseconds_since_epoch: 1700000000000000000",
        f"  message_count: {sum(counts.values()) if total is None else total}",
        "  topics_with_message_count:",
    ]
    for topic, n in counts.items():
        lines += [
            "    - topic_metadata:",
            f"        name: {topic}",
            "        type: lateral_line_msgs/msg/RingSample",
            "        serialization_format: cdr",
            '        offered_qos_profiles: "- history: 3\\n  depth: 0\\n  reliability: 1"',
            f"      message_count: {n}",
        ]
    lines += ['  compression_format: ""', '  compression_mode: ""', "  relative_file_paths:"]
    lines += [f"    - {f}" for f in files]
    lines += ["  files:"]
    for f in files:
        lines += [f"    - path: {f}", "      message_count: 0  # not checked per file"]
    lines += ["  custom_data: ~", "  ros_distro: humble", ""]
    return "\n".join(lines)


def _bag(folder: Path, c: Campaign, cuts: list[float], listed: list[int] | None = None) -> Path:
    """A bag cut at ``cuts`` [s] into ``rec_0.mcap``, ... (listed in the order ``listed``)."""
    bag = folder / "rec"
    bag.mkdir()
    edges: list[float | None] = [None, *cuts, None]
    counts: dict[str, int] = {}
    names = []
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        names.append(f"rec_{i}.mcap")
        for topic, n in write_log(bag / names[-1], _streams(c, a, b), "ros2").items():
            counts[topic] = counts.get(topic, 0) + n
    order = listed if listed is not None else list(range(len(names)))
    (bag / "metadata.yaml").write_text(_metadata([names[i] for i in order], counts))
    return bag


def _tables(folder: Path) -> dict[str, pd.DataFrame]:
    return {p.name: pq.read_table(p).to_pandas() for p in sorted(folder.glob("*.parquet"))}


@pytest.fixture
def campaign(tmp_path: Path) -> Campaign:
    return write_campaign(tmp_path)


@pytest.fixture
def whole(tmp_path: Path, campaign: Campaign) -> dict[str, pd.DataFrame]:
    """The tables of the one file the bags are cut from."""
    write_log(tmp_path / "whole.mcap", _streams(campaign), "ros2")
    ingest_log(tmp_path / "whole.mcap", campaign, tmp_path / "whole")
    return _tables(tmp_path / "whole")


@pytest.mark.parametrize("listed", [None, [2, 0, 1]])
def test_a_split_bag_ingests_as_the_file_it_was_cut_from(
    tmp_path: Path, campaign: Campaign, whole: dict[str, pd.DataFrame], listed: list[int] | None
) -> None:
    bag = _bag(tmp_path, campaign, [1.0, 2.2], listed)
    scan = BagScan(bag)
    assert scan.files == ("rec_0.mcap", "rec_1.mcap", "rec_2.mcap")  # time order, not listed
    res = ingest_log(bag, campaign, tmp_path / "out")
    got = _tables(tmp_path / "out")
    assert got.keys() == whole.keys()
    for k in whole:
        assert got[k].equals(whole[k]), k
    assert res.summary["log"] == "rec" and res.summary["recovered"] is None
    assert res.summary["input_sha256"] == log_sha256(bag)
    r = inspect_log(bag, campaign)
    assert r["damage"] is None
    assert r["problems"] == inspect_log(tmp_path / "whole.mcap", campaign)["problems"]
    assert r["n_messages"] == scan.info.message_count == 1560  # 2 rings 200 Hz, pose 120 Hz
    cli = CliRunner().invoke(main, ["inspect", str(bag), "--campaign", str(campaign.manifest_path)])
    assert cli.exit_code == 0, cli.output


def test_the_digest_of_a_bag_follows_its_files(tmp_path: Path, campaign: Campaign) -> None:
    bag = _bag(tmp_path, campaign, [1.5])
    before = log_sha256(bag)
    data = bytearray((bag / "rec_1.mcap").read_bytes())
    data[-30] ^= 1
    (bag / "rec_1.mcap").write_bytes(bytes(data))
    assert log_sha256(bag) != before


@pytest.mark.parametrize(
    ("edit", "what"),
    [
        (lambda t: t.replace("message_count: 600", "message_count: 599", 1), "600"),
        (lambda t: t.replace("name: /mocap/pose", "name: /mocap/pose2"), "/mocap/pose"),
        (
            lambda t: t.replace("    - rec_1.mcap\n", "    - rec_1.mcap\n    - rec_9.mcap\n"),
            "rec_9",
        ),
        (lambda t: t.replace("storage_identifier: mcap", "storage_identifier: sqlite3"), "sqlite3"),
        (lambda t: t.replace("  message_count: 1560", "  message_count: 1561"), "1561"),
        (lambda t: t.replace("rosbag2_bagfile_information:", "rosbag2_info:"), "rosbag2"),
        (lambda t: t.replace("  version: 5", "  version: [5"), "line 2"),
    ],
)
def test_metadata_that_disagrees_with_the_files_is_one_error_line(
    tmp_path: Path, campaign: Campaign, edit: object, what: str
) -> None:
    bag = _bag(tmp_path, campaign, [1.0, 2.0])
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    assert "message_count: 600" in text and "  message_count: 1560" in text  # ring 200 Hz x 3 s
    meta.write_text(edit(text))  # type: ignore[operator]
    with pytest.raises(IngestError) as err:
        ingest_log(bag, campaign, tmp_path / "out")
    msg = str(err.value)
    assert "\n" not in msg and "rec/metadata.yaml" in msg and what in msg, msg
    assert not (tmp_path / "out").exists()
    manifest = str(campaign.manifest_path)
    out_beside_raw = tmp_path.parent / f"{tmp_path.name}-x"  # never inside the raw folder
    for cmd in (
        ["inspect", str(bag)],
        ["ingest", str(bag), "--campaign", manifest, "--output", str(out_beside_raw)],
    ):
        res = CliRunner().invoke(main, cmd)
        assert res.exit_code == 2, (cmd, res.output)
        assert "Traceback" not in res.output and "metadata.yaml" in res.stderr


def test_a_damaged_split_file_is_named(tmp_path: Path, campaign: Campaign) -> None:
    bag = _bag(tmp_path, campaign, [1.0, 2.0])
    data = (bag / "rec_1.mcap").read_bytes()
    (bag / "rec_1.mcap").write_bytes(data[: len(data) // 2])
    with pytest.raises(IngestError, match=r"^rec_1\.mcap: file ends inside a record"):
        ingest_log(bag, campaign, tmp_path / "out")
    r = inspect_log(bag)
    assert r["damage"] is not None and r["damage"]["what"].startswith("rec_1.mcap: ")
    res = ingest_log(bag, campaign, tmp_path / "rec-out", recover=True)
    assert res.summary["recovered"] is not None


def test_the_manifest_names_a_bag_as_a_log(tmp_path: Path, campaign: Campaign) -> None:
    _bag(tmp_path, campaign, [1.5])
    path = tmp_path / "campaign.toml"
    base = path.read_text()
    path.write_text(base + '\n[[calibration]]\nname = "cal-1"\nlog = "rec"\n')
    c = load_campaign(path)
    assert c.calibrations[0].log == (tmp_path / "rec").resolve()
    (tmp_path / "empty").mkdir()
    path.write_text(base + '\n[[calibration]]\nname = "cal-1"\nlog = "empty"\n')
    with pytest.raises(ConfigError, match="calibration.*log.*without metadata.yaml"):
        load_campaign(path)
    assert CliRunner().invoke(main, ["inspect", str(tmp_path / "empty")]).exit_code == 2
