"""Benchmark: time to write the default example campaign (``llpipe synth``).

Contender: the default campaign in the default JSON encoding (the budget is 60 s on the
project's 2-core machine). Baseline: the same campaign written as ROS 2 CDR, measured in the
same run, so the cost of the encoding is visible.
"""

from __future__ import annotations

import resource
import shutil
from pathlib import Path

from pipeline.bench import Result, timed
from pipeline.sim.campaign import LogResult, default_campaign, write_campaign


def _write(out: Path, encoding: str) -> list[LogResult]:
    shutil.rmtree(out, ignore_errors=True)
    return write_campaign(default_campaign(), out, seed=0, encoding=encoding)


def run(workdir: Path) -> list[Result]:
    """Write the default campaign in JSON (contender) and in ROS 2 CDR (baseline)."""
    json_dir, ros2_dir = workdir / "synth-json", workdir / "synth-ros2"
    t_json, logs = timed(lambda: _write(json_dir, "json"))
    t_ros2, _ = timed(lambda: _write(ros2_dir, "ros2"))
    n_msgs = sum(sum(r.messages.values()) for r in logs)
    size = sum(r.size_bytes for r in logs)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    shutil.rmtree(json_dir, ignore_errors=True)
    shutil.rmtree(ros2_dir, ignore_errors=True)
    return [
        Result(
            name=f"synth default campaign ({len(logs)} logs, {n_msgs} messages)",
            contender="write_campaign json",
            contender_value=t_json,
            baseline="write_campaign ros2 (CDR)",
            baseline_value=t_ros2,
            note=(
                f"{n_msgs / t_json:.0f} msg/s json, {size / 1e6:.1f} MB of logs, "
                f"peak RSS {rss_mb:.0f} MB; budget 60 s"
            ),
        )
    ]
