"""``inspect``'s suggested ``[topics]`` block, pasted, ingests
(pipeline/stages/ingest/layout_suggest.py, issue 29): over every example layout ``llpipe synth``
writes, and over generated layouts."""

from __future__ import annotations

import json
import tempfile
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from logs import LogSpec, _json_fields, records, write_campaign
from mcap.writer import CompressionType, Writer

from pipeline.config import load_campaign
from pipeline.stages.ingest import ingest_log
from pipeline.stages.ingest.inspect import inspect_log
from pipeline.stages.ingest.layout_suggest import suggest_topic


def _without_topics(manifest: str) -> str:
    """The manifest with its ``[topics]`` and ``[topics.*]`` tables taken out."""
    out, skip = [], False
    for line in manifest.splitlines():
        s = line.strip()
        if s.startswith("["):
            skip = s.startswith("[topics]") or s.startswith("[topics.")
        if not skip:
            out.append(line)
    return "\n".join(out)


def _paste(manifest: Path, suggestion: str, to: Path) -> Path:
    """A copy of ``manifest`` whose [topics] tables are the suggestion, in folder ``to``."""
    to.mkdir(parents=True, exist_ok=True)
    text = _without_topics(manifest.read_text()) + "\n\n" + suggestion + "\n"
    tomllib.loads(text)  # valid TOML (a duplicate key raises here)
    (to / "campaign.toml").write_text(text)
    return to / "campaign.toml"


def _tables(folder: Path) -> dict[str, pd.DataFrame]:
    return {p.name: pq.read_table(p).to_pandas() for p in sorted(folder.glob("*.parquet"))}


LAYOUTS = [  # every layout `llpipe synth` writes: encoding, ring format, sensors
    ("json", "counts", "differential"),
    ("ros2", "counts", "differential"),
    ("ros2", "float32-pa", "differential"),
    ("json", "counts", "absolute"),
    ("ros2", "float32-pa", "absolute"),
]


@pytest.mark.parametrize(("encoding", "ring_format", "sensors"), LAYOUTS)
def test_the_suggestion_for_every_example_layout_ingests_unchanged(
    tmp_path: Path, encoding: str, ring_format: str, sensors: str
) -> None:
    from pipeline.sim.campaign import write_campaign as synth
    from pipeline.sim.spec import default_campaign

    spec = default_campaign(0.05, clean=True, sensors=sensors)
    trial = spec.trials[0]
    cal = next(c for c in spec.calibrations if c.name == trial.calibration)
    raw = tmp_path / "raw"
    synth(
        replace(spec, calibrations=(cal,), trials=(trial,)),
        raw,
        seed=0,
        encoding=encoding,
        ring_format=ring_format,
    )
    log = raw / trial.log
    c = load_campaign(raw / "campaign.toml")
    ingest_log(log, c, tmp_path / "want")
    want = _tables(tmp_path / "want")
    for with_campaign in (True, False):
        text = inspect_log(log, c if with_campaign else None)["suggested_fields"]
        assert text.splitlines().count("[topics]") == 1
        manifest = _paste(raw / "campaign.toml", text, tmp_path / f"m{with_campaign}")
        out = tmp_path / f"got-{with_campaign}"
        ingest_log(log, load_campaign(manifest, check_logs=False), out)
        got = _tables(out)
        assert got.keys() == want.keys()
        for k in want:
            assert got[k].equals(want[k]), (k, text)
        if ring_format == "float32-pa":
            assert 'unit = "Pa"' in text and 'values = "data"' in text and 'stamp = "log"' in text


def test_names_are_unique_and_values_are_the_values() -> None:
    """The issue's three mistakes: a duplicate ring name, channel numbers taken for the
    values in counts, and the log time next to an integer ``stamp_ns``."""
    from pipeline.stages.ingest.layout_suggest import format_suggestion

    bow = {"readings": [{"channel": k, "value": 1013.25 + k} for k in range(5)]}
    aft = {"stamp_ns": 1_700_000_000_123_456_789, "pressure_pa": [101325.0, 101326.5, 101327.0]}
    found = [
        suggest_topic("/bow/pressures", bow),
        suggest_topic("/aft/pressures", aft),
        suggest_topic("/mid/hpa/pressures", {"pressures_hpa": [1013.0, 1014.5]}),
    ]
    doc = tomllib.loads(format_suggestion(found))
    rings = doc["topics"]["rings"]
    assert len(set(rings)) == 3 and set(rings.values()) == {s.topic for s in found}
    by_topic = {t: doc["topics"]["fields"]["rings"][n] for n, t in rings.items()}
    assert by_topic["/bow/pressures"]["values"] == "readings[].value"
    assert by_topic["/bow/pressures"]["unit"] == "hPa"  # 1013.25 ..: absolute, in hPa
    assert by_topic["/aft/pressures"] == {
        "values": "pressure_pa",
        "stamp": "stamp_ns",
        "unit": "Pa",
    }
    assert by_topic["/mid/hpa/pressures"]["unit"] == "hPa"
    ints = suggest_topic("/r", {"channel": [0, 1, 2, 3], "adc": [2001, 1999, 2050, 2010]})
    assert (ints.values, ints.unit) == ("adc", "counts")
    for vals, unit in (([101.3, 104.2], "kPa"), ([101325.0, 104100.5], "Pa"), ([-3.5, 12.0], "Pa")):
        assert suggest_topic("/r", {"data": vals}).unit == unit


# ---- generated layouts -------------------------------------------------------------------

