"""Ingest: round trips in both encodings, time rules, failures, damage, recovery, alignment."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from logs import (
    T0_NS,
    LogSpec,
    true_attitude,
    true_counts,
    true_y,
    write_campaign,
    write_json_log,
    write_ros2_log,
)
from mcap.reader import make_reader
from mcap.writer import CompressionType

from pipeline.cli import main
from pipeline.errors import IngestError
from pipeline.io.parquet import SortingWriter
from pipeline.physics import attitude
from pipeline.stages.ingest import ingest_log, stream_schema
from pipeline.stages.ingest.aligned import ALIGNED_SCHEMA


def _table(path: Path) -> dict[str, np.ndarray]:
    t = pq.read_table(path)
    return {n: np.asarray(t.column(n).to_pylist()) for n in t.column_names}


def _cli(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.stderr


@pytest.fixture
def campaign(tmp_path: Path):
    raw = tmp_path / "raw"  # outputs under tmp_path stay outside the raw folder
    raw.mkdir()
    return write_campaign(raw)


# --- round trips ------------------------------------------------------------------------------


@pytest.mark.parametrize("encoding", ["json", "ros2"])
def test_round_trip(tmp_path: Path, campaign, encoding: str) -> None:
    spec = LogSpec(silent={("ring1", 2): (1.0, 1.5)})
    log = tmp_path / "a.mcap"
    n = (write_json_log if encoding == "json" else write_ros2_log)(log, campaign, spec)
    out = tmp_path / "out"
    res = ingest_log(log, campaign, out)
    assert res.summary["n_messages"] == n
    names = {p.name for p in out.iterdir()}
    assert names == {
        "ring1.parquet",
        "ring2.parquet",
        "pose.parquet",
        "plate.parquet",
        "controller.parquet",
        "events.parquet",
        "aligned.parquet",
        "ingest.json",
    }
    ring = _table(out / "ring1.parquet")
    assert (
        pq.read_schema(out / "ring1.parquet").names
        == stream_schema("ring", campaign.vehicle.rings[0]).names
    )
    t_s = (ring["t_ns"] - T0_NS) / 1e9
    assert ring["t_ns"].size == 800 and np.all(np.diff(ring["t_ns"]) > 0)
    for k in range(6):
        want = true_counts(t_s, k)
        got = ring[f"m{k + 1}_counts"].astype(float)
        if k == 2:
            silent = (t_s >= 1.0) & (t_s < 1.5)
            assert np.all(np.isnan(got[silent]))
            want[silent] = np.nan
        np.testing.assert_array_equal(got, want)
    pose = _table(out / "pose.parquet")
    np.testing.assert_allclose(pose["y_m"], true_y((pose["t_ns"] - T0_NS) / 1e9), atol=1e-12)
    assert set(pose["frame_id"]) == {"mocap"}
    ctrl = _table(out / "controller.parquet")
    assert set(ctrl["mode"]) == {"pid", "llff"}
    ev = _table(out / "events.parquet")
    assert list(ev["label"]) == ["quiet_start"] and ev["t_ns"][0] == T0_NS + 500_000_000
    plate = _table(out / "plate.parquet")
    tp = (plate["t_ns"] - T0_NS) / 1e9
    np.testing.assert_allclose(plate["position_m"], 0.02 * np.sin(2 * np.pi * tp), atol=1e-12)
    summary = json.loads((out / "ingest.json").read_text())
    fails = [f for f in summary["failures"] if f["ring"] == "ring1"]
    assert fails == [
        {
            "ring": "ring1",
            "module": 3,
            "kind": "silent",
            "t_start_ns": T0_NS + 1_000_000_000,
            "t_end_ns": T0_NS + 1_495_000_000,
        }
    ]
    assert summary["streams"]["pose"]["rate_hz"] == pytest.approx(120.0, rel=1e-6)
    assert len(summary["input_sha256"]) == 64


def test_json_and_ros2_give_the_same_tables(tmp_path: Path, campaign) -> None:
    write_json_log(tmp_path / "j.mcap", campaign)
    write_ros2_log(tmp_path / "r.mcap", campaign)
    ingest_log(tmp_path / "j.mcap", campaign, tmp_path / "oj")
    ingest_log(tmp_path / "r.mcap", campaign, tmp_path / "or")
    for name in ("ring1.parquet", "ring2.parquet", "pose.parquet", "aligned.parquet"):
        a = pq.read_table(tmp_path / "oj" / name)
        b = pq.read_table(tmp_path / "or" / name)
        assert a.schema == b.schema and a.to_pandas().equals(b.to_pandas()), name


def test_rail_failure_interval(tmp_path: Path, campaign) -> None:
    spec = LogSpec(rail={("ring2", 0): (2.0, 2.5)})
    write_json_log(tmp_path / "a.mcap", campaign, spec)
    s = ingest_log(tmp_path / "a.mcap", campaign, tmp_path / "o").summary
    assert s["failures"] == [
        {
            "ring": "ring2",
            "module": 1,
            "kind": "rail",
            "t_start_ns": T0_NS + 2_000_000_000,
            "t_end_ns": T0_NS + 2_495_000_000,
        }
    ]
    assert any("module 1 at an ADC rail" in p for p in s["problems"])


# --- time rules -------------------------------------------------------------------------------


def test_out_of_order_and_duplicates(tmp_path: Path, campaign) -> None:
    spec = LogSpec(shuffle=8, duplicate_every=10)
    write_json_log(tmp_path / "a.mcap", campaign, spec)
    s = ingest_log(tmp_path / "a.mcap", campaign, tmp_path / "o").summary
    ring = _table(tmp_path / "o" / "ring1.parquet")
    assert np.all(np.diff(ring["t_ns"]) > 0) and ring["t_ns"].size == 800
    assert s["streams"]["ring1"]["duplicates"] == 80
    assert s["streams"]["ring1"]["out_of_order"] > 0
    assert s["streams"]["ring1"]["n_messages"] == 880
    al = _table(tmp_path / "o" / "aligned.parquet")
    np.testing.assert_array_equal(al["t_ns"][al["ring"] == "ring1"], ring["t_ns"])


def test_log_time_when_no_timestamp(tmp_path: Path, campaign) -> None:
    write_json_log(tmp_path / "a.mcap", campaign, LogSpec(with_timestamps=False))
    ingest_log(tmp_path / "a.mcap", campaign, tmp_path / "o")
    ring = _table(tmp_path / "o" / "ring1.parquet")
    assert ring["t_ns"][0] == T0_NS + 1000  # the builder's log_time is stamp + 1 us


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.integers(0, 400), min_size=1, max_size=300),
    st.integers(4, 64),
    st.integers(1, 40),
)
def test_sorting_writer_sorts_and_dedups(tmp_path_factory, ts: list[int], cap: int, step: int):
    path = tmp_path_factory.mktemp("sw") / "x.parquet"
    w = SortingWriter(path, stream_schema("plate"), capacity=cap)
    t = np.asarray(ts, dtype=np.int64)
    for i in range(0, t.size, step):
        w.push({"t_ns": t[i : i + step], "position_m": t[i : i + step].astype(float)})
    w.close()
    got = pq.read_table(path).column("t_ns").to_pylist()
    assert got == sorted(set(ts))
    assert w.duplicates == len(ts) - len(set(ts))
    assert w.out_of_order == sum(1 for i, x in enumerate(ts) if i and x < max(ts[:i]))


# --- contract errors and optional streams -----------------------------------------------------


def test_counts_length_mismatch_names_topic_and_time(tmp_path: Path, campaign) -> None:
    write_json_log(tmp_path / "a.mcap", campaign, LogSpec(bad_counts_at_s=1.0))
    code, err = _cli(
        "ingest",
        str(tmp_path / "a.mcap"),
        "--campaign",
        str(campaign.manifest_path),
        "--output",
        str(tmp_path / "o"),
    )
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    assert "a.mcap" in err and "/lateral_line/ring1" in err
    assert f"t = {T0_NS + 1_000_000_000} ns" in err and "7 values" in err
    assert not (tmp_path / "o").exists()


def test_ros2_counts_length_mismatch(tmp_path: Path, campaign) -> None:
    write_ros2_log(tmp_path / "a.mcap", campaign, LogSpec(bad_counts_at_s=2.0))
    with pytest.raises(IngestError, match=r"/lateral_line/ring1: counts has 7 values.*t = "):
        ingest_log(tmp_path / "a.mcap", campaign, tmp_path / "o")


def test_missing_optional_streams_are_kept_in_the_sidecar_not_printed(
    tmp_path: Path, campaign
) -> None:
    """An absent optional topic is a minor warning (docs/cli.md "Warnings"): in ingest.json,
    not on the terminal."""
    write_json_log(tmp_path / "a.mcap", campaign, LogSpec(plate_hz=0, controller_hz=0, events=[]))
    code, err = _cli(
        "ingest",
        str(tmp_path / "a.mcap"),
        "--campaign",
        str(campaign.manifest_path),
        "--output",
        str(tmp_path / "o"),
    )
    assert code == 0, err
    assert "/wave_generator/plate" not in err and "/events" not in err
    s = json.loads((tmp_path / "o" / "ingest.json").read_text())
    absent = [w for w in s["warnings"] if "is absent" in w]
    assert any("/wave_generator/plate" in w for w in absent), s["warnings"]
    assert any("/events" in w for w in absent), s["warnings"]
    assert not s["streams"]["plate"]["present"]
    al = _table(tmp_path / "o" / "aligned.parquet")
    assert not al["plate_valid"].any() and not al["controller_valid"].any()
    assert al["pose_valid"].sum() > 0


@pytest.mark.parametrize("missing", ["pose", "ring"])
def test_missing_required_stream_is_an_error(tmp_path: Path, missing: str) -> None:
    if missing == "pose":
        c = write_campaign(tmp_path)
        write_json_log(tmp_path / "a.mcap", c, LogSpec(pose_hz=0))
        want = "/mocap/pose"
    else:
        c3 = write_campaign(tmp_path, rings={"ring1": 6, "ring2": 6, "ring3": 4})
        c = write_campaign(tmp_path)  # the log has two rings only
        write_json_log(tmp_path / "a.mcap", c)
        c = c3
        want = "/lateral_line/ring3"
    with pytest.raises(IngestError, match=f"a.mcap: required topic {want}"):
        ingest_log(tmp_path / "a.mcap", c, tmp_path / "o")
    assert not (tmp_path / "o").exists()


# --- alignment --------------------------------------------------------------------------------


def _check_attitude(out: Path, world_up, tol: float = 2e-4) -> None:
    al = _table(out / "aligned.parquet")
    ok = al["pose_valid"].astype(bool)
    assert ok.mean() > 0.95
    t_s = (al["t_ns"][ok] - T0_NS) / 1e9
    roll, pitch, yaw = true_attitude(t_s)
    np.testing.assert_allclose(al["roll_rad"][ok], roll, atol=tol)
    np.testing.assert_allclose(al["pitch_rad"][ok], pitch, atol=tol)
    g = np.stack([al["gx"][ok], al["gy"][ok], al["gz"][ok]], axis=1).astype(float)
    np.testing.assert_allclose(g, attitude.gravity_from_roll_pitch(roll, pitch), atol=tol)
    q = np.stack([al[c][ok] for c in ("qx", "qy", "qz", "qw")], axis=1).astype(float)
    q_true = attitude.quaternion_from_roll_pitch_yaw(roll, pitch, yaw, world_up)
    dots = np.abs(np.einsum("ij,ij->i", q, q_true))
    assert np.all(dots > 1 - 1e-7)
    np.testing.assert_allclose(al["y_m"][ok], true_y(t_s), atol=1e-4)
    assert list(pq.read_schema(out / "aligned.parquet").names) == ALIGNED_SCHEMA.names


def test_alignment_matches_analytic_attitude(tmp_path: Path) -> None:
    # rigid body defined with other axes: body_in_rigid_body must be applied
    bir = (0.0, 0.0, np.sin(0.3), np.cos(0.3))
    c = write_campaign(tmp_path, body_in_rigid_body=bir)
    write_json_log(tmp_path / "a.mcap", c)
    ingest_log(tmp_path / "a.mcap", c, tmp_path / "o")
    _check_attitude(tmp_path / "o", (0.0, 0.0, 1.0))


def test_y_up_mocap_and_custom_topics(tmp_path: Path) -> None:
    topics = {
        "pose": "/vicon/hull",
        "plate": "/wavemaker/pos",
        "controller": "/ctl",
        "events": "/marks",
        "rings": {"bow": "/ll/front", "stern": "/ll/back"},
    }
    c = write_campaign(
        tmp_path, rings={"bow": 5, "stern": 7}, world_up=(0.0, 1.0, 0.0), topics=topics
    )
    write_ros2_log(tmp_path / "a.mcap", c)
    s = ingest_log(tmp_path / "a.mcap", c, tmp_path / "o").summary
    assert s["streams"]["bow"]["topic"] == "/ll/front" and s["warnings"] == []
    assert (tmp_path / "o" / "stern.parquet").exists()
    assert len(pq.read_schema(tmp_path / "o" / "stern.parquet").names) == 8
    _check_attitude(tmp_path / "o", (0.0, 1.0, 0.0))


def test_pose_gaps_and_span_are_never_bridged(tmp_path: Path) -> None:
    c = write_campaign(tmp_path, max_gap_s=0.1)
    spec = LogSpec(pose_start_s=0.5, pose_end_s=3.5, pose_gap_s=(2.0, 2.3), bad_quaternion_every=50)
    write_json_log(tmp_path / "a.mcap", c, spec)
    s = ingest_log(tmp_path / "a.mcap", c, tmp_path / "o").summary
    al = _table(tmp_path / "o" / "aligned.parquet")
    t_s = (al["t_ns"] - T0_NS) / 1e9
    ok = al["pose_valid"].astype(bool)
    last_pose = 3.5 - 1 / 120 - 1e-9
    assert not ok[t_s < 0.5].any() and not ok[t_s > last_pose + 1e-6].any()
    assert not ok[(t_s > 2.0) & (t_s < 2.29)].any()
    assert ok[(t_s > 0.6) & (t_s < 1.9)].all()  # single zero quaternions are bridged
    assert np.isnan(al["roll_rad"][~ok]).all()
    assert s["streams"]["pose"]["invalid_quaternions"] == len(range(0, 324, 50))
    assert any("quaternion" in p for p in s["problems"])
    assert s["streams"]["pose"]["gaps"]["count"] >= 1


# --- damaged input ----------------------------------------------------------------------------


@pytest.fixture(scope="module", params=["zstd", "none"])
def good_log(tmp_path_factory, request):
    d = tmp_path_factory.mktemp("good")
    c = write_campaign(d)
    comp = CompressionType.ZSTD if request.param == "zstd" else CompressionType.NONE
    # uncompressed: a few large chunks, so salvaging a torn chunk's records is what counts
    size = 4096 if request.param == "zstd" else 96 * 1024
    n = write_json_log(d / "good.mcap", c, LogSpec(duration_s=3.0), size, comp)
    return d, c, n


def _damaged(d: Path, name: str, data: bytes) -> Path:
    p = d / name
    p.write_bytes(data)
    return p


def _chunk_offsets(path: Path) -> list[tuple[int, int, int]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [
        (ci.chunk_start_offset, ci.chunk_length, ci.message_end_time)
        for ci in summary.chunk_indexes
    ]


@pytest.mark.parametrize(
    "case",
    ["empty", "magic", "cut10", "cut50", "cut90", "cut-1", "flip-chunk", "flip-late", "text"],
)
def test_damaged_file_matrix(tmp_path: Path, good_log, case: str) -> None:
    d, c, _ = good_log
    data = (d / "good.mcap").read_bytes()
    chunks = _chunk_offsets(d / "good.mcap")
    if case == "empty":
        bad = b""
    elif case == "magic":
        bad = b"\x89MCAX0\r\n" + data[8:]
    elif case == "text":
        bad = b"timestamp,counts\n1,2\n"
    elif case.startswith("cut"):
        frac = int(case[3:])
        bad = data[:-1] if frac == -1 else data[: len(data) * frac // 100]
    else:
        start, length, _ = chunks[0] if case == "flip-chunk" else chunks[-2]
        pos = start + length // 2
        bad = data[:pos] + bytes([data[pos] ^ 0x5A]) + data[pos + 1 :]
    log = _damaged(tmp_path, f"{case}.mcap", bad)
    out = tmp_path / "out"
    code, err = _cli("ingest", str(log), "--campaign", str(c.manifest_path), "--output", str(out))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("llpipe: error: "), err
    assert f"{case}.mcap" in lines[0]
    assert "Traceback" not in err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == [f"{case}.mcap"]  # no temporary left


@pytest.mark.parametrize("frac", [0.3, 0.62, 0.95])
def test_recover_salvages_messages_before_the_cut(tmp_path: Path, good_log, frac: float) -> None:
    d, c, n = good_log
    data = (d / "good.mcap").read_bytes()
    cut = int(len(data) * frac)
    # messages that precede the cut: everything in chunks starting before it (upper bound)
    ends = [e for s, _, e in _chunk_offsets(d / "good.mcap") if s < cut]
    with open(d / "good.mcap", "rb") as f:
        before = sum(1 for _, _, m in make_reader(f).iter_messages() if m.log_time <= max(ends))
    log = _damaged(tmp_path, "cut.mcap", data[:cut])
    code, err = _cli(
        "ingest",
        str(log),
        "--campaign",
        str(c.manifest_path),
        "--output",
        str(tmp_path / "o"),
        "--recover",
    )
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "ingest.json").read_text())
    salvaged = s["recovered"]["messages_salvaged"]
    assert 0.9 * before <= salvaged <= before
    assert "recovered" in err and "lost" in err
    assert any("damaged log" in p for p in s["problems"])


def test_recover_skips_a_chunk_with_a_bad_crc(tmp_path: Path, good_log) -> None:
    d, c, n = good_log
    data = bytearray((d / "good.mcap").read_bytes())
    start, length, _ = _chunk_offsets(d / "good.mcap")[2]
    data[start + length - 3] ^= 0xFF
    log = _damaged(tmp_path, "flip.mcap", bytes(data))
    s = ingest_log(log, c, tmp_path / "o", recover=True).summary
    assert 0.5 * n < s["n_messages"] < n
    assert s["recovered"]["messages_in_summary"] == n
    assert s["recovered"]["chunks_dropped_crc"] == 1
    lost = n - s["n_messages"]
    assert any(f"{lost} of {n} messages lost" in p for p in s["problems"])


@pytest.mark.parametrize("opcode", [0x86, 0x07])
def test_recover_reports_a_chunk_lost_to_a_damaged_opcode(
    tmp_path: Path, good_log, opcode: int
) -> None:
    """Issue 17 gap 1: a chunk whose opcode byte is damaged is skipped as an unknown (0x86:
    private) or a harmless (0x07: message index) record; recover mode must still count every
    message the summary lists, per topic, and say so (no silent loss, no "absent" topic)."""
    d, c, n = good_log
    data = bytearray((d / "good.mcap").read_bytes())
    start, _length, _ = _chunk_offsets(d / "good.mcap")[1]
    with open(d / "good.mcap", "rb") as f:
        reader = make_reader(f)
        ci = reader.get_summary().chunk_indexes[1]  # type: ignore[union-attr]
        in_chunk: dict[str, int] = {}
        for _s, ch, m in reader.iter_messages():
            if ci.message_start_time <= m.log_time <= ci.message_end_time:
                in_chunk[ch.topic] = in_chunk.get(ch.topic, 0) + 1
    data[start] = opcode
    log = _damaged(tmp_path, "op.mcap", bytes(data))
    with pytest.raises(IngestError, match="summary lists"):
        ingest_log(log, c, tmp_path / "strict")
    code, err = _cli(
        "ingest",
        str(log),
        "--campaign",
        str(c.manifest_path),
        "--output",
        str(tmp_path / "o"),
        "--recover",
    )
    assert code == 0, err
    s = json.loads((tmp_path / "o" / "ingest.json").read_text())
    rec = s["recovered"]
    assert rec is not None
    lost = n - s["n_messages"]
    assert lost > 0 and rec["messages_lost"] == lost and rec["messages_in_summary"] == n
    by_topic = rec["messages_lost_by_topic"]
    assert sum(by_topic.values()) == lost
    # chunks are split by time, so the lost messages are the ones whose log time falls in it
    # (a message at a boundary time may sit in the neighbouring chunk)
    for topic, k in by_topic.items():
        assert 0 < k <= in_chunk[topic]
    assert any(f"{lost} of {n} messages lost" in p for p in s["problems"])
    assert f"of {n} messages" in err and "lost" in err
    assert not any("absent" in w for w in s["warnings"])


def test_a_required_topic_lost_to_damage_says_so(tmp_path: Path) -> None:
    c = write_campaign(tmp_path)
    log = tmp_path / "a.mcap"
    write_json_log(log, c, LogSpec(duration_s=1.0), 1 << 20, CompressionType.NONE)
    data = bytearray(log.read_bytes())
    for start, _l, _e in _chunk_offsets(log):
        data[start] = 0x86  # every chunk: only unchunked records survive, i.e. none
    bad = _damaged(tmp_path, "bad.mcap", bytes(data))
    with pytest.raises(IngestError, match=r"has no messages \(the summary lists \d+, all lost"):
        ingest_log(bad, c, tmp_path / "o", recover=True)


def test_output_replaced_only_on_success(tmp_path: Path, good_log) -> None:
    d, c, _ = good_log
    out = tmp_path / "o"
    ingest_log(d / "good.mcap", c, out)
    before = (out / "ingest.json").read_bytes()
    bad = _damaged(tmp_path, "bad.mcap", (d / "good.mcap").read_bytes()[:5000])
    with pytest.raises(IngestError):
        ingest_log(bad, c, out)
    assert (out / "ingest.json").read_bytes() == before
    again = ingest_log(d / "good.mcap", c, tmp_path / "o2")
    assert (tmp_path / "o2" / "ingest.json").read_bytes() == before
    assert again.summary["log"] == "good.mcap"


def test_long_disorder_falls_back_to_a_full_sort(tmp_path: Path, campaign, monkeypatch) -> None:
    import pipeline.stages.ingest as stage

    spec = LogSpec(shuffle=600, duplicate_every=7)  # disorder across several chunks
    write_json_log(tmp_path / "a.mcap", campaign, spec)
    ref = ingest_log(tmp_path / "a.mcap", campaign, tmp_path / "ref").summary
    made: list[SortingWriter] = []

    def small_writer(*args, **kwargs):
        made.append(SortingWriter(*args, capacity=8, **kwargs))
        return made[-1]

    monkeypatch.setattr(stage, "SortingWriter", small_writer)
    small = ingest_log(tmp_path / "a.mcap", campaign, tmp_path / "small").summary
    assert any(w.resorted for w in made)
    assert small["streams"] == ref["streams"]
    assert small["failures"] == ref["failures"]
    for name in ("ring1.parquet", "pose.parquet", "aligned.parquet"):
        a = pq.read_table(tmp_path / "ref" / name).to_pandas()
        b = pq.read_table(tmp_path / "small" / name).to_pandas()
        assert a.equals(b), name


def test_ingest_path_imports_no_heavy_modules(tmp_path: Path, campaign) -> None:
    import subprocess
    import sys

    write_json_log(tmp_path / "a.mcap", campaign, LogSpec(duration_s=1.0))
    code = (
        "import sys; from pipeline.cli import main\n"
        f"sys.argv = ['llpipe', 'ingest', {str(tmp_path / 'a.mcap')!r}, '--campaign', "
        f"{str(campaign.manifest_path)!r}, '--output', {str(tmp_path / 'o')!r}]\n"
        "try:\n    main()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        "heavy = [m for m in ('pandas', 'scipy', 'matplotlib') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    root = Path(__file__).resolve().parents[2]
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=False
    )
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "o" / "aligned.parquet").exists()


# --- stuck modules ----------------------------------------------------------------------------


def _ring_file(path: Path, n: int = 2400, rate_hz: float = 200.0) -> tuple[np.ndarray, Path]:
    import pyarrow as pa

    rng = np.random.default_rng(5)
    t = T0_NS + (np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    counts = np.round(2048 + rng.normal(0, 3, (n, 6)))
    counts[600:1600, 2] = 2051.0  # module 3 stuck from 3 s to 8 s
    counts[200:2400, 4] = 4095.0  # module 5 at the rail: a rail failure, not a stuck one
    cols = {"t_ns": pa.array(t)} | {f"m{k + 1}_counts": pa.array(counts[:, k]) for k in range(6)}
    pq.write_table(pa.table(cols), path)
    return t, path


@pytest.mark.parametrize("batch_rows", [97, 1000, 65536])
def test_stuck_module_found_across_batch_boundaries(
    tmp_path: Path, campaign, batch_rows: int
) -> None:
    from pipeline.stages.ingest import stuck_failures

    t, path = _ring_file(tmp_path / "ring1.parquet")
    ring = campaign.vehicle.rings[0]
    found = stuck_failures(path, ring, 2.0, batch_rows=batch_rows)
    assert found == [
        {
            "ring": ring.name,
            "module": 3,
            "kind": "stuck",
            "t_start_ns": int(t[600]),
            "t_end_ns": int(t[1599]),
        }
    ]
    assert stuck_failures(path, ring, 6.0, batch_rows=batch_rows) == []  # 5 s < window


# --- streams held in memory -------------------------------------------------------------------


@pytest.mark.parametrize("budget", [0, 30_000])
def test_streams_held_in_memory_give_the_files_outputs(
    tmp_path: Path, campaign, monkeypatch, budget: int
) -> None:
    """Every output is byte for byte the same whether the statistics, the stuck check and
    the alignment read the streams from memory or, over the budget (from the start, or once
    it is exceeded in the middle of the log), from their files."""
    import pipeline.stages.ingest as stage

    spec = LogSpec(
        duration_s=6.0,
        shuffle=40,
        duplicate_every=9,
        bad_quaternion_every=13,
        pose_gap_s=(2.0, 3.5),
        silent={("ring1", 2): (1.0, 1.5)},
        events=[(0.5, "quiet_start"), (0.5, "other"), (4.0, "quiet_end")],
    )
    write_json_log(tmp_path / "a.mcap", campaign, spec)
    reads: list[Path] = []
    real = stage.iter_batches

    def counted(path, *args, **kwargs):
        reads.append(Path(path))
        return real(path, *args, **kwargs)

    monkeypatch.setattr(stage, "iter_batches", counted)
    ingest_log(tmp_path / "a.mcap", campaign, tmp_path / "held")
    assert reads == []  # a small log: nothing read back
    monkeypatch.setattr(stage, "HELD_BYTES", budget)
    ingest_log(tmp_path / "a.mcap", campaign, tmp_path / "files")
    assert reads
    names = sorted(p.name for p in (tmp_path / "held").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "files").iterdir())
    for n in names:
        assert (tmp_path / "held" / n).read_bytes() == (tmp_path / "files" / n).read_bytes(), n


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.integers(0, 40), min_size=0, max_size=5),
    st.sampled_from([1, 7, 16384]),
    st.sampled_from([None, ["t_ns"], ["mode", "t_ns"]]),
)
def test_held_rows_read_as_the_file_reads(
    tmp_path_factory, blocks: list[int], batch_size: int, columns: list[str] | None
) -> None:
    from pipeline.io.parquet import RowGroupWriter, iter_batches
    from pipeline.stages.ingest import _Held

    path = tmp_path_factory.mktemp("held") / "controller.parquet"
    schema = stream_schema("controller")
    writer = RowGroupWriter(path, schema)
    held = _Held()
    add = held.hold(path, schema)
    t0 = 0
    for n in blocks:
        cols = {
            "t_ns": np.arange(t0, t0 + n),
            "mode": np.array(["pid", "llff", "é"] * n, dtype=object)[:n],
            "setpoint_y_m": np.linspace(0.0, 1.0, n),
            "command_force_n": np.full(n, np.nan),
        }
        t0 += n
        writer.write(cols)
        add(cols)
    writer.close()
    got = list(held.read(path, columns, batch_size))
    ref = list(iter_batches(path, columns, batch_size))
    assert len(got) == len(ref)
    for g, r in zip(got, ref, strict=True):
        assert list(g) == list(r)
        for k in r:
            assert g[k].dtype == r[k].dtype
            if r[k].dtype == object:
                assert g[k].tolist() == r[k].tolist()
            else:
                assert g[k].tobytes() == r[k].tobytes()


def test_ingest_never_writes_inside_the_raw_folder(tmp_path: Path, campaign) -> None:
    """Issue 30: an output inside RAW, also by '..' or a symbolic link, is refused in one line
    before anything is made (docs/reliability.md "Names and escaping paths")."""
    from pipeline.io.atomic import landing

    raw = campaign.raw_dir
    log = raw / "a.mcap"
    write_json_log(log, campaign, LogSpec(duration_s=1.0))
    (tmp_path / "p").mkdir()
    (tmp_path / "p" / "raw-link").symlink_to(raw)  # inside p, but it resolves into RAW
    before = sorted(raw.rglob("*"))
    for out in (raw / "o", tmp_path / "p" / ".." / "raw" / "o", tmp_path / "p" / "raw-link" / "o"):
        code, err = _cli("ingest", str(log), "--campaign", str(raw), "--output", str(out))
        assert code == 2, err
        assert err == f"llpipe: error: {out}: refused: inside the raw folder {landing(raw)}\n"
        assert sorted(raw.rglob("*")) == before
    code, err = _cli("ingest", str(log), "--campaign", str(raw), "--output", str(tmp_path / "o"))
    assert code == 0, err
    assert (tmp_path / "o" / "aligned.parquet").is_file()
