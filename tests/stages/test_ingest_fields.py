"""Ingest of other message layouts: one FluidPressure topic per module in hPa, and a custom
ring message, by the manifest's [topics.fields] (docs/ingest.md, docs/manifest.md)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
from logs import HEADER_DEF, POSE_MSG, T0_NS, LogSpec, records, write_campaign

from pipeline.config import Campaign, load_campaign
from pipeline.stages.ingest import ingest_log
from pipeline.stages.ingest.inspect import inspect_log

FLUID = "std_msgs/Header header\nfloat64 fluid_pressure\nfloat64 variance\n" + HEADER_DEF
CUSTOM = (
    "std_msgs/Header header\nReading[] readings\n"
    "================================================================================\n"
    "MSG: my_lab_msgs/Reading\nfloat32 value\nbool ok\n" + HEADER_DEF
)
MODULES = [f"/ll/front/p{k + 1}" for k in range(4)]


def _campaign(tmp_path: Path) -> Campaign:
    write_campaign(tmp_path, rings={"front": 4, "aft": 3})
    path = tmp_path / "campaign.toml"
    path.write_text(
        path.read_text()
        + "\n[topics.fields.rings.front]\n"
        + "module_topics = ["
        + ", ".join(f'"{t}"' for t in MODULES)
        + "]\n"
        + 'values = "fluid_pressure"\nstamp = "header"\nunit = "hPa"\n'
        + '\n[topics.fields.rings.aft]\nvalues = "readings[].value"\nvalid = "readings[].ok"\n'
        + 'stamp = "header"\nunit = "Pa"\n'
    )
    return load_campaign(path, check_logs=False)


def _stamp(t_ns: int) -> dict[str, Any]:
    return {
        "stamp": {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000},
        "frame_id": "",
    }


def _write(
    path: Path, c: Campaign, window: tuple[float, float] = (-np.inf, np.inf)
) -> dict[str, np.ndarray]:
    """Front: one topic per module, stamps jittered by up to 1 ms, values = -counts / 100 hPa
    (negative: no rails for a pressure unit), module 3 NaN over 1..1.5 s; aft: custom readings
    [Pa], module 2 flagged not ok over 2..2.2 s. Returns the expected values per ring.
    ``window``: only the samples in [a, b) s (the same draws: one part of a split bag)."""
    from mcap_ros2.writer import Writer

    rng = np.random.default_rng(3)
    expected: dict[str, list[list[float]]] = {"front": [], "aft": []}
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=8 * 1024)
        fluid = w.register_msgdef("sensor_msgs/msg/FluidPressure", FLUID)
        custom = w.register_msgdef("my_lab_msgs/msg/Ring", CUSTOM)
        pose = w.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_MSG)
        for t_ns, key, f in records(LogSpec(plate_hz=0, controller_hz=0, events=[]), c):
            t_s = (t_ns - T0_NS) / 1e9
            if not window[0] <= t_s < window[1]:
                if key == "front":  # the draws of the whole log
                    for _ in MODULES:
                        rng.integers(0, 1_000_000)
                continue
            if key == "front":
                row = []
                for k, topic in enumerate(MODULES):
                    v = -f["counts"][k] / 100.0
                    v = float("nan") if k == 2 and 1.0 <= t_s < 1.5 else v
                    row.append(v)
                    ts = t_ns + int(rng.integers(0, 1_000_000))
                    msg = {"header": _stamp(ts), "fluid_pressure": v, "variance": 0.0}
                    w.write_message(topic, fluid, msg, log_time=ts, publish_time=ts)
                expected["front"].append(row)
            elif key == "aft":
                ok = [not (k == 1 and 2.0 <= t_s < 2.2) for k in range(3)]
                vals = [float(x) for x in f["counts"]]
                readings = [{"value": v, "ok": o} for v, o in zip(vals, ok, strict=True)]
                msg = {"header": _stamp(t_ns), "readings": readings}
                w.write_message("/lateral_line/aft", custom, msg, log_time=t_ns, publish_time=t_ns)
                expected["aft"].append(
                    [v if o else float("nan") for v, o in zip(vals, ok, strict=True)]
                )
            elif key == "pose":
                msg = {
                    "header": _stamp(t_ns),
                    "pose": {
                        "position": dict(zip("xyz", f["pos"], strict=True)),
                        "orientation": dict(zip("xyzw", f["q"], strict=True)),
                    },
                }
                w.write_message("/mocap/pose", pose, msg, log_time=t_ns, publish_time=t_ns)
        w.finish()
    return {k: np.array(v) for k, v in expected.items()}


def test_module_topics_and_custom_layout_are_ingested(tmp_path: Path) -> None:
    c = _campaign(tmp_path)
    expected = _write(tmp_path / "a.mcap", c)
    res = ingest_log(tmp_path / "a.mcap", c, tmp_path / "out")
    front = pq.read_table(tmp_path / "out" / "front.parquet").to_pandas()
    aft = pq.read_table(tmp_path / "out" / "aft.parquet").to_pandas()
    got_f = front[[f"m{k + 1}_counts" for k in range(4)]].to_numpy()
    got_a = aft[[f"m{k + 1}_counts" for k in range(3)]].to_numpy()
    assert got_f.shape == expected["front"].shape  # one ring sample per sweep, none split
    assert np.array_equal(got_f, expected["front"], equal_nan=True)
    assert np.allclose(got_a, expected["aft"], equal_nan=True, atol=1e-3)  # float32 values
    st = res.summary["streams"]["front"]
    assert st["n_messages"] == 4 * len(front) and st["topic"] == ", ".join(MODULES)
    kinds = {(f["ring"], f["module"], f["kind"]) for f in res.summary["failures"]}
    assert kinds == {("front", 3, "silent"), ("aft", 2, "silent")}  # no rails: pressure units
    assert res.summary["other_topics"] == {}


def test_inspect_suggests_the_mapping(tmp_path: Path) -> None:
    c = _campaign(tmp_path)
    _write(tmp_path / "a.mcap", c)
    text = inspect_log(tmp_path / "a.mcap")["suggested_fields"]
    assert 'pose = "/mocap/pose"' in text
    assert "[topics.fields.rings.aft]" in text
    assert 'values = "readings[].value"' in text and 'valid = "readings[].ok"' in text
    assert "module_topics = [" + ", ".join(f'"{t}"' for t in MODULES) + "]" in text
    assert 'values = "fluid_pressure"' in text and 'stamp = "header"' in text
    assert "[topics.fields.pose]" not in text  # PoseStamped is the default layout


def test_a_trial_log_with_its_own_layout_is_ingested_by_it(tmp_path: Path) -> None:
    """The campaign's layout is another driver's (one Float32MultiArray per ring, in the same
    units); the trial's ``[trial.topics]`` names this log's: ingest reads the log by it, and
    the campaign's layout refuses the log (docs/manifest.md "A log with its own layout")."""
    import pytest

    from pipeline.errors import IngestError

    c = _campaign(tmp_path)
    expected = _write(tmp_path / "a.mcap", c)
    own = (tmp_path / "campaign.toml").read_text().split("\n[topics.fields.rings.front]")[1]
    own = "[trial.topics.fields.rings.front]" + own.replace(
        "[topics.fields.rings.aft]", "[trial.topics.fields.rings.aft]"
    )
    default = (
        '\n[topics.fields.rings.front]\nvalues = "data"\nstamp = "log"\nunit = "hPa"\n'
        '\n[topics.fields.rings.aft]\nvalues = "data"\nstamp = "log"\nunit = "Pa"\n'
    )
    head = (tmp_path / "campaign.toml").read_text().split("\n[topics.fields.rings.front]")[0]
    entries = (
        '\n[[calibration]]\nname = "cal"\nlog = "a.mcap"\n'
        '\n[calibration.topics.fields.rings.front]\nvalues = "fluid_pressure"\n'
        "module_topics = [" + ", ".join(f'"{t}"' for t in MODULES) + "]\n"
    )
    trial = '\n[[trial]]\nname = "t"\nlog = "a.mcap"\ncalibration = "cal"\n\n'
    path = tmp_path / "campaign.toml"
    # the calibration's and the trial's tables differ (stamp): one log, two layouts refused
    from pipeline.errors import ConfigError

    path.write_text(head + default + entries + trial + own)
    with pytest.raises(ConfigError, match="reads the log of calibration 'cal' with another"):
        load_campaign(path)
    entries = '\n[[calibration]]\nname = "cal"\nlog = "cal.mcap"\n'
    (tmp_path / "cal.mcap").write_bytes((tmp_path / "a.mcap").read_bytes())
    path.write_text(head + default + entries + trial + own)
    campaign = load_campaign(path)
    res = ingest_log(tmp_path / "a.mcap", campaign, tmp_path / "out")
    front = pq.read_table(tmp_path / "out" / "front.parquet").to_pandas()
    got_f = front[[f"m{k + 1}_counts" for k in range(4)]].to_numpy()
    assert np.array_equal(got_f, expected["front"], equal_nan=True)
    assert res.summary["streams"]["front"]["topic"] == ", ".join(MODULES)
    # a copy of the log under the campaign's own layout: refused, naming file, topic, time
    with pytest.raises(IngestError, match="cal.mcap: topic /lateral_line/aft: .data.: field"):
        ingest_log(tmp_path / "cal.mcap", campaign, tmp_path / "out2")


