"""Bench: whole-process ``llpipe ingest`` against the plain mcap loop, and its peak memory.

Both run as child processes, alternately and three times each (best taken), on the same
generated JSON log (100 k messages: two rings at
250 Hz, pose at 120 Hz, plate and controller at 50 Hz); wall time and the child's peak RSS
(``os.wait4`` rusage) are measured. The baseline is the loop a user would write first:
``make_reader(f).iter_messages()``, ``json.loads`` per message, rows collected into lists per
topic and written to Parquet with pyarrow. Then ``llpipe ingest`` runs on a 1 M-message log,
and with ``LLPIPE_BENCH_INGEST_10M=1`` on a 10 M-message one (the log is generated lazily, in
time order, so writing it needs no memory either), to show that its peak RSS does not grow
with the log's length (docs/reliability.md).
"""

from __future__ import annotations

import heapq
import itertools
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pipeline.bench import Result
from pipeline.bench._child import run_child

#: runs of each contender on the 100 k log (best taken)
REPEAT = 3

RATES_HZ = {"ring1": 250.0, "ring2": 250.0, "pose": 120.0, "plate": 50.0, "controller": 50.0}

#: one ring of the bench manifest: six modules at 30 + 60 k deg, ports 60 deg apart
RING_TOML = """[[vehicle.rings]]
name = "{name}"
segment_length_m = 0.56
port_separation_rad = 1.0471975511965976
module_angles_rad = [0.5235987755982988, 1.5707963267948966, 2.6179938779914944,
                     3.6651914291880923, 4.71238898038469, 5.759586531581287]
"""

CAMPAIGN = """name = "bench"
[vehicle]
radius_m = 0.1
length_m = 1.12
""" + "".join(RING_TOML.format(name=ring) for ring in ("ring1", "ring2"))

BASELINE = r"""
import json, sys
from pathlib import Path
import pyarrow as pa, pyarrow.parquet as pq
from mcap.reader import make_reader
rows = {}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        d = json.loads(message.data)
        ts = d.pop("timestamp")
        d["t_ns"] = ts["sec"] * 1_000_000_000 + ts["nsec"]
        rows.setdefault(channel.topic, []).append(d)
out = Path(sys.argv[2]); out.mkdir(parents=True, exist_ok=True)
for topic, r in rows.items():
    pq.write_table(pa.Table.from_pylist(r), out / (topic.strip("/").replace("/", "_") + ".parquet"))
"""


def write_log(path: Path, n_messages: int) -> int:
    """Write a JSON bench log of about ``n_messages`` messages; returns the exact count."""
    import math

    from mcap.writer import Writer

    total_hz = sum(RATES_HZ.values())
    duration = (n_messages + len(RATES_HZ)) / total_hz  # a little over: cut to n below
    topics = {
        "ring1": "/lateral_line/ring1",
        "ring2": "/lateral_line/ring2",
        "pose": "/mocap/pose",
        "plate": "/wave_generator/plate",
        "controller": "/controller/state",
    }
    t0 = 1_700_000_000_000_000_000

    def stream(key: str, hz: float) -> Iterator[tuple[int, str]]:
        period = 1e9 / hz
        return ((t0 + int(i * period), key) for i in range(int(duration * hz)))

    # merged lazily in time order: memory stays flat for any length (10 M messages)
    events = itertools.islice(
        heapq.merge(*(stream(k, hz) for k, hz in RATES_HZ.items())), n_messages
    )
    count = 0
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="llpipe-bench")
        ch = {}
        for key, topic in topics.items():
            sid = w.register_schema(name=key, encoding="jsonschema", data=b"{}")
            ch[key] = w.register_channel(topic=topic, message_encoding="json", schema_id=sid)
        for t, key in events:
            msg: dict[str, Any]
            ts = {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000}
            x = (t - t0) * 1e-9
            if key.startswith("ring"):
                msg = {
                    "timestamp": ts,
                    "counts": [2000 + int(300 * math.sin(x + k)) for k in range(6)],
                }
            elif key == "pose":
                a = 0.2 * math.sin(x)
                msg = {
                    "timestamp": ts,
                    "frame_id": "mocap",
                    "pose": {
                        "position": {"x": 0.1, "y": 0.05 * math.sin(x), "z": -0.3},
                        "orientation": {"x": math.cos(a), "y": math.sin(a), "z": 0.0, "w": 0.0},
                    },
                }
            elif key == "plate":
                msg = {"timestamp": ts, "position_m": 0.02 * math.sin(6.0 * x)}
            else:
                msg = {
                    "timestamp": ts,
                    "mode": "pid",
                    "setpoint_y_m": 0.0,
                    "command_force_n": math.sin(x),
                }
            w.add_message(ch[key], log_time=t, data=json.dumps(msg).encode(), publish_time=t)
            count += 1
        w.finish()  # type: ignore[no-untyped-call]
    return count


