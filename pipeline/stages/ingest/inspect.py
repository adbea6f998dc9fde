"""Inspect: what is in a log, before anything else is run on it.

Per topic: schema name and encodings, message count, rate, time span and gaps longer than
:data:`pipeline.stages.ingest.stats.GAP_PERIODS` median periods, from the MCAP log times (no
decoding). With a campaign manifest the log is also ingested into a temporary folder and the
report adds the per-stream sample-time statistics, the modules at a rail or silent and every
problem and warning ingest would report. A damaged file is scanned as far as it is readable
(the report says where the damage is); ``damage`` is set for anything plain ingest refuses
(a stop point, a chunk with a bad CRC or failing decompression, messages the summary lists but
the data section lacks, a message before its channel's definition as when chunks are swapped),
so the CLI's exit status follows ingest. :func:`inspect_log` never writes anything the caller
can see. ``suggested_fields`` is a ``[topics.fields]`` block for
what the first message of each topic holds (:mod:`pipeline.stages.ingest.layout_suggest`).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import orjson

from pipeline.config import Campaign
from pipeline.errors import IngestError
from pipeline.io.mcap_read import Channel, McapScan, ros2_decoder
from pipeline.io.rosbag2 import BagScan, open_scan
from pipeline.stages.ingest import ingest_into, lost_by_topic
from pipeline.stages.ingest.stats import GAP_PERIODS, MAX_LISTED


def _topic_stats(times: list[np.ndarray[Any, Any]]) -> dict[str, Any]:
    t = np.sort(np.concatenate(times)) if times else np.empty(0, np.int64)
    out: dict[str, Any] = {"count": int(t.size)}
    if t.size == 0:
        return out
    out["t_start_ns"], out["t_end_ns"] = int(t[0]), int(t[-1])
    out["duration_s"] = (int(t[-1]) - int(t[0])) / 1e9
    dt = np.diff(t)
    if dt.size:
        med = float(np.median(dt))
        out["rate_hz"] = 1e9 / med if med > 0 else None
        gaps = np.flatnonzero(dt > GAP_PERIODS * med) if med > 0 else np.empty(0, np.intp)
        out["gaps"] = {
            "count": int(gaps.size),
            "longest_s": float(dt[gaps].max() / 1e9) if gaps.size else 0.0,
            "listed": [
                {"t_start_ns": int(t[j]), "t_end_ns": int(t[j + 1])} for j in gaps[:MAX_LISTED]
            ],
        }
    return out


def _first_message(ch: Channel, payload: bytes) -> Any:
    """A channel's first message as plain data, or None when it does not decode."""
    from pipeline.stages.ingest.layout_suggest import plain

    try:
        if ch.message_encoding == "json":
            return orjson.loads(payload)
        if ch.message_encoding == "cdr":
            return plain(ros2_decoder(ch)(payload))
    except Exception:  # a suggestion only: whatever the bytes provoke, no suggestion
        return None
    return None


def _suggest(scan: McapScan | BagScan, first: dict[int, bytes], campaign: Campaign | None) -> str:
    """The suggested ``[topics.fields]`` block (:mod:`pipeline.stages.ingest.layout_suggest`)."""
    from pipeline.stages.ingest.layout_suggest import format_suggestion, suggest_topic

    found = []
    seen: set[str] = set()
    for cid, ch in sorted(scan.channels.items(), key=lambda kv: (kv[1].topic, kv[0])):
        msg = _first_message(ch, first[cid]) if cid in first else None
        if msg is not None and ch.topic not in seen:  # a topic on two channels: once
            seen.add(ch.topic)
            schema = ch.schema.name if ch.schema else ""
            found.append(suggest_topic(ch.topic, msg, schema, ch.message_encoding))
    return format_suggestion(found, campaign)


