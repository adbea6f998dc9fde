"""``llpipe replay``: what a robot running :mod:`pipeline.online` would have had, from a log.

The log is ingested into a temporary folder (like ``inspect``, it is a dry run of ingest:
streaming, the log untouched), then every pressure sample goes through
:class:`pipeline.online.OnlineEstimator` in time order (:func:`pipeline.online.replay.replay`),
as fast as it can or paced by the samples' stamps; the result is a summary and, optionally, an
MCAP with one ``/llpipe/online/forces`` message per sample (docs/online.md "Replay").
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.config import Campaign, Trial
from pipeline.errors import StageError
from pipeline.io.foxglove import JsonTopic, write_json_mcap
from pipeline.io.ingest_rings import read_ingest
from pipeline.online import OnlineEstimator
from pipeline.online.replay import Replay, force_columns, replay
from pipeline.stages.ingest import ingest_into

#: the per-sample budget of a 100 Hz control loop [ns]
BUDGET_NS = 10_000_000

FORCES_SCHEMA: dict[str, Any] = {
    "title": "llpipe.OnlineForces",
    "type": "object",
    "properties": {
        "valid": {"type": "boolean"},
        "update_us": {"type": "number", "description": "wall time of the update [us]"},
        **{
            c: {"type": "number", "description": "[N]; absent where not valid"}
            for c in ("fy_n", "fz_n", "fy_se_n", "fz_se_n")
        },
        "rings": {"type": "object", "description": "per ring: fy_n, fz_n, fy_se_n, fz_se_n [N]"},
    },
}


@dataclass(frozen=True)
class ReplaySummary:
    """What ``llpipe replay`` reports."""

    trial: str
    samples: int
    valid: int
    update_median_us: float
    update_p99_us: float
    update_max_us: float
    over_budget: int
    wall_s: float
    output: Path | None


def trial_of(log: Path, campaign: Campaign) -> Trial:
    """The manifest's trial whose log is ``log`` (one clear error otherwise)."""
    for t in campaign.trials:
        if t.log.resolve() == log.resolve():
            return t
    raise StageError(
        f"{log}: not the log of any trial of {campaign.manifest_path} (a calibration log has "
        "no forces to replay)"
    )


def _messages(rep: Replay, names: list[str]) -> list[dict[str, Any]]:
    out = []
    cols = rep.columns
    for i in range(rep.t_ns.size):
        m: dict[str, Any] = {
            "valid": bool(cols["valid"][i]),
            "update_us": float(rep.update_ns[i]) / 1e3,
        }
        for c in ("fy_n", "fz_n", "fy_se_n", "fz_se_n"):
            v = float(cols[c][i])
            if np.isfinite(v):
                m[c] = v
        rings: dict[str, Any] = {}
        for r in names:
            rv = {c: float(cols[f"{r}_{c}"][i]) for c in ("fy_n", "fz_n", "fy_se_n", "fz_se_n")}
            rings[r] = {k: v for k, v in rv.items() if np.isfinite(v)}
        m["rings"] = rings
        out.append(m)
    return out


def replay_log(
    log: Path,
    campaign: Campaign,
    calibration: Path,
    output: Path | None = None,
    realtime: bool = False,
) -> ReplaySummary:
    """Replay one trial's log through the online estimator (module docstring)."""
    import time

    trial = trial_of(log, campaign)
    if not calibration.is_file():
        raise StageError(f"{calibration}: no such calibration (run calibrate first)")
    with tempfile.TemporaryDirectory(prefix="llpipe-replay-") as tmp:
        ingest_into(log, campaign, Path(tmp), recover=False)
        rings, events = read_ingest(Path(tmp), campaign)
    if rings[0].t_ns.size < 2:
        raise StageError(f"{log}: fewer than two pressure samples")
    rate = 1e9 / float(np.median(np.diff(rings[0].t_ns)))
    est = OnlineEstimator.from_files(
        calibration, campaign, rate, quiet_window_s=trial.quiet_window_s
    )
    ev = None
    if events is not None:
        ev = (np.asarray(events["t_ns"], dtype=np.int64), [str(x) for x in events["label"]])
    start = time.perf_counter()
    rep = replay(est, rings, ev, realtime=realtime)
    wall = time.perf_counter() - start
    if output is not None:
        names = [r.ring.name for r in rings]
        topic = JsonTopic("/llpipe/online/forces", FORCES_SCHEMA, rep.t_ns, _messages(rep, names))
        write_json_mcap(output, [topic], metadata={"trial": trial.name, "source": str(log)})
    u = rep.update_ns.astype(np.float64)
    assert set(force_columns([r.ring.name for r in rings])) <= set(rep.columns)
    return ReplaySummary(
        trial.name,
        int(u.size),
        int(np.count_nonzero(rep.columns["valid"])),
        float(np.median(u)) / 1e3,
        float(np.percentile(u, 99)) / 1e3,
        float(u.max()) / 1e3,
        int(np.count_nonzero(u > BUDGET_NS)),
        wall,
        output,
    )
