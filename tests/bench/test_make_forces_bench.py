"""The raw-to-forces bench's log duration: first to last message time of every log, summed."""

from pathlib import Path

from pipeline.bench.ingest import write_log
from pipeline.bench.make_forces import log_seconds
from pipeline.io.mcap_read import McapScan


def test_log_seconds_sums_each_logs_span(tmp_path: Path) -> None:
    spans = []
    for name, n in (("a", 3000), ("b", 1200)):
        write_log(tmp_path / f"{name}.mcap", n)
        times = [
            t
            for b in McapScan(tmp_path / f"{name}.mcap")
            for lt, _ in b.messages.values()
            for t in lt
        ]
        spans.append((max(times) - min(times)) * 1e-9)
    assert abs(log_seconds(tmp_path) - sum(spans)) < 1e-9
    assert sum(spans) > 0