def inspect_log(log: str | Path, campaign: Campaign | None = None) -> dict[str, Any]:
    """Summary of a log (see the module docstring); ``damage`` is None for an intact file.

    Raises:
        IngestError: the file is missing, empty or not MCAP at all.
    """
    log = Path(log)
    scan = open_scan(log, recover=True)
    times: dict[int, list[np.ndarray[Any, Any]]] = {}
    first_payload: dict[int, bytes] = {}
    for batch in scan:
        for cid, (log_times, payloads) in batch.messages.items():
            times.setdefault(cid, []).append(np.asarray(log_times, dtype=np.int64))
            if payloads:
                first_payload.setdefault(cid, payloads[0])
    topics: dict[str, dict[str, Any]] = {}
    for cid, ch in sorted(scan.channels.items()):
        entry = topics.setdefault(
            ch.topic,
            {
                "schema": ch.schema.name if ch.schema else "",
                "schema_encoding": ch.schema.encoding if ch.schema else "",
                "message_encoding": ch.message_encoding,
                "_times": [],
            },
        )
        entry["_times"].extend(times.get(cid, []))
    for entry in topics.values():
        entry.update(_topic_stats(entry.pop("_times")))
    report: dict[str, Any] = {
        "suggested_fields": _suggest(scan, first_payload, campaign),
        "log": log.name,
        "file_bytes": scan.size,
        "n_messages": scan.n_messages,
        "topics": topics,
        "damage": None,
        "problems": [],
        "warnings": [],
    }
    if scan.damage is not None:
        d = scan.damage
        report["problems"].append(
            f"damaged: {d.what} at byte {d.offset} of {d.size}; "
            f"{scan.n_messages} messages readable before it"
        )
    if scan.n_chunks_dropped:
        report["problems"].append(
            f"{scan.n_chunks_dropped} chunks are damaged (bad CRC or failing decompression), "
            f"first at byte {scan.dropped_offsets[0]}"
        )
    if scan.undefined_use is not None:
        u = scan.undefined_use
        report["problems"].append(f"damaged: {u.what} at byte {u.offset} of {u.size}")
    if scan.n_missing:
        lost = ", ".join(f"{t}: {n}" for t, n in lost_by_topic(scan).items())
        report["problems"].append(
            f"the summary lists {scan.summary_message_count} messages, {scan.n_missing} of them "
            f"could not be read" + (f" ({lost})" if lost else "")
        )
    first = scan.first_damage()  # whatever a strict scan (plain ingest) refuses
    if first is not None:
        report["damage"] = {"what": first.what, "offset_bytes": first.offset}
    if campaign is not None:
        with tempfile.TemporaryDirectory(prefix="llpipe-inspect-") as tmp:
            try:
                summary = ingest_into(log, campaign, Path(tmp), recover=True)
            except IngestError as err:
                report["problems"].append(f"ingest would fail: {err}")
            else:
                report["streams"] = summary["streams"]
                report["failures"] = summary["failures"]
                report["problems"].extend(p for p in summary["problems"] if "damaged" not in p)
                report["warnings"].extend(summary["warnings"])
    return report


def _fmt_rate(x: Any) -> str:
    return f"{x:.1f}" if isinstance(x, float) else "-"


def format_report(r: dict[str, Any]) -> str:
    """The report as plain text for a terminal."""
    lines = [f"{r['log']}: {r['n_messages']} messages, {len(r['topics'])} topics"]
    head = f"  {'topic':<28} {'schema':<34} {'encoding':<16} {'count':>8} {'Hz':>7} "
    lines.append(head + f"{'span s':>8} {'gaps':>5}")
    for topic, s in r["topics"].items():
        enc = f"{s['message_encoding']}/{s['schema_encoding']}"
        gaps = s.get("gaps", {}).get("count", 0)
        lines.append(
            f"  {topic:<28} {s['schema']:<34} {enc:<16} {s['count']:>8} "
            f"{_fmt_rate(s.get('rate_hz')):>7} {s.get('duration_s', 0.0):>8.2f} {gaps:>5}"
        )
    if "streams" in r:
        lines.append("streams (sample times):")
        for key, s in r["streams"].items():
            if not s["present"]:
                lines.append(f"  {key:<12} {s['topic']:<28} absent")
                continue
            g = s["gaps"]
            lines.append(
                f"  {key:<12} {s['topic']:<28} {s['count']:>8} samples "
                f"{_fmt_rate(s['rate_hz']):>7} Hz  {s['duration_s']:.2f} s  "
                f"{g['count']} gaps (longest {g['longest_s']:.3f} s)  "
                f"{s['out_of_order']} out of order  {s['duplicates']} duplicates"
            )
        fails = r.get("failures", [])
        lines.append(f"modules failed (rail, silent or stuck): {len(fails) or 'none'}")
        t0 = min(
            (st["t_start_ns"] for st in r.get("streams", {}).values() if st.get("t_start_ns")),
            default=0,
        )
        for f in fails[:MAX_LISTED]:
            lines.append(
                f"  {f['ring']} module {f['module']}: {f['kind']} from "
                f"{(f['t_start_ns'] - t0) / 1e9:.3f} s to {(f['t_end_ns'] - t0) / 1e9:.3f} s "
                f"after the first sample (t_ns {f['t_start_ns']} .. {f['t_end_ns']})"
            )
        if len(fails) > MAX_LISTED:
            lines.append(f"  ... and {len(fails) - MAX_LISTED} more")
    else:
        lines.append("(pass --campaign to check the streams, modules and time rules)")
    for title in ("problems", "warnings"):
        items = r.get(title, [])
        lines.append(f"{title}: {len(items) or 'none'}")
        lines.extend(f"  - {p}" for p in items)
    if r.get("suggested_fields"):
        lines += ["", r["suggested_fields"]]
    return "\n".join(lines)