def _ingest(log: Path, campaign: Path, out: Path) -> tuple[float, float]:
    return run_child(
        [
            "-m",
            "pipeline",
            "ingest",
            str(log),
            "--campaign",
            str(campaign),
            "--output",
            str(out),
        ]
    )


#: set to 1 to add the 10 M-message point (about 3 min to write the log, 1 min to ingest it)
LONG_ENV = "LLPIPE_BENCH_INGEST_10M"


def run(workdir: Path) -> list[Result]:
    """Measure ingest against the plain loop (100 k) and ingest's peak RSS at 100 k, 1 M and
    (with ``LLPIPE_BENCH_INGEST_10M=1``) 10 M messages: it must not grow with the log."""
    workdir.mkdir(parents=True, exist_ok=True)
    campaign = workdir / "campaign.toml"
    campaign.write_text(CAMPAIGN, encoding="utf-8")
    baseline = workdir / "baseline.py"
    baseline.write_text(BASELINE, encoding="utf-8")
    log = workdir / "bench_100k.mcap"
    n = write_log(log, 100_000)
    # alternate the two, best of REPEAT each: the machine is shared, the minimum is the
    # least disturbed measurement of either
    base, ing = [], []
    for _ in range(REPEAT):
        base.append(run_child([str(baseline), str(log), str(workdir / "base")]))
        ing.append(_ingest(log, campaign, workdir / "ingest_100k"))
    t_base, rss_base = min(base)
    t_ing, rss_ing = min(ing)
    results = [
        Result(
            name=f"ingest {n / 1000:.0f}k JSON messages (whole process)",
            contender="llpipe ingest",
            contender_value=t_ing,
            baseline="mcap iter_messages + json.loads + pyarrow",
            baseline_value=t_base,
            note=(
                f"{n / t_ing:,.0f} msg/s vs {n / t_base:,.0f} msg/s; peak RSS "
                f"{rss_ing:.0f} MB vs {rss_base:.0f} MB"
            ),
        )
    ]
    big = workdir / "bench_1m.mcap"
    n_big = write_log(big, 1_000_000)
    t_big, rss_big = _ingest(big, campaign, workdir / "ingest_1m")
    results.append(
        Result(
            name=f"ingest {n_big / 1e6:.0f}M JSON messages: peak RSS",
            contender="llpipe ingest",
            contender_value=rss_big,
            unit="MB",
            note=(f"{t_big:.1f} s, {n_big / t_big:,.0f} msg/s; peak RSS at 100k: {rss_ing:.0f} MB"),
        )
    )
    for p in (log, big):
        p.unlink(missing_ok=True)
    if os.environ.get(LONG_ENV) == "1":
        huge = workdir / "bench_10m.mcap"
        n_huge = write_log(huge, 10_000_000)
        t_huge, rss_huge = _ingest(huge, campaign, workdir / "ingest_10m")
        huge.unlink(missing_ok=True)
        results.append(
            Result(
                name=f"ingest {n_huge / 1e6:.0f}M JSON messages: peak RSS",
                contender="llpipe ingest",
                contender_value=rss_huge,
                unit="MB",
                note=(
                    f"{t_huge:.1f} s, {n_huge / t_huge:,.0f} msg/s; peak RSS at 100k / 1M: "
                    f"{rss_ing:.0f} / {rss_big:.0f} MB"
                ),
            )
        )
    else:
        results.append(
            Result(
                name="ingest 10M JSON messages: peak RSS",
                contender="llpipe ingest",
                contender_value=float("nan"),
                unit="MB",
                note=f"not run: set {LONG_ENV}=1 (about 4 min); see docs/reliability.md",
            )
        )
    return results


if __name__ == "__main__":  # pragma: no cover - manual run
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        for r in run(Path(d)):
            print(
                f"{r.name}: {r.contender_value:.3f} {r.unit} (baseline {r.baseline_value:.3f}, "
                f"ratio {r.ratio:.2f}) {r.note}"
            )