def test_a_split_bag_of_fluid_pressure_modules_ingests_as_one_file(tmp_path: Path) -> None:
    """A ``ros2 bag record`` directory of one FluidPressure topic per module, split in three
    files (one cut inside the silent stretch of module 3, one just after a sample; each
    sweep's messages in one file), listed out of order, ingests exactly as the single file:
    the merged samples do not depend on the split (docs/ingest.md "rosbag2 directories")."""
    from test_rosbag2 import _metadata

    from pipeline.io.rosbag2 import open_scan

    c = _campaign(tmp_path)
    _write(tmp_path / "a.mcap", c)
    ingest_log(tmp_path / "a.mcap", c, tmp_path / "whole")
    bag = tmp_path / "rec"
    bag.mkdir()
    edges = [-np.inf, 1.2, 2.1005, np.inf]
    names = [f"rec_{i}.mcap" for i in range(3)]
    for name, a, b in zip(names, edges[:-1], edges[1:], strict=True):
        _write(bag / name, c, (a, b))
    counts: dict[str, int] = {}
    for name in names:
        scan = open_scan(bag / name)
        for batch in scan:
            for cid, (_t, payloads) in batch.messages.items():
                topic = scan.channels[cid].topic
                counts[topic] = counts.get(topic, 0) + len(payloads)
    (bag / "metadata.yaml").write_text(_metadata([names[2], names[0], names[1]], counts))
    ingest_log(bag, c, tmp_path / "bag")
    for ring in ("front", "aft", "pose"):
        whole = pq.read_table(tmp_path / "whole" / f"{ring}.parquet").to_pandas()
        split = pq.read_table(tmp_path / "bag" / f"{ring}.parquet").to_pandas()
        assert split.equals(whole), ring
    assert len(pq.read_table(tmp_path / "bag" / "front.parquet")) > 500