#: names of topics and nesting structs (not a word the suggestion reads as a unit or a role)
_IDENT = st.from_regex(r"\A[a-z][a-z0-9]{0,6}\Z").filter(
    lambda s: (
        not {s, s.rstrip("s")}
        & (
            {"header", "timestamp", "log", "auto", "channel", "temp", "ok", "readings"}
            | {"pa", "hpa", "kpa", "mbar", "mb", "count", "adc", "raw", "code", "lsb", "pascal"}
        )
    )
)
_UNIT_NAMES = {
    "counts": ["counts", "adc", "raw_counts", "codes"],
    "Pa": ["pressure_pa", "pressures", "values", "p_pa"],
    "hPa": ["pressure_hpa", "p_hPa", "hpa"],
    "kPa": ["pressure_kpa", "kpa_values"],
    "mbar": ["pressure_mbar", "mbar"],
}


@st.composite
def _layouts(draw: Any) -> dict[str, Any]:
    unit = draw(st.sampled_from(sorted(_UNIT_NAMES)))
    return {
        "unit": unit,
        "name": draw(st.sampled_from(_UNIT_NAMES[unit])),
        "nest": draw(st.lists(_IDENT, max_size=2, unique=True)),
        "structs": draw(st.booleans()),  # readings[].value with a channel number beside it
        "valid": draw(st.booleans()),
        "distractor": draw(st.sampled_from(["", "channel", "temperature"])),
        "stamp": draw(st.sampled_from(["header", "timestamp", "stamp_ns", "t_ns", "log"])),
        "k": draw(st.integers(3, 8)),
        "topic": "/" + "/".join(draw(st.lists(_IDENT, min_size=1, max_size=3))),
    }


def _ring_message(lay: dict[str, Any], vals: list[Any], valid: list[bool], t_ns: int) -> Any:
    k = lay["k"]
    msg: dict[str, Any] = {}
    if lay["structs"]:
        body: dict[str, Any] = {
            "readings": [
                {"channel": j, lay["name"]: v, **({"ok": o} if lay["valid"] else {})}
                for j, (v, o) in enumerate(zip(vals, valid, strict=True))
            ]
        }
    else:
        body = {lay["name"]: vals, **({"ok": valid} if lay["valid"] else {})}
        if lay["distractor"] == "channel":
            body["channel"] = list(range(k))
        elif lay["distractor"] == "temperature":
            body["temperature"] = [20.5 + 0.1 * j for j in range(k)]
    inner = msg
    for n in lay["nest"]:
        inner = inner.setdefault(n, {})
    inner.update(body)
    stamp = {"sec": t_ns // 10**9, "nsec": t_ns % 10**9}
    if lay["stamp"] == "header":
        msg["header"] = {"stamp": {"sec": stamp["sec"], "nanosec": stamp["nsec"]}, "frame_id": ""}
    elif lay["stamp"] == "timestamp":
        msg["timestamp"] = stamp
    elif lay["stamp"] != "log":
        msg[lay["stamp"]] = t_ns
    return msg


def _write(path: Path, lay: dict[str, Any], campaign: Any) -> np.ndarray:
    """A JSON log: the default pose and the ring in ``lay``'s layout; returns the values the
    ring table must hold (NaN where flagged invalid)."""
    rows = []
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=16 * 1024, compression=CompressionType.ZSTD)
        w.start(library="llpipe-tests")
        sid = w.register_schema("x", "jsonschema", b'{"type": "object"}')
        ring = w.register_channel(lay["topic"], "json", sid)
        pose = w.register_channel("/mocap/pose", "json", sid)
        spec = LogSpec(duration_s=1.0, plate_hz=0, controller_hz=0, events=[])
        for i, (t_ns, key, f) in enumerate(records(spec, campaign)):
            if key == "pose":
                data = _json_fields("pose", f, t_ns, True)
                w.add_message(pose, t_ns, json.dumps(data).encode(), t_ns)
                continue
            counts = f["counts"]
            vals: list[Any] = (
                [int(c) for c in counts]
                if lay["unit"] == "counts"
                else [round((c - 2000) * 0.731 + 0.25, 3) for c in counts]  # about zero
            )
            valid = [not (lay["valid"] and j == 1 and i % 7 == 0) for j in range(lay["k"])]
            msg = _ring_message(lay, vals, valid, t_ns)
            w.add_message(ring, t_ns, json.dumps(msg).encode(), t_ns)
            rows.append([v if o else np.nan for v, o in zip(vals, valid, strict=True)])
        w.finish()
    return np.array(rows, dtype=float)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(lay=_layouts())
def test_a_generated_layout_s_suggestion_pasted_ingests(
    tmp_path: Path, lay: dict[str, Any]
) -> None:
    folder = Path(tempfile.mkdtemp(dir=tmp_path))
    c = write_campaign(folder, rings={"lat": lay["k"]}, topics={"rings": {"lat": lay["topic"]}})
    want = _write(folder / "a.mcap", lay, c)
    text = inspect_log(folder / "a.mcap", c)["suggested_fields"]
    pasted = load_campaign(_paste(folder / "campaign.toml", text, folder / "m"), check_logs=False)
    ring = pasted.vehicle.ring("lat")
    assert ring.fields.unit == lay["unit"], text
    ingest_log(folder / "a.mcap", pasted, folder / "out")
    got = pq.read_table(folder / "out" / "lat.parquet").to_pandas()
    vals = got[[f"m{j + 1}_counts" for j in range(lay["k"])]].to_numpy()
    assert vals.shape == want.shape, text
    assert np.allclose(vals, want, equal_nan=True, rtol=0, atol=1e-9), text
    if lay["stamp"] != "log" and ring.fields.values is not None:
        # the message's own stamp, not the log time, was suggested (the default layout, no
        # mapping, reads the message's `timestamp` header itself)
        assert ring.fields.stamp not in ("log", "auto"), text
